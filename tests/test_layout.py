"""Cube layouts: exact edge gaps, seeded reproducibility, region and box clearance."""

import numpy as np
import pytest

from diagrams import layout
from diagrams.scenario import Scenario


def test_gap_between_axis_aligned_squares_is_their_edge_distance():
    a = layout.square_corners(0.0, 0.0, 0.0, 0.04)
    b = layout.square_corners(0.10, 0.0, 0.0, 0.04)
    assert layout.polygon_gap(a, b) == pytest.approx(0.06)


def test_gap_to_a_square_rotated_45_degrees_uses_its_corner():
    a = layout.square_corners(0.0, 0.0, 0.0, 0.04)
    b = layout.square_corners(0.10, 0.0, np.pi / 4, 0.04)
    # b's corner points at a: it lies 0.02*sqrt(2) from b's centre.
    assert layout.polygon_gap(a, b) == pytest.approx(0.10 - 0.02 - 0.02 * np.sqrt(2))


def test_overlapping_squares_have_zero_gap():
    a = layout.square_corners(0.0, 0.0, 0.0, 0.04)
    b = layout.square_corners(0.03, 0.01, 0.3, 0.04)
    assert layout.polygon_gap(a, b) == 0.0


def test_polygon_area_and_point_test_on_a_unit_square():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    assert layout.polygon_area(square) == pytest.approx(1.0)
    inside = layout.point_in_convex(square, np.array([[0.5, 0.5], [1.5, 0.5], [0.0, 0.2]]))
    assert inside.tolist() == [True, False, True]
    assert layout.is_convex_ccw(square)
    assert not layout.is_convex_ccw(square[::-1])


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_random_layout_keeps_every_gap_inside_the_region_and_clear_of_the_box(seed):
    scene = Scenario().scene
    rows = layout.random_layout(scene, seed)
    assert rows.shape == (16, 3)
    region = np.asarray(scene.cube_region)
    assert layout.point_in_convex(region, rows[:, :2]).all()
    corners = [layout.square_corners(x, y, yaw, scene.cube_size) for x, y, yaw in rows]
    gaps = [
        layout.polygon_gap(corners[i], corners[j])
        for i in range(len(rows))
        for j in range(i + 1, len(rows))
    ]
    assert min(gaps) >= scene.min_edge_gap - 1e-9
    box = layout.box_footprint(scene)
    assert min(layout.polygon_gap(c, box) for c in corners) >= scene.box_clearance - 1e-9


def test_same_seed_gives_the_same_layout_and_another_seed_does_not():
    scene = Scenario().scene
    a = layout.random_layout(scene, 11)
    b = layout.random_layout(scene, 11)
    c = layout.random_layout(scene, 12)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.01
