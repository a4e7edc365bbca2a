"""The collaboration Diagram at rest: cubes stay put, arms hold home, contexts are independent."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.collaboration import MakeCollaborationDiagram, cube_poses
from diagrams.scenario import load_scenario
from models import human_model

REPO = Path(__file__).resolve().parents[1]


def _tool_positions(built, context):
    plant = built.plant
    plant_context = plant.GetMyContextFromRoot(context)
    hand = plant.GetFrameByName(human_model.HAND_FRAME, built.scene.human)
    tcp = plant.GetFrameByName("tcp", built.scene.gripper)
    return hand.CalcPoseInWorld(plant_context).translation(), tcp.CalcPoseInWorld(
        plant_context
    ).translation()


@pytest.fixture(scope="module")
def rest_run():
    scenario = load_scenario(REPO / "scenarios/default.yaml")
    built = MakeCollaborationDiagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    start_cubes = cube_poses(built, context)
    start_tools = _tool_positions(built, context)
    simulator.AdvanceTo(5.0)
    return (
        built,
        start_cubes,
        cube_poses(built, context),
        start_tools,
        _tool_positions(built, context),
    )


@pytest.mark.slow
def test_default_scene_has_every_model_and_sixteen_free_cubes(rest_run):
    built = rest_run[0]
    plant = built.plant
    for name in ["human", "ur5e", "soft_gripper", "table", "box"]:
        assert plant.HasModelInstanceNamed(name)
    assert len(built.scene.cube_bodies) == 16
    assert plant.num_positions() == 9 + 6 + 16 * 7
    assert plant.num_actuated_dofs() == 15


@pytest.mark.slow
def test_cubes_neither_move_nor_sink_more_than_2mm_in_5s_at_rest(rest_run):
    _, before, after, _, _ = rest_run
    horizontal = np.linalg.norm(after[:, 4:6] - before[:, 4:6], axis=1)
    sink = before[:, 6] - after[:, 6]
    assert horizontal.max() < 0.002
    assert np.abs(sink).max() < 0.002


@pytest.mark.slow
def test_arms_hold_home_within_5mm(rest_run):
    _, _, _, (hand0, tcp0), (hand1, tcp1) = rest_run
    assert np.linalg.norm(hand1 - hand0) < 0.005
    assert np.linalg.norm(tcp1 - tcp0) < 0.005


def test_two_contexts_simulate_independently_and_reinitialising_reproduces():
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    built = MakeCollaborationDiagram(scenario)
    a, b = Simulator(built.diagram), Simulator(built.diagram)
    a.Initialize()
    a.AdvanceTo(0.5)
    b.Initialize()
    b.AdvanceTo(0.2)
    # Running b must not have disturbed a.
    a.AdvanceTo(0.6)
    first = cube_poses(built, a.get_context())
    # Reset a to the defaults and re-initialise: the same run again.
    a.get_mutable_context().SetTime(0.0)
    a.get_mutable_context().SetTimeStateAndParametersFrom(built.diagram.CreateDefaultContext())
    a.Initialize()
    a.AdvanceTo(0.6)
    np.testing.assert_allclose(cube_poses(built, a.get_context()), first, atol=1e-12)
    assert b.get_context().get_time() == pytest.approx(0.2)
