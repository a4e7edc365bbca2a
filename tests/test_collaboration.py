"""The collaboration Diagram at rest: cubes stay put, arms hold home, contexts are independent;
the method registry builds every method; the run summary's summary.json."""

import json
import typing
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams import methods
from diagrams.collaboration import (
    MakeCollaborationDiagram,
    RunSummary,
    SimulationResult,
    cube_poses,
)
from diagrams.scenario import Oracle, PhaseOnly, SupervisorMethod, TurnTaking, load_scenario
from models import human_model
from systems.task_logger import TaskLog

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


def test_the_registry_builds_every_method_of_the_scenario_union():
    assert list(methods.METHODS) == list(typing.get_args(SupervisorMethod))
    assert [spec.name for spec in methods.METHODS.values()] == [
        "hold", "scripted", "solo_robot", "solo_human", "turn_taking", "intent", "phase_only",
        "oracle",
    ]  # fmt: skip
    assert methods.spec_of(TurnTaking()).build is methods.turn_taking
    with pytest.raises(ValueError, match="no builder for the method str"):
        methods.spec_of("intent")


def test_the_method_wiring_names_what_each_method_has():
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    hold = MakeCollaborationDiagram(scenario)
    assert (hold.controller, hold.human, hold.supervisor, hold.inference) == (None,) * 4
    scenario.supervisor.method = TurnTaking()
    turn = MakeCollaborationDiagram(scenario)
    assert turn.supervisor.params.method == "turn_taking" and turn.inference is None
    assert turn.controller is not None and turn.human is not None
    assert turn.diagram.HasSubsystemNamed("anticipation_supervisor")
    assert not turn.diagram.HasSubsystemNamed("abc_intent_estimator")
    # phase_only and oracle: the intent rules on a uniform and a ground-truth posterior.
    for method, name in ((PhaseOnly(), "uniform_posterior"), (Oracle(), "oracle_posterior")):
        scenario.supervisor.method = method
        built = MakeCollaborationDiagram(scenario)
        assert built.supervisor.params.method == "intent" and built.inference is None
        assert built.diagram.HasSubsystemNamed(name)
        assert not built.diagram.HasSubsystemNamed("abc_intent_estimator")


def _log(finished: bool) -> TaskLog:
    phases = {"robot": [["idle", 0.0, 0.5, -1], ["reach", 0.5, 1.5, 0]], "human": []}
    return TaskLog(
        finished=finished, T=1.0 if finished else None, cubes_in_box=1 if finished else 0,
        conflicts=0, box_conflicts=0, min_separation=0.2, first_motion=0.5,
        finish_time=1.5 if finished else None, phases=phases,
    )  # fmt: skip


def test_the_run_summary_writes_summary_json_keys_in_order(tmp_path):
    poses = np.zeros((1, 7))
    done = SimulationResult("solo_robot", 3, 1.5, 0.5, poses, poses, _log(True)).run_summary()
    fluency = ["FD", "RI", "HI", "RI_total", "HI_total", "H_IDLE", "R_IDLE", "C_ACT", "F_DEL"]
    head = ["method", "seed", "success", "T", "cubes_in_box", "cubes"]
    safety = ["safety_violations", "unbraked_violations", "min_surface_separation"]
    safety += ["min_moving_separation", "slowed_share", "stopped_share"]
    waiting = ["RI_with_waiting", "HI_with_waiting", "RI_total_with_waiting"]
    waiting += ["HI_total_with_waiting", "R_IDLE_with_waiting", "H_IDLE_with_waiting"]
    cycles = ["robot_cycles", "human_cycles", *waiting, "robot_idle_at_reach_onset"]
    cycles += ["robot_starts_in_human_reach"]
    counts = ["conflicts", "box_conflicts", "aborts", "retargets", "mind_changes"]
    tail = [*counts, "min_separation", *safety, "sim_time", "wall_time"]
    keys = head + fluency + cycles + tail + ["real_time_factor"]
    assert list(done.to_dict()) == keys + ["phases", "waiting"]
    assert done.to_dict()["real_time_factor"] == 3.0 and done.to_dict()["T"] == 1.0
    done.run, done.layout_seed = 2, 5
    path = done.write(tmp_path / "run" / "summary.json")
    assert path.read_text() == json.dumps(done.to_dict(), indent=2) + "\n"
    assert list(json.loads(path.read_text()))[-4:] == ["phases", "waiting", "run", "layout_seed"]
    timeout = SimulationResult("solo_robot", 3, 9.0, 1.0, poses, poses, _log(False)).summary()
    assert list(timeout)[-3:] == ["phases", "waiting", "failure"] and timeout["T"] is None
    assert timeout["failure"] == "timeout: 0 of 1 cubes rest in the box after 9.0 s"
    raised = RunSummary.raised("intent", 4, ValueError("bad value\nmore"))
    assert raised.to_dict() == {
        "method": "intent", "seed": 4, "success": False, "T": None,
        "failure": "error: ValueError: bad value", "error": True,
    }  # fmt: skip
