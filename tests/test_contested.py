"""The contested scenes: 16 cubes clustered between the agents on every seeded layout, a person
choosing nearly uniformly and changing its mind, and the fast-robot variant differing only in
the robot's and the person's speeds."""

import dataclasses as dc

import numpy as np
import pytest

from diagrams import adapters, human_side, layout
from diagrams.collaboration import scenario_sha256, simulate
from diagrams.scenario import Scenario, load_scenario


@pytest.fixture(scope="module")
def contested():
    return load_scenario("scenarios/contested.yaml")


@pytest.mark.parametrize("seed", range(10))
def test_sixteen_cubes_fit_in_the_middle_on_every_paired_layout(contested, seed):
    scene = contested.scene
    cubes = layout.cube_layout(dc.replace(contested, seed=seed))
    assert cubes.shape == (16, 3)
    assert layout.point_in_convex(np.asarray(scene.cube_region), cubes[:, :2]).all()
    corners = [layout.square_corners(x, y, yaw, scene.cube_size) for x, y, yaw in cubes]
    gaps = [layout.polygon_gap(a, b) for i, a in enumerate(corners) for b in corners[i + 1 :]]
    assert min(gaps) >= 0.02 - 1e-9
    # Clustered: every cube within 31 x 42 cm, against the default's 39 x 74 cm region.
    extent = cubes[:, :2].max(axis=0) - cubes[:, :2].min(axis=0)
    assert np.all(extent <= [0.31, 0.42])


def test_the_person_chooses_nearly_uniformly_and_changes_its_mind(contested):
    core = human_side.simulated_human_core(contested)
    cubes = np.c_[layout.cube_layout(contested)[:, :2], np.full(16, 0.0225)]
    d = np.linalg.norm(cubes[:, :2] - core.home[:2], axis=1)
    w = np.exp(-d / core.behaviour.choice_scale)
    assert w.min() / w.max() > 0.96  # the far cubes nearly as likely as the near ones
    default = np.exp(-d / Scenario().human.choice_scale)
    assert default.min() / default.max() < 0.1  # the default person: near cubes first (0.05)
    assert core.behaviour.mind_change_rate == 0.2
    assert core.behaviour.robot_clearance == 0.12


def test_the_fast_robot_variant_differs_only_in_the_robots_and_the_persons_speeds(contested):
    fast = load_scenario("scenarios/contested_fast_robot.yaml")
    assert (fast.robot.tcp_speed, fast.robot.tcp_acceleration) == (2.0, 9.0)
    slow = adapters.human_behaviour(fast)
    assert slow.reach.duration_range == pytest.approx((0.9, 1.65))
    assert slow.carry.duration_range == pytest.approx((0.75, 1.5))
    fast.robot.tcp_speed, fast.robot.tcp_acceleration = 1.0, 4.5
    fast.human.movement_time_scale = 1.0
    assert scenario_sha256(fast) == scenario_sha256(contested)
    assert adapters.human_behaviour(fast) == adapters.human_behaviour(contested)


def test_a_run_summary_counts_mind_changes_apart_from_retargets():
    scenario = load_scenario(
        "scenarios/test_collab_6.yaml",
        ["human.mind_change_rate=1.0", "human.mind_change_fraction=[0.2, 0.2]"],
    )
    summary = simulate(scenario, duration=3.0).summary()
    # Every reach changes target a fifth of the way: by 3 s the first reach (after its looks)
    # has changed once; the robot has taken no cube of the person's.
    assert summary["mind_changes"] == 1 and summary["retargets"] == 0
    solo = load_scenario("scenarios/test_solo_robot_6.yaml")
    solo_summary = simulate(solo, duration=0.5).summary()
    assert solo_summary["mind_changes"] is None and solo_summary["retargets"] is None
