"""The reach grid: 1 cm cells at grasp height, IK-reachable, on the table, in the base frame."""

import copy
from pathlib import Path

import numpy as np
import pytest

from diagrams import layout
from diagrams.scenario import load_scenario
from models import human_model
from systems import reach_grid as rg

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(REPO / "scenarios/default.yaml")


@pytest.fixture(scope="module")
def grid(scenario):
    return layout.reach_grid(scenario)


def test_default_grid_has_thousands_of_1cm_cells_at_the_cube_centre_height(scenario, grid):
    assert grid.spacing == 0.01
    assert 3_000 <= len(grid) <= 7_000
    cells = grid.cells_world
    np.testing.assert_allclose(cells[:, 2], scenario.scene.cube_size / 2, atol=1e-12)
    np.testing.assert_allclose(grid.cells_base[:, 2], 0.90 + 0.0225, atol=1e-12)
    # Neighbouring cells are 1 cm apart on the base-frame lattice.
    steps = np.diff(np.unique(grid.cells_base[:, 0]))
    np.testing.assert_allclose(steps, 0.01, atol=1e-9)


def test_sampled_grid_cells_are_reachable_by_ik_and_far_outside_cells_are_not(scenario, grid):
    rng = np.random.default_rng(4)
    X = layout.human_base_pose(scenario)
    inside = grid.cells_world[rng.choice(len(grid), 25, replace=False)]
    assert all(human_model.human_hand_ik(p, X, scenario.human.height)[0] for p in inside)
    # Cells on the table at least 3 cm from every grid cell are out of reach.
    half = np.asarray(scenario.scene.table_size) / 2 - 0.03
    xy = rng.uniform(-half, half, size=(4000, 2))
    d = np.min(np.linalg.norm(xy[:, None, :] - grid.cells_world[None, ::7, :2], axis=2), axis=1)
    far = xy[(d > 0.03 + 0.07)][:25]  # the subsample of cells is at most 7 cm apart
    assert len(far) == 25
    points = np.column_stack([far, np.full(len(far), scenario.scene.cube_size / 2)])
    assert not any(human_model.human_hand_ik(p, X, scenario.human.height)[0] for p in points)


def test_every_spawnable_cube_centre_of_the_default_scene_lies_inside_the_mask(scenario, grid):
    region = np.asarray(scenario.scene.cube_region)
    lo, hi = region.min(axis=0), region.max(axis=0)
    xs, ys = np.meshgrid(
        np.arange(lo[0], hi[0] + 1e-9, 0.005), np.arange(lo[1], hi[1] + 1e-9, 0.005)
    )
    points = np.column_stack([xs.ravel(), ys.ravel()])
    points = points[layout.point_in_convex(region, points)]
    assert len(points) > 5_000
    assert grid.contains(points).all()
    cubes = layout.cube_layout(scenario)
    assert grid.contains(cubes[:, :2]).all()


def test_the_layout_sampler_spawns_only_inside_the_mask(scenario, grid):
    scene = copy.deepcopy(scenario.scene)
    # A cube region reaching well past the person's reach at the robot's end of the table.
    scene.cube_region = [[-0.38, -0.5], [0.4, -0.5], [0.4, 0.3], [-0.38, 0.3]]
    scene.box_xy = [-0.05, 0.48]
    unmasked = np.vstack([layout.random_layout(scene, s) for s in range(6)])
    assert not grid.contains(unmasked[:, :2]).all()  # the region alone is not enough
    masked = np.vstack([layout.random_layout(scene, s, spawn_mask=grid.contains) for s in range(6)])
    assert grid.contains(masked[:, :2]).all()


def test_grid_is_in_the_base_frame_and_follows_the_persons_placement(scenario, grid):
    np.testing.assert_array_equal(grid.lookup(grid.cells_world[:, :2]), np.arange(len(grid)))
    np.testing.assert_allclose(grid.to_base(grid.cells_world), grid.cells_base, atol=1e-12)
    moved = load_scenario(
        REPO / "scenarios/default.yaml",
        ["human.base_xy=[-0.62, 0.05]", "human.base_yaw=0.1"],
        validate=False,  # the moved person no longer reaches the whole cube region
    )
    other = layout.reach_grid(moved)
    # Same base-frame lattice and reach; only the table clip and the world mapping differ.
    common = np.intersect1d(
        np.ravel_multi_index(grid.indices.T, grid.mask.shape),
        np.ravel_multi_index(other.indices.T, other.mask.shape),
    )
    assert len(common) > 0.8 * len(grid)
    X = layout.human_base_pose(moved)
    np.testing.assert_allclose(
        other.cells_world, other.cells_base @ X.rotation().matrix().T + X.translation()
    )


def test_benchmark_grids_have_the_papers_9100_and_about_100000_cells(scenario, grid):
    paper = layout.rectangular_grid(scenario)
    assert len(paper) == 9_100 and paper.mask.shape == (65, 140)
    dense = layout.grid_with_cells(scenario, 100_000)
    assert 90_000 <= len(dense) <= 110_000
    assert len(layout.grid_with_cells(scenario, 9_100)) == 9_100
    # The dense grid covers the same region: its cells fall in cells of the 1 cm grid.
    assert grid.contains(dense.cells_world[::97, :2]).all()


def test_mask_is_cached_on_disk_by_height(scenario, grid):
    z = layout.grasp_height_in_base(scenario)
    path = rg._cache_path(scenario.human.height, z, rg.DEFAULT_SPACING)
    assert path.exists()
    with np.load(path) as data:
        assert int(data["ik_calls"]) < 0.5 * data["mask"].size  # the coarse-to-fine saving
        np.testing.assert_array_equal(data["mask"], rg.reachable_mask(1.69, z)[1])
