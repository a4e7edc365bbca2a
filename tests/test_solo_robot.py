"""The robot in the full Diagram: it carries a held cube within 5 mm of its TCP into the box,
the run ends with every cube at rest in the box, and ``solo_robot`` packs whole scenes."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams import adapters
from diagrams.collaboration import MakeCollaborationDiagram, cube_poses, simulate
from diagrams.scenario import ScenarioError, SoloRobot, load_scenario
from systems import packing_task as task
from systems.solo_robot_supervisor import next_cube

REPO = Path(__file__).resolve().parents[1]


def _one_cube_scenario():
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    scenario.scene.cube_count = 1
    scenario.scene.cubes = [scenario.scene.cubes[1]]
    scenario.supervisor.method = SoloRobot()
    return scenario


@pytest.fixture(scope="module")
def one_cube_run():
    """One cube, packed by the robot alone; logged every 20 ms."""
    scenario = _one_cube_scenario()
    built = MakeCollaborationDiagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    plant = built.plant
    plant_context = plant.GetMyContextFromRoot(context)
    tcp = plant.GetFrameByName("tcp", built.scene.gripper)
    body = built.scene.cube_bodies[0]
    controller_context = built.controller.GetMyContextFromRoot(context)
    simulator.Initialize()
    log = []
    for t in np.arange(0.02, 6.0, 0.02):
        simulator.AdvanceTo(t)
        status = built.controller.GetOutputPort("status").Eval(controller_context)
        log.append(
            (
                t,
                tcp.CalcPoseInWorld(plant_context),
                plant.EvalBodyPoseInWorld(plant_context, body),
                int(status[task.STATUS_PHASE]),
                int(status[task.STATUS_HELD]),
            )
        )
        if built.logger.finished(built.logger.GetMyContextFromRoot(context)):
            break
    return scenario, built, context, log


def test_held_cube_stays_within_5mm_of_the_tcp_through_the_transport(one_cube_run):
    _, _, _, log = one_cube_run
    carried = [(X_WT, X_WC) for _, X_WT, X_WC, phase, held in log if phase == task.TRANSPORT]
    assert all(held == 0 for *_, phase, held in log if phase == task.TRANSPORT)
    X_TC0 = carried[0][0].inverse() @ carried[0][1]
    deviation = [
        np.linalg.norm((X_WT @ X_TC0).translation() - X_WC.translation()) for X_WT, X_WC in carried
    ]
    travel = np.linalg.norm(carried[-1][0].translation() - carried[0][0].translation())
    assert travel > 0.3  # the TCP really carried it across the table
    assert max(deviation) < 0.005
    assert np.linalg.norm(X_TC0.translation()) < 0.005  # grasped at its centre


def test_released_cube_rests_in_the_box_and_the_robot_is_back_home(one_cube_run):
    scenario, built, context, log = one_cube_run
    box = adapters.box_region(scenario)
    final = cube_poses(built, context)[0]
    assert box.contains(final[None, 4:7])[0]
    assert final[6] == pytest.approx(box.floor_z + scenario.scene.cube_size / 2, abs=0.002)
    assert log[-1][3] == task.IDLE
    home = built.plant.GetPositions(built.plant.GetMyContextFromRoot(context), built.scene.ur5e)
    np.testing.assert_allclose(home, scenario.robot.home_posture, atol=0.02)


def test_the_run_finishes_at_the_end_of_the_retreat_with_the_phases_in_order(one_cube_run):
    _, built, context, _ = one_cube_run
    record = built.logger.read(built.logger.GetMyContextFromRoot(context))
    assert record.finished and record.cubes_in_box == 1
    robot = record.phases["robot"]
    names = [row[0] for row in robot]
    assert names == ["idle", "reach", "grasp", "transport", "release", "retreat"]
    assert all(row[3] == 0 for row in robot[1:])
    for before, after in zip(robot, robot[1:], strict=False):
        assert after[1] == before[2]  # contiguous intervals
    assert record.first_motion == robot[1][1]
    assert record.finish_time == pytest.approx(robot[-1][2])  # the retreat's end
    assert record.T == pytest.approx(robot[-1][2] - robot[1][1])
    assert 3.0 < record.T < 5.0
    assert record.phases["human"] == [["idle", 0.0, record.finish_time, -1]]
    assert record.conflicts == 0
    # At least 10 cm; the resting hand is off the table edge, beside the cube region.
    assert record.min_separation is not None and record.min_separation >= 0.10


def test_two_contexts_run_independently_and_reinitialising_reproduces_the_run():
    built = MakeCollaborationDiagram(_one_cube_scenario())
    a, b = Simulator(built.diagram), Simulator(built.diagram)
    a.Initialize()
    a.AdvanceTo(1.5)
    b.Initialize()
    b.AdvanceTo(0.7)
    a.AdvanceTo(1.8)
    first = cube_poses(built, a.get_context())
    a.get_mutable_context().SetTimeStateAndParametersFrom(built.diagram.CreateDefaultContext())
    a.Initialize()
    a.AdvanceTo(1.8)
    np.testing.assert_allclose(cube_poses(built, a.get_context()), first, atol=1e-12)
    assert first[0, 6] > 0.1  # it is being carried at 1.8 s
    assert b.get_context().get_time() == pytest.approx(0.7)


def test_solo_robot_scenario_loads_and_a_bad_max_attempts_names_its_field():
    scenario = load_scenario(REPO / "scenarios/solo_robot.yaml")
    assert isinstance(scenario.supervisor.method, SoloRobot)
    with pytest.raises(ScenarioError, match="supervisor.method.max_attempts: must be at least 1"):
        load_scenario(
            REPO / "scenarios/solo_robot.yaml",
            ["supervisor.method=!SoloRobot {max_attempts: 0}"],
        )
    with pytest.raises(ScenarioError, match=r"robot.tcp_speed: must be in \[0.05, 2.0\]"):
        load_scenario(REPO / "scenarios/solo_robot.yaml", ["robot.tcp_speed=5"])


@pytest.mark.slow
def test_solo_robot_packs_every_cube_of_a_six_cube_scene():
    result = simulate(load_scenario(REPO / "scenarios/test_solo_robot_6.yaml"))
    summary = result.summary()
    assert summary["success"] and summary["cubes_in_box"] == 6
    robot = summary["phases"]["robot"]
    cycles = [row[3] for row in robot if row[0] == "reach"]
    assert sorted(cycles) == list(range(6))  # each cube once
    assert [row[0] for row in robot if row[0] != "idle"] == [
        "reach",
        "grasp",
        "transport",
        "release",
        "retreat",
    ] * 6
    assert 6 * 3.6 < summary["T"] < 6 * 4.5
    assert summary["conflicts"] == 0


@pytest.mark.slow
def test_solo_robot_on_the_default_scene_takes_the_papers_time_plus_the_safety_slowdown():
    result = simulate(load_scenario(REPO / "scenarios/solo_robot.yaml"))
    assert result.success and result.log.cubes_in_box == 16
    # The motion is calibrated to the paper's 64.5 s; speed and separation monitoring then slows
    # the robot near the person standing by at the table (about 65 % of the time): 71 s here.
    assert 0.95 * 64.5 < result.log.T < 1.15 * 64.5
    assert result.safety.violations == 0


def test_next_cube_is_the_nearest_outside_the_box_with_attempts_left():

    poses = np.array([[0.0, 0.0, 0.02, 0.0], [0.2, 0.0, 0.02, 0.0], [0.1, 0.0, 0.02, 0.0]])
    base = np.array([0.3, 0.0])
    attempts = np.zeros(3)
    assert next_cube(poses, np.array([False, False, False]), attempts, base, 3) == 1
    assert next_cube(poses, np.array([False, True, False]), attempts, base, 3) == 2
    assert next_cube(poses, np.array([False, True, False]), np.array([0, 0, 3]), base, 3) == 0
    assert next_cube(poses, np.array([True, True, True]), attempts, base, 3) is None
