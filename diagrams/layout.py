"""Cube layouts on the table: seeded random placement, explicit-pose checks, reachability, and
the scenario's reach grid (:func:`reach_grid`: the cells of :class:`systems.reach_grid.ReachGrid`
that the person reaches and that lie on the table).

A cube is a square footprint (centre x, y and yaw) of edge ``cube_size``. Two cubes are "5 cm
apart" when the edge-to-edge distance of their footprints is at least ``min_edge_gap``
(the task's spacing rule); the distance is exact for any pair of yaws. Cube centres lie in the scenario's
``cube_region``, a convex polygon that both arms reach (checked by inverse kinematics at its
vertices here and, sampled, by the tests).
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from diagrams.errors import ScenarioError
from models import human_model, ur5e_model
from models.scene_models import BOX_WALL
from systems.reach_grid import DEFAULT_SPACING, ReachGrid, reachable_mask

PRE_GRASP_HEIGHT = 0.10  # pre-grasp TCP height above the cube centre, m
BOX_RELEASE_HEIGHT = 0.06  # release point above the box rim, m
_RNG_STREAM_LAYOUT = 1  # seeds are combined as [scenario seed, stream] per random use


class LayoutError(ValueError):
    """No layout satisfies the scene's constraints; the message says why."""


# ------------------------------------------------------------------------------ geometry


def square_corners(x: float, y: float, yaw: float, size: float) -> np.ndarray:
    """(4, 2) corners of a square footprint, counter-clockwise."""
    h = size / 2
    local = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def is_convex_ccw(polygon: np.ndarray) -> bool:
    p = np.asarray(polygon, dtype=float)
    edges = np.roll(p, -1, axis=0) - p
    nxt = np.roll(edges, -1, axis=0)
    cross = edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]
    return bool(np.all(cross > 0))


def polygon_area(polygon: np.ndarray) -> float:
    p = np.asarray(polygon, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return float(0.5 * (x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def point_in_convex(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether each of ``points`` (N, 2) lies inside the convex CCW polygon."""
    p = np.asarray(polygon, dtype=float)
    pts = np.atleast_2d(points)
    edges = np.roll(p, -1, axis=0) - p
    rel = pts[:, None, :] - p[None, :, :]
    cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
    return np.all(cross >= 0, axis=1)


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances from points p (N, 2) to segments a-b (M, 2 each) -> (N, M)."""
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(ap * ab[None], axis=2) / np.sum(ab * ab, axis=1)[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - closest, axis=2)


def _overlap(pa: np.ndarray, pb: np.ndarray) -> bool:
    """Separating-axis test for two convex CCW polygons."""
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        proj_a, proj_b = pa @ normals.T, pb @ normals.T
        if np.any(
            (proj_a.max(axis=0) < proj_b.min(axis=0)) | (proj_b.max(axis=0) < proj_a.min(axis=0))
        ):
            return False
    return True


def polygon_gap(pa: np.ndarray, pb: np.ndarray) -> float:
    """Edge-to-edge distance of two convex polygons; 0 when they touch or overlap."""
    if _overlap(pa, pb):
        return 0.0
    d1 = _segment_point_distance(pb, np.roll(pb, -1, axis=0), pa).min()
    d2 = _segment_point_distance(pa, np.roll(pa, -1, axis=0), pb).min()
    return float(min(d1, d2))


def box_footprint(scene) -> np.ndarray:
    """(4, 2) outer footprint of the box (inner size plus walls)."""
    ix, iy, _ = scene.box_inner_size
    c, s = np.cos(scene.box_yaw), np.sin(scene.box_yaw)
    hx, hy = ix / 2 + BOX_WALL, iy / 2 + BOX_WALL
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(scene.box_xy)


# ------------------------------------------------------------------------------ layouts


def _conflicts(scene, x, y, yaw, placed: list[np.ndarray]) -> str | None:
    corners = square_corners(x, y, yaw, scene.cube_size)
    for j, other in enumerate(placed):
        gap = polygon_gap(corners, other)
        if gap < scene.min_edge_gap - 1e-9:
            return f"is {gap * 100:.1f} cm from cube {j} (min_edge_gap {scene.min_edge_gap * 100:.1f} cm)"
    box_gap = polygon_gap(corners, box_footprint(scene))
    if box_gap < scene.box_clearance - 1e-9:
        return f"is {box_gap * 100:.1f} cm from the box (box_clearance {scene.box_clearance * 100:.1f} cm)"
    return None


def random_layout(
    scene, seed: int, max_restarts: int = 25, tries_per_cube: int = 300, spawn_mask=None
) -> np.ndarray:
    """A seeded random layout: (cube_count, 3) rows [x, y, yaw] inside ``cube_region``.

    Random sequential placement with restarts; raises :class:`LayoutError` saying how much
    region there is when no layout is found. ``spawn_mask``: an optional test of world (x, y)
    rows (e.g. ``ReachGrid.contains``, the person's reach grid); centres must pass it too.
    """
    region = np.asarray(scene.cube_region, dtype=float)
    lo, hi = region.min(axis=0), region.max(axis=0)
    rng = np.random.default_rng([seed, _RNG_STREAM_LAYOUT])
    for _ in range(max_restarts):
        placed_rows: list[tuple[float, float, float]] = []
        placed: list[np.ndarray] = []
        for _cube in range(scene.cube_count):
            for _try in range(tries_per_cube):
                x, y = rng.uniform(lo, hi)
                yaw = rng.uniform(-np.pi / 4, np.pi / 4)
                if not point_in_convex(region, np.array([x, y]))[0]:
                    continue
                if spawn_mask is not None and not spawn_mask(np.array([[x, y]]))[0]:
                    continue
                if _conflicts(scene, x, y, yaw, placed) is None:
                    placed_rows.append((x, y, yaw))
                    placed.append(square_corners(x, y, yaw, scene.cube_size))
                    break
            else:
                break
        if len(placed_rows) == scene.cube_count:
            return np.asarray(placed_rows)
    area = polygon_area(region)
    per_cube = (scene.cube_size + scene.min_edge_gap) ** 2
    raise LayoutError(
        f"scene.cube_region: cannot place {scene.cube_count} cubes of "
        f"{scene.cube_size * 100:.1f} cm with {scene.min_edge_gap * 100:.1f} cm edge gaps: the "
        f"shared region is {area:.3f} m^2, and a random layout of {scene.cube_count} needs "
        f"roughly {scene.cube_count * per_cube / 0.5:.3f} m^2 (enlarge the region, or lower "
        f"scene.cube_count or scene.min_edge_gap)"
    )


def cube_layout(scenario) -> np.ndarray:
    """The scenario's cubes as (N, 3) rows [x, y, yaw]: explicit ones, or the seeded layout.

    A seeded layout spawns only inside the person's reach grid (``systems/reach_grid.py``).
    """
    scene = scenario.scene
    if scene.cubes:
        return np.asarray(scene.cubes, dtype=float)
    return random_layout(scene, scenario.seed, spawn_mask=reach_grid(scenario).contains)


def check_explicit_cubes(scenario, source: str) -> None:
    """Explicit cubes must match cube_count, lie in the region, keep their gaps, be reachable."""
    scene = scenario.scene
    rows = np.asarray(scene.cubes, dtype=float)
    errors = []
    if len(rows) != scene.cube_count:
        errors.append(
            f"scene.cubes: {len(rows)} cubes given but scene.cube_count is {scene.cube_count}"
        )
    region = np.asarray(scene.cube_region, dtype=float)
    placed: list[np.ndarray] = []
    for i, (x, y, yaw) in enumerate(rows):
        if not point_in_convex(region, np.array([x, y]))[0]:
            errors.append(
                f"scene.cubes[{i}]: ({x:.3f}, {y:.3f}) is outside scene.cube_region, "
                "the region both arms reach"
            )
        problem = _conflicts(scene, x, y, yaw, placed)
        if problem is not None:
            errors.append(f"scene.cubes[{i}]: overlaps: it {problem}")
        placed.append(square_corners(x, y, yaw, scene.cube_size))
    if not errors:
        for i, (x, y, _yaw) in enumerate(rows):
            problem = _unreachable(scenario, (x, y, scene.cube_size / 2))
            if problem:
                errors.append(f"scene.cubes[{i}]: ({x:.3f}, {y:.3f}) {problem}")
    if errors:
        raise ScenarioError(f"{source}: " + f"\n{source}: ".join(errors))


# ------------------------------------------------------------------------ reachability


def human_base_pose(scenario) -> RigidTransform:
    """X_W_HumanBase: the floor point between the person's feet."""
    h = scenario.human
    return RigidTransform(
        RotationMatrix.MakeZRotation(h.base_yaw),
        [h.base_xy[0], h.base_xy[1], -scenario.scene.table_height],
    )


def robot_base_pose(scenario) -> RigidTransform:
    """X_W_RobotBase: the UR5e ``base_link`` on the table."""
    r = scenario.robot
    return RigidTransform(RotationMatrix.MakeZRotation(r.base_yaw), list(r.base_xyz))


@functools.lru_cache(maxsize=4096)
def _human_reaches(height, base, target) -> float:
    X = RigidTransform(RotationMatrix.MakeZRotation(base[3]), list(base[:3]))
    ok, _q, err = human_model.human_hand_ik(np.array(target), X, height=height)
    return -1.0 if ok else err


@functools.lru_cache(maxsize=4096)
def _robot_reaches(base, target) -> float:
    X = RigidTransform(RotationMatrix.MakeZRotation(base[3]), list(base[:3]))
    ok, _q, err = ur5e_model.ur5e_tool_down_ik(np.array(target), X)
    return -1.0 if ok else err


def _key(scenario):
    h, r = scenario.human, scenario.robot
    hb = (h.base_xy[0], h.base_xy[1], -scenario.scene.table_height, h.base_yaw)
    rb = (*r.base_xyz, r.base_yaw)
    return float(h.height), tuple(map(float, hb)), tuple(map(float, rb))


def _unreachable(scenario, target, robot_heights=(0.0, PRE_GRASP_HEIGHT)) -> str | None:
    """None when both arms reach ``target`` (robot tool-down, also at pre-grasp height)."""
    height, hb, rb = _key(scenario)
    err = _human_reaches(height, hb, tuple(map(float, target)))
    if err >= 0:
        return f"is out of the human's reach (the hand misses it by {err * 100:.1f} cm)"
    for dz in robot_heights:
        t = (float(target[0]), float(target[1]), float(target[2] + dz))
        err = _robot_reaches(rb, t)
        if err >= 0:
            return (
                f"is out of the robot's tool-down reach at {dz * 100:.0f} cm above the grasp "
                f"point (misses by {err * 100:.1f} cm)"
            )
    return None


def box_release_point(scene) -> np.ndarray:
    """Where a hand or tool lets a cube go: above the box centre, clear of its rim."""
    depth = scene.box_inner_size[2]
    return np.array([scene.box_xy[0], scene.box_xy[1], depth + BOX_RELEASE_HEIGHT])


def check_reachability(scenario, source: str) -> None:
    """Both arms reach every vertex of ``cube_region`` and the box opening (by IK)."""
    scene = scenario.scene
    errors = []
    z = scene.cube_size / 2
    for i, (x, y) in enumerate(np.asarray(scene.cube_region, dtype=float)):
        problem = _unreachable(scenario, (x, y, z))
        if problem:
            errors.append(f"scene.cube_region[{i}]: vertex ({x:.3f}, {y:.3f}) {problem}")
    problem = _unreachable(scenario, box_release_point(scene), robot_heights=(0.0,))
    if problem:
        errors.append(f"scene.box_xy: the box opening {problem}")
    if errors:
        raise ScenarioError(f"{source}: " + f"\n{source}: ".join(errors))


# ------------------------------------------------------------------------ reach grid


def grasp_height_in_base(scenario) -> float:
    """Height of a cube centre above the floor the person stands on, m (base-frame z)."""
    return float(scenario.scene.table_height + scenario.scene.cube_size / 2)


def _on_table(scenario, X_W_base: RigidTransform, points_base: np.ndarray) -> np.ndarray:
    """Whether each base-frame point's world (x, y) lies on the table top, half a cube in."""
    scene = scenario.scene
    half = np.asarray(scene.table_size, dtype=float) / 2 - scene.cube_size / 2
    p = points_base @ X_W_base.rotation().matrix().T + X_W_base.translation()
    return np.all(np.abs(p[:, :2]) <= half + 1e-9, axis=1)


def reach_grid(scenario, spacing: float = DEFAULT_SPACING) -> ReachGrid:
    """The scenario's reach grid: cells the reaching hand reaches (IK) that lie on the table
    (``human.hand`` right: the left arm's cells mirrored across the person's sagittal plane)."""
    height = float(scenario.human.height)
    z = grasp_height_in_base(scenario)
    origin, reach = reachable_mask(height, z, spacing)
    X = human_base_pose(scenario)
    mirror = getattr(scenario.human, "hand", "left") == "right"
    ij = np.argwhere(np.ones(reach.shape, dtype=bool))
    pts = np.concatenate([(origin + ij) * spacing, np.full((len(ij), 1), z)], axis=1)
    if mirror:
        pts[:, 1] *= -1.0  # where the right hand's cell lies in the (unmirrored) base frame
    mask = reach & _on_table(scenario, X, pts).reshape(reach.shape)
    return ReachGrid(
        spacing=float(spacing),
        z=z,
        origin=origin,
        mask=mask,
        X_W_base=X,
        height=height,
        mirror=mirror,
    )


def rectangular_grid(
    scenario, shape: tuple[int, int] = (65, 140), spacing: float = DEFAULT_SPACING
) -> ReachGrid:
    """Every cell of a ``shape`` rectangle (benchmarks; default: the paper's 9,100 cells).

    Centred on the scenario's reach grid's bounding box, in the same base frame and height;
    cells need not be reachable.
    """
    base = reach_grid(scenario)
    idx = base.indices
    centre = (base.origin + (idx.min(axis=0) + idx.max(axis=0)) / 2) * base.spacing
    origin = np.rint(centre / spacing - (np.array(shape) - 1) / 2).astype(int)
    return dc.replace(base, spacing=float(spacing), origin=origin, mask=np.ones(shape, dtype=bool))


def grid_with_cells(scenario, cells: int) -> ReachGrid:
    """A benchmark grid of about ``cells`` cells over the same reachable region.

    ``9_100`` gives the paper's rectangle (:func:`rectangular_grid`); any other count resamples
    the 1 cm reach grid at the spacing that yields it (e.g. ``100_000``: about 2.2 mm).
    """
    if cells == 9_100:
        return rectangular_grid(scenario)
    grid = reach_grid(scenario)
    return grid.resampled(grid.spacing * float(np.sqrt(len(grid) / cells)))
