"""The task logger: exact phase intervals from a scripted run, cubes at rest in the box, the
finish (T) and the timeout reported as a failure."""

from pathlib import Path

import numpy as np
import pytest

from diagrams import adapters
from diagrams.collaboration import simulate
from diagrams.scenario import Scripted, load_scenario
from systems import packing_task as task
from systems.task_logger import nearest_point_on_polyline, point_polyline_distance
from tests.scripts import human_carry_waypoints

REPO = Path(__file__).resolve().parents[1]

# The script's ground truth, deliberately off the logger's 10 ms grid: [t, holder, phase, cube].
PHASES = [
    [0.003, 1, task.REACH, 0],
    [1.707, 1, task.GRASP, 0],
    [2.0, 1, task.TRANSPORT, 0],
    [4.4, 1, task.RELEASE, 0],
    [4.6, 1, task.RETREAT, 0],
    [5.603, 1, task.IDLE, -1],
]


@pytest.fixture(scope="module")
def scripted_run():
    """The human's hand carries the only cube into the box; the robot stays home."""
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    scenario.scene.cube_count = 1
    scenario.scene.cubes = [scenario.scene.cubes[0]]
    waypoints = human_carry_waypoints(scenario)
    scenario.supervisor.method = Scripted(
        human_waypoints=waypoints, grasps=[[1.707, 1, 0], [4.4, 1, -1]], phases=PHASES
    )
    return simulate(scenario, duration=8.0)


def test_logged_phases_of_a_scripted_run_are_exactly_the_scripts(scripted_run):
    phases = scripted_run.log.phases
    expected = [["idle", 0.0, 0.003, -1]] + [
        [task.PHASE_NAMES[int(p)], t, PHASES[i + 1][0], int(c)]
        for i, (t, _, p, c) in enumerate(PHASES[:-1])
    ]
    assert phases["human"] == expected
    assert phases["robot"] == [["idle", 0.0, 5.603, -1]]


def test_the_run_ends_when_the_cube_rests_in_the_box_and_both_agents_are_home(scripted_run):
    log = scripted_run.log
    assert scripted_run.success and log.finished
    assert log.cubes_in_box == 1
    assert log.first_motion == 0.003
    assert log.finish_time == 5.603  # the retreat's end: the cube came to rest before it
    assert log.T == pytest.approx(5.6, abs=1e-9)
    # The simulation stopped within one logger period and one plant step of the finish.
    assert 5.603 <= scripted_run.sim_time <= 5.603 + 0.01 + 0.005 + 1e-9
    summary = scripted_run.summary()
    assert summary["T"] == log.T and summary["conflicts"] == 0
    assert summary["min_separation"] > 0.05


def test_a_run_that_does_not_finish_is_a_timeout_failure():
    result = simulate(load_scenario(REPO / "scenarios/test_small.yaml"), duration=0.3)
    summary = result.summary()
    assert not result.success
    assert summary["T"] is None and summary["cubes_in_box"] == 0
    assert summary["failure"].startswith("timeout: 0 of 4 cubes rest in the box")
    assert result.sim_time == pytest.approx(0.3)


def test_point_polyline_distance_takes_the_nearest_segment():
    chain = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    assert point_polyline_distance(np.array([0.5, 0.2, 0.0]), chain) == pytest.approx(0.2)
    assert point_polyline_distance(np.array([1.3, 0.5, 0.0]), chain) == pytest.approx(0.3)
    assert point_polyline_distance(np.array([-0.3, -0.4, 0.0]), chain) == pytest.approx(0.5)
    # Equidistant from both segments: the first one's point; plain lists work as arrays do.
    assert nearest_point_on_polyline([1.5, -0.5, 0.0], chain.tolist()).tolist() == [1.0, 0.0, 0.0]
    assert point_polyline_distance([1.0, 0.5, 0.4], chain) == pytest.approx(0.4)
    # A degenerate segment (a repeated vertex) is a point.
    assert point_polyline_distance([0.0, 0.0, 0.3], chain[[0, 0]]) == pytest.approx(0.3)


def test_box_region_contains_only_centres_over_the_floor_and_below_the_rim():
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    box = adapters.box_region(scenario)
    cx, cy = scenario.scene.box_xy
    points = np.array([[cx, cy, 0.03], [cx + 0.12, cy, 0.03], [cx + 0.14, cy, 0.03], [cx, cy, 0.2]])
    assert list(box.contains(points)) == [True, True, False, False]
    slots = box.slots(scenario.scene.cube_size, 16)
    assert len(slots) == 16 and box.contains(slots).all()
    # Neighbouring slots leave at least 1.5 cm between box-aligned cubes.
    pitch = np.min(np.linalg.norm(slots[1:, :2] - slots[0, :2], axis=1))
    assert pitch - scenario.scene.cube_size >= 0.015
