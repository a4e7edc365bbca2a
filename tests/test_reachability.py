"""Both arms reach the cube region (corners plus 50 seeded points) and the box opening, by IK."""

from pathlib import Path

import numpy as np
import pytest

from diagrams import layout
from diagrams.scenario import load_scenario
from models import human_model, ur5e_model

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(REPO / "scenarios/default.yaml")


def _region_samples(scenario, n=50, seed=0):
    region = np.asarray(scenario.scene.cube_region)
    rng = np.random.default_rng(seed)
    lo, hi = region.min(axis=0), region.max(axis=0)
    points = []
    while len(points) < n:
        p = rng.uniform(lo, hi)
        if layout.point_in_convex(region, p)[0]:
            points.append(p)
    return np.vstack([region, np.array(points)])


def test_human_hand_reaches_region_corners_and_50_points_within_5mm(scenario):
    X = layout.human_base_pose(scenario)
    z = scenario.scene.cube_size / 2
    errors = []
    for x, y in _region_samples(scenario):
        ok, _q, err = human_model.human_hand_ik(np.array([x, y, z]), X, scenario.human.height)
        errors.append(err if ok else np.inf)
    assert max(errors) <= 0.005


@pytest.mark.parametrize("height_above", [0.0, layout.PRE_GRASP_HEIGHT])
def test_ur5e_reaches_region_tool_down_at_grasp_and_pregrasp_heights(scenario, height_above):
    X = layout.robot_base_pose(scenario)
    z = scenario.scene.cube_size / 2 + height_above
    errors = []
    for x, y in _region_samples(scenario):
        ok, _q, err = ur5e_model.ur5e_tool_down_ik(np.array([x, y, z]), X)
        errors.append(err if ok else np.inf)
    assert max(errors) <= 0.002


def test_both_arms_reach_the_box_opening(scenario):
    target = layout.box_release_point(scenario.scene)
    ok_h, _, err_h = human_model.human_hand_ik(target, layout.human_base_pose(scenario))
    ok_r, _, err_r = ur5e_model.ur5e_tool_down_ik(target, layout.robot_base_pose(scenario))
    assert ok_h and err_h <= 0.005
    assert ok_r and err_r <= 0.002


def test_a_point_beyond_the_table_is_out_of_both_reaches(scenario):
    target = np.array([0.0, -0.9, 0.02])
    assert not human_model.human_hand_ik(target, layout.human_base_pose(scenario))[0]
    assert not ur5e_model.ur5e_tool_down_ik(
        np.array([-0.9, 0.5, 0.02]), layout.robot_base_pose(scenario)
    )[0]
