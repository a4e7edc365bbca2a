"""The reach grid: the one set of candidate targets every later part uses.

Cells are squares of ``spacing`` (1 cm by default) at the grasp height (a cube centre's height,
``table_height + cube_size / 2`` above the floor) on an axis-aligned lattice in the human's
**base frame** (``human_base``: on the floor between the feet, x forward, y to the left), with a
cell centre at every integer multiple of the spacing. A cell belongs to the grid when

* the person's left hand reaches its centre: Drake's ``InverseKinematics`` with the model's
  joint limits (:func:`models.human_model.human_hand_ik`, position only, within
  :data:`IK_TOLERANCE`), found independently of the generator; and
* its centre lies on the table top, inset by half a cube (a cube centred there rests wholly on
  the table), for the scenario's placement of the person (``diagrams.layout.reach_grid`` builds
  a scenario's grid from :func:`reachable_mask` and the table).

The IK part depends only on the person's height and the grasp height, so it is computed once per
pair and cached on disk (:func:`reachable_mask`): IK on a coarse lattice (every
:data:`COARSE_FACTOR`-th node), cells whose coarse square has all four corners alike take their
value, and every cell in a mixed square is solved by IK itself. The cache lives in the user
cache directory (:func:`systems.cache.cache_dir`).

Benchmark grids of other spacings and sizes: :meth:`ReachGrid.resampled` (same region, another
spacing, e.g. about 100,000 cells); ``diagrams.layout`` builds the scenario's grids, among them
the paper's 65 x 140 = 9,100-cell rectangle.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import hashlib
import logging
import os
import pathlib
import zipfile

import numpy as np
from pydrake.math import RigidTransform

from models import human_model
from systems.cache import cache_dir

DEFAULT_SPACING = 0.01  # m
IK_TOLERANCE = 0.005  # m: as the scenario's reachability checks
COARSE_FACTOR = 4  # coarse IK lattice step, in cells
_MASK_VERSION = 1  # bump when the mask's definition changes (invalidates the cache)
_log = logging.getLogger(__name__)  # unconfigured: Python prints its warnings as bare lines


def _search_box(height: float) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame (x, y) bounds that hold everything the hand reaches at table height."""
    seg = human_model.segment_lengths(height)
    reach = seg["upper_arm"] + seg["forearm"] + seg["hand"] / 2 + 0.2 * height  # + trunk lean
    y_shoulder = seg["shoulder_width"] / 2
    return np.array([-0.1 * height, y_shoulder - reach]), np.array([reach, y_shoulder + reach])


def _ik_reaches(points: np.ndarray, height: float) -> np.ndarray:
    """Whether the hand reaches each base-frame point (N, 3), by Drake IK."""
    X = RigidTransform()
    return np.array(
        [human_model.human_hand_ik(p, X, height, tolerance=IK_TOLERANCE)[0] for p in points],
        dtype=bool,
    )


def _compute_mask(height: float, z: float, spacing: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(origin index (2,), mask (nx, ny), IK calls) for the whole search box."""
    lo, hi = _search_box(height)
    k = COARSE_FACTOR
    i0 = np.floor(lo / (spacing * k)).astype(int) * k  # lattice indices, multiples of k
    i1 = np.ceil(hi / (spacing * k)).astype(int) * k
    nx, ny = (i1 - i0) + 1
    cx, cy = np.arange(0, nx, k), np.arange(0, ny, k)
    coarse_xy = (i0 + np.stack(np.meshgrid(cx, cy, indexing="ij"), axis=-1)) * spacing
    coarse_pts = np.concatenate(
        [coarse_xy.reshape(-1, 2), np.full((coarse_xy[..., 0].size, 1), z)], axis=1
    )
    coarse = _ik_reaches(coarse_pts, height).reshape(len(cx), len(cy))
    calls = coarse.size

    # Each fine cell takes the value of its coarse square when the square's corners agree.
    gx, gy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ax, ay = np.minimum(gx // k, len(cx) - 2), np.minimum(gy // k, len(cy) - 2)
    corners = np.stack(
        [coarse[ax, ay], coarse[ax + 1, ay], coarse[ax, ay + 1], coarse[ax + 1, ay + 1]]
    )
    mask = corners.all(axis=0)
    mixed = corners.any(axis=0) & ~mask
    on_coarse = (gx % k == 0) & (gy % k == 0)
    mask[on_coarse] = coarse[gx[on_coarse] // k, gy[on_coarse] // k]
    todo = mixed & ~on_coarse
    idx = np.argwhere(todo)
    pts = np.concatenate([(i0 + idx) * spacing, np.full((len(idx), 1), z)], axis=1)
    mask[todo] = _ik_reaches(pts, height)
    calls += len(idx)
    return i0, mask, calls


def _cache_path(height: float, z: float, spacing: float) -> pathlib.Path:
    key = f"v{_MASK_VERSION} H={height:.4f} z={z:.4f} s={spacing:.5f} tol={IK_TOLERANCE}"
    digest = hashlib.sha1(key.encode()).hexdigest()[:10]
    return cache_dir() / f"reach_mask_H{height:.3f}_z{z:.3f}_s{spacing * 1000:.1f}mm_{digest}.npz"


@functools.lru_cache(maxsize=16)
def reachable_mask(
    height: float, z: float, spacing: float = DEFAULT_SPACING
) -> tuple[np.ndarray, np.ndarray]:
    """(origin index (2,), mask (nx, ny)): base-frame cells at height ``z`` the hand reaches.

    Cell (i, j) is centred at ``(origin + (i, j)) * spacing``. Computed by IK once and cached
    on disk (about 3,000 IK calls, 10 s, for 1 cm cells); later calls load the file. A cache
    file that cannot be read or holds no valid mask is computed again, with a warning line.
    """
    height, z, spacing = float(height), float(z), float(spacing)
    path = _cache_path(height, z, spacing)
    if path.exists():
        try:
            return _load_mask(path)
        except ValueError as e:
            _log.warning("hrc: warning: %s: %s; the reach grid is computed again", path, e)
    origin, mask, calls = _compute_mask(height, z, spacing)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez_compressed(tmp, origin=origin, mask=mask, ik_calls=calls)
    os.replace(tmp, path)
    return origin, mask


def _load_mask(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    """(origin, mask) of a cache file; ValueError saying what is wrong with it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            origin, mask = data["origin"], data["mask"]
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        raise ValueError(f"damaged cache file ({type(e).__name__}: {e})") from None
    if origin.shape != (2,) or origin.dtype.kind != "i":
        raise ValueError(f"damaged cache file (origin {origin.dtype} {origin.shape})")
    if mask.ndim != 2 or mask.dtype != bool or not mask.any():
        raise ValueError(f"damaged cache file (mask {mask.dtype} {mask.shape}, none set)")
    return origin, mask


@dc.dataclass(frozen=True, eq=False)
class ReachGrid:
    """Grid cells at the grasp height, in the human's base frame, placed in the world.

    ``mask[i, j]`` says whether the cell centred at base-frame
    ``((origin + (i, j)) * spacing, z)`` belongs to the grid. :attr:`cells_base` lists the
    grid's cell centres (row-major order of the mask); that order is the cell index every later
    part (dataset, surrogate, estimator, priors) uses.

    ``mirror``: the grid of a right-handed person, the mirror image of the (left-arm) grid
    across the person's sagittal plane (base y = 0): :attr:`cells_base` stay in the left arm's
    frame, the one the surrogate was trained in, and :meth:`to_world` / :meth:`to_base`
    reflect base y.
    """

    spacing: float  # cell size, m
    z: float  # grasp height in the base frame (above the floor), m
    origin: np.ndarray  # (2,) integer lattice index of mask[0, 0]
    mask: np.ndarray  # (nx, ny) bool
    X_W_base: RigidTransform  # the person's placement in the world
    height: float  # the person's height, m
    mirror: bool = False  # a right-handed person: base y reflected

    @functools.cached_property
    def indices(self) -> np.ndarray:
        """(N, 2) mask indices of the grid's cells."""
        return np.argwhere(self.mask)

    @functools.cached_property
    def cells_base(self) -> np.ndarray:
        """(N, 3) cell centres in the base frame, m."""
        xy = (self.origin + self.indices) * self.spacing
        return np.concatenate([xy, np.full((len(xy), 1), self.z)], axis=1)

    @functools.cached_property
    def cells_world(self) -> np.ndarray:
        """(N, 3) cell centres in the world frame, m (z is the cube-centre height)."""
        return self.to_world(self.cells_base)

    @functools.cached_property
    def _numbers(self) -> np.ndarray:
        return np.cumsum(self.mask.ravel()).reshape(self.mask.shape) - 1

    def __len__(self) -> int:
        return int(self.mask.sum())

    @functools.cached_property
    def R_W_base(self) -> np.ndarray:
        """(3, 3) world from the (left-arm) base frame: the placement's rotation, times the
        reflection of base y for a mirrored grid (orthogonal either way)."""
        R = self.X_W_base.rotation().matrix()
        return R @ np.diag([1.0, -1.0, 1.0]) if self.mirror else R

    def to_world(self, points_base: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) to the world."""
        return np.asarray(points_base) @ self.R_W_base.T + self.X_W_base.translation()

    def to_base(self, points_world: np.ndarray) -> np.ndarray:
        """World points (N, 3) to the base frame."""
        return (np.asarray(points_world) - self.X_W_base.translation()) @ self.R_W_base

    def lookup(self, points_world_xy: np.ndarray) -> np.ndarray:
        """Index (into :attr:`cells_base`) of the cell holding each world (x, y); -1 if none."""
        xy = np.atleast_2d(np.asarray(points_world_xy, dtype=float))[:, :2]
        pts = np.concatenate([xy, np.zeros((len(xy), 1))], axis=1)
        ij = np.rint(self.to_base(pts)[:, :2] / self.spacing).astype(int) - self.origin
        nx, ny = self.mask.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        out = np.full(len(xy), -1, dtype=int)
        i, j = ij[inside, 0], ij[inside, 1]
        out[inside] = np.where(self.mask[i, j], self._numbers[i, j], -1)
        return out

    def contains(self, points_world_xy: np.ndarray) -> np.ndarray:
        """Whether each world (x, y) lies in a grid cell (the cell holding it is in the grid)."""
        return self.lookup(points_world_xy) >= 0

    def resampled(self, spacing: float) -> ReachGrid:
        """The same region at another spacing (benchmarks), each cell looked up in this grid."""
        lo = (self.origin - 0.5) * self.spacing
        hi = (self.origin + np.array(self.mask.shape) - 0.5) * self.spacing
        origin = np.ceil(lo / spacing).astype(int)
        n = np.floor(hi / spacing).astype(int) - origin + 1
        ij = np.argwhere(np.ones(n, dtype=bool))
        fine = (origin + ij) * spacing
        coarse = np.clip(np.rint(fine / self.spacing).astype(int) - self.origin, 0, None)
        coarse = np.minimum(coarse, np.array(self.mask.shape) - 1)
        mask = self.mask[coarse[:, 0], coarse[:, 1]].reshape(n)
        return dc.replace(self, spacing=float(spacing), origin=origin, mask=mask)
