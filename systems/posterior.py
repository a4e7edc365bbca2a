"""The posterior over a grid's cells after an observation, and the objects' share of it.

:class:`Posterior` holds the normalised cell weights that :class:`systems.grid_abc.GridAbc`
computes (marginalised over the duration) with the windowed sums they came from, and derives
the MAP cell, the mean target and the entropy on first use. :class:`ObjectProbabilities` gives
each cell's mass to the nearest object within a radius (the rest to "no object").

Units: metres; weights sum to 1.
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numba
import numpy as np

DEFAULT_OBJECT_RADIUS = 0.05  # m: a cell's mass goes to the nearest object this close
# m: the nearest-cube fallback of cube_probabilities names a cube only this close (x-y) to the
# MAP cell; farther, no cube is the target. Cubes rest on a grid of reachable 1 cm cells, so a
# MAP cell this far from every cube says the reach goes to none of them.
FALLBACK_DISTANCE = 0.15


@numba.njit(cache=True, nogil=True)
def _nearest_object_mass(cells_by_axis, weights, objects, r2):  # pragma: no cover (compiled)
    """Each cell's weight added to its nearest object within sqrt(r2) (ties: the first).

    ``cells_by_axis`` ``(3, N)``: the cells' x, y and z rows. The nearest object of every cell
    first (objects in the outer loop: one simple pass over the cells per object), then the
    weights summed per object in cell order.
    """
    x, y, z = cells_by_axis[0], cells_by_axis[1], cells_by_axis[2]
    n = len(x)
    best = np.full(n, np.inf)
    nearest = np.full(n, -1)
    for k in range(len(objects)):
        ox, oy, oz = objects[k, 0], objects[k, 1], objects[k, 2]
        for c in range(n):
            ex, ey, ez = x[c] - ox, y[c] - oy, z[c] - oz
            d = ex * ex + ey * ey + ez * ez
            closer = d < best[c]
            best[c] = d if closer else best[c]
            nearest[c] = k if closer else nearest[c]
    out = np.zeros(len(objects))
    for c in range(n):
        if nearest[c] >= 0 and best[c] <= r2:
            out[nearest[c]] += weights[c]
    return out


@dc.dataclass(frozen=True, eq=False)
class Posterior:
    """The posterior over the grid's cells after an observation (immutable).

    ``weights`` (cells,) sums to 1 (marginalised over the duration); the other fields are
    computed on first use. ``tolerance`` is the RMS tolerance used (m): the configured one, or
    the widened quantile when ``fallback``. ``accepted`` counts rows (duration x cell) within
    it. Before any observation (``window_points == 0``) the posterior is the prior.
    """

    abc: object  # the systems.grid_abc.GridAbc that computed it (its cells and durations)
    weights: np.ndarray
    sums: np.ndarray | None  # (rows,) windowed sums of squared errors, m^2 (None: the prior)
    window_points: int
    accepted: int
    tolerance: float
    fallback: bool
    frames: int = 0  # frames since the onset
    skipped: int = 0  # NaN observations skipped

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):  # immutable: a cache entry's copies are free
        return self

    @functools.cached_property
    def row_mse(self) -> np.ndarray | None:
        """(rows,) windowed MSE of every (duration, cell) row, m^2."""
        if self.sums is None or self.window_points == 0:
            return None
        return self.sums / self.window_points

    @functools.cached_property
    def map_index(self) -> int:
        """The most probable cell (ties: the smallest windowed error over the durations)."""
        w = self.weights
        best = w.max()
        cand = np.flatnonzero(w >= best * (1.0 - 1e-9))
        if len(cand) == 1 or self.sums is None:
            return int(cand[0])
        per_cell = self.sums.reshape(self.abc.n_durations, -1).min(axis=0)
        return int(cand[np.argmin(per_cell[cand])])

    @property
    def map_target(self) -> np.ndarray:
        """(3,) world position of the MAP cell, m."""
        return self.abc.cells[self.map_index].copy()

    @functools.cached_property
    def mean(self) -> np.ndarray:
        """(3,) posterior mean target (world), m."""
        return self.weights @ self.abc.cells

    @functools.cached_property
    def entropy(self) -> float:
        """Shannon entropy of the cell weights, nats."""
        w = self.weights[self.weights > 0]
        return float(-(w * np.log(w)).sum())

    def object_probabilities(
        self, objects_xyz, radius: float = DEFAULT_OBJECT_RADIUS, valid=None
    ) -> ObjectProbabilities:
        """Each cell's mass to the nearest object within ``radius`` (m); the rest is "none"."""
        return ObjectProbabilities.from_weights(
            self.weights, self.abc.cells, objects_xyz, radius, valid
        )


@dc.dataclass(frozen=True)
class ObjectProbabilities:
    """Probability of each object being the target; ``none``: of no object (sums to 1)."""

    per_object: np.ndarray  # (M,)
    none: float

    @classmethod
    def from_weights(cls, weights, cells, objects_xyz, radius, valid=None):
        objects = np.asarray(objects_xyz, dtype=float).reshape(-1, 3)
        ok = np.ones(len(objects), bool) if valid is None else np.asarray(valid, bool)
        per = np.zeros(len(objects))
        if ok.any():
            idx = np.flatnonzero(ok)
            per[idx] = _nearest_object_mass(
                np.ascontiguousarray(np.asarray(cells, dtype=float).T),
                np.ascontiguousarray(weights, dtype=float),
                np.ascontiguousarray(objects[idx]),
                float(radius * radius),
            )
        total = float(np.sum(weights))
        return cls(per, max(total - float(per.sum()), 0.0))

    def normalised(self) -> np.ndarray:
        """Per-object probabilities renormalised over the objects (all zero if none has mass)."""
        s = self.per_object.sum()
        return self.per_object / s if s > 0 else np.zeros_like(self.per_object)


def cube_probabilities(
    weights, cells, cubes, radius: float, map_cell=None, limit: float = FALLBACK_DISTANCE
) -> np.ndarray:
    """Per-cube probabilities ``(m,)`` from cell weights: each cell's mass to the nearest cube
    within ``radius`` (m), renormalised over the cubes; when no cube has mass, all on the cube
    nearest (x-y) the MAP cell (``map_cell``; None: the heaviest cell) if it lies within
    ``limit`` (m) of it, else none (every entry 0: the target is no listed cube)."""
    cubes = np.asarray(cubes, dtype=float)
    probs = ObjectProbabilities.from_weights(weights, cells, cubes, radius).normalised()
    if probs.sum() <= 0:
        probs = np.zeros(len(cubes))
        ref = cells[int(np.argmax(weights))] if map_cell is None else map_cell
        d2 = np.sum((cubes[:, :2] - np.asarray(ref)[:2]) ** 2, axis=1)
        k = int(np.argmin(d2))
        if d2[k] <= limit * limit:
            probs[k] = 1.0
    return probs
