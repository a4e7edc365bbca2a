"""Real-time ABC for the human's reach target: the grid form, Algorithm 1, and the LeafSystem.

The inference (the paper's Sections III and IV-E):

* **Generator**: the neural surrogate (:mod:`systems.reach_surrogate`) of the human-arm
  generator, obstacle-free (a documented assumption: the dataset has no obstacles), conditioned
  on the hand start, the target and the reference's duration (the nuisance); the generator's
  default reference is human-like (an early speed peak and a lift, :mod:`systems.human_arm_generator`).
* **Similarity**: the windowed MSE over the last ``window`` valid observed points, time-aligned
  from the reach onset (observation ``k`` frames after the onset is compared with sample ``k``
  of a generated reach; past the 90th sample, with the last one, where generated reaches have
  settled). NaN observations (mocap dropouts) are skipped and counted.
* **Kernel**: ``"uniform"`` (accept/reject: a row is accepted when its windowed MSE is at most
  ``tolerance**2``; the posterior is the prior restricted to the accepted set) or
  ``"gaussian"`` (weights ``prior * exp(-MSE / (2 tolerance**2))``). When no row is within the
  tolerance, the tolerance widens to the ``fallback_quantile`` of the rows' windowed RMS error,
  and the posterior says so (``fallback``); it is never NaN.
* **Grid** (:class:`GridAbc`): one row per (duration, cell). ``start_reach`` runs the surrogate
  once for every row from the observed start (the paper's "first inference") into a time-major
  cache; every later ``observe`` adds the new point's squared error to each row's running sum
  and removes the point leaving the window, O(rows), in one compiled pass (numba), then
  normalises the weights, marginalised over the duration (a uniform prior over the durations).
* **Algorithm 1** (:func:`abc_reject`): samples from any prior, generates with any generator
  (the surrogate, :class:`SurrogateGenerator`, or the physics generator,
  :class:`PhysicsGenerator`), keeps the samples within the tolerance, in vectorised batches,
  until ``n`` are accepted or the budget is spent.

Defaults (``EstimatorConfig``): Gaussian kernel, RMS tolerance 1 cm, window 10 points (1/3 s),
five durations 0.6-1.2 s (the trained range), fallback quantile 1 %. History: with the earlier
straight minimum-jerk generator the defaults were uniform, 6 cm, 30 points (chosen on synthetic
human-like reaches and ``hrc evaluate-intent --seed-offset 0``); that setting accepts most cubes,
so the object prior cannot rank them. With the human-like generator reference (and the surrogate
retrained on it) they were re-chosen on development seeds only (``hrc evaluate-intent
--seed-offset 0 --layouts 10``, 160 reaches; ``benchmarks/probe_generator_reference.py`` on
tuning seeds 500+ beforehand): 1 cm / 10 points keeps motion with the object prior within about
2 points of the velocity-ray baseline over 30-80 % observed and the mixture within 2 points of
gaze alone; sharper settings (0.7 cm, or 6 points) gain on motion alone but let motion override
gaze early (the mixture 4-5 points below gaze at 30 %); see ``diagrams/scenario.py``. The early
posterior is flat by design (the reach has said little yet). ``GridAbc``'s own keyword
defaults (``DEFAULT_TOLERANCE`` etc.) are still the earlier uniform 6 cm / 30 points; scenarios
(``grid_abc_for``) pass ``EstimatorConfig``'s.

Units: metres, seconds; tolerances are RMS distances (m). Points are world-frame; the
surrogate's base frame is handled inside.

.. pydrake_system::
    name: AbcIntentEstimator
    input_ports:
    - hand_position
    - prior_log_weights (optional: uniform)
    - reach_gate (optional: open)
    - object_positions (optional: no objects)
    - object_mask (optional: all rows valid)
    output_ports:
    - posterior
    - object_probabilities
    - map_target
    - estimator_status
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math
from collections.abc import Callable

import numba
import numpy as np
import torch
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from systems.reach_onset import OnsetParams, ReachOnsetDetector
from systems.reach_surrogate import (
    N_OUTPUTS,
    N_SAMPLES,
    ReachSurrogate,
    SurrogateCoverageError,
    load_surrogate,
)

KERNELS = ("uniform", "gaussian")
DEFAULT_DURATIONS = (0.6, 0.75, 0.9, 1.05, 1.2)  # s: the nuisance values of the grid's rows
DEFAULT_TOLERANCE = 0.06  # m: windowed RMS error of an accepted row (the kernel's scale)
DEFAULT_WINDOW = 30  # observed points (1 s at 30 Hz)
DEFAULT_KERNEL = "uniform"
DEFAULT_FALLBACK_QUANTILE = 0.01  # share of rows kept when none is within the tolerance
DEFAULT_START_MARGIN = 0.02  # m a start may lie outside the card's start region
DEFAULT_OBJECT_RADIUS = 0.05  # m: a cell's mass goes to the nearest object this close


# --------------------------------------------------------------------------- kernels (numba)


@numba.njit(cache=True, nogil=True)
def _step_sums(traj, k_new, p_new, k_old, p_old, remove, sums_in, sums_out):  # pragma: no cover
    """sums_out = sums_in + |traj[k_new] - p_new|^2 - remove * |traj[k_old] - p_old|^2."""
    a, b, c = traj[k_new, 0], traj[k_new, 1], traj[k_new, 2]
    x, y, z = p_new[0], p_new[1], p_new[2]
    if remove:
        a0, b0, c0 = traj[k_old, 0], traj[k_old, 1], traj[k_old, 2]
        x0, y0, z0 = p_old[0], p_old[1], p_old[2]
        for r in range(sums_in.shape[0]):
            dx, dy, dz = a[r] - x, b[r] - y, c[r] - z
            ex, ey, ez = a0[r] - x0, b0[r] - y0, c0[r] - z0
            s = sums_in[r] + (dx * dx + dy * dy + dz * dz) - (ex * ex + ey * ey + ez * ez)
            sums_out[r] = s if s > 0.0 else 0.0
    else:
        for r in range(sums_in.shape[0]):
            dx, dy, dz = a[r] - x, b[r] - y, c[r] - z
            sums_out[r] = sums_in[r] + (dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True, nogil=True)
def _normalise(out):  # pragma: no cover
    """Scales ``out`` to sum 1 (left as is when its sum is not positive); returns the sum."""
    total = 0.0
    for c in range(out.shape[0]):
        total += out[c]
    if total > 0.0:
        inv = 1.0 / total
        for c in range(out.shape[0]):
            out[c] *= inv
    return total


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


@numba.njit(cache=True, nogil=True)
def _uniform_weights(sums, threshold, prior_w, use_prior, n_dur, n_cells, out):  # pragma: no cover
    """Accept rows with sum <= threshold; out = prior over accepted, marginalised, normalised.

    Returns (accepted rows, total weight before normalisation).
    """
    for c in range(n_cells):
        out[c] = 0.0
    accepted = 0
    for j in range(n_dur):
        base = j * n_cells
        for c in range(n_cells):
            if sums[base + c] <= threshold:
                accepted += 1
                out[c] += prior_w[c] if use_prior else 1.0
    total = _normalise(out)
    return accepted, total


@numba.njit(cache=True, nogil=True)
def _count_within(sums, threshold, prior_w, use_prior, n_cells):  # pragma: no cover
    """(rows with sum <= threshold and prior weight > 0, smallest such sum over all rows)."""
    n = 0
    best = np.inf
    for r in range(sums.shape[0]):
        if use_prior and prior_w[r % n_cells] <= 0.0:
            continue
        s = sums[r]
        if s <= threshold:
            n += 1
        if s < best:
            best = s
    return n, best


@numba.njit(cache=True, nogil=True)
def _gaussian_weights(
    sums, scale, offset, prior_w, use_prior, n_dur, n_cells, out
):  # pragma: no cover
    """out = prior * exp(-(sum - offset) * scale), marginalised and normalised; returns total."""
    for c in range(n_cells):
        out[c] = 0.0
    for j in range(n_dur):
        base = j * n_cells
        for c in range(n_cells):
            w = math.exp(-(sums[base + c] - offset) * scale)
            out[c] += w * prior_w[c] if use_prior else w
    total = _normalise(out)
    return total


@numba.njit(cache=True, nogil=True)
def _any_within(sums, threshold, prior_w, use_prior, n_dur, n_cells):  # pragma: no cover
    """Whether a row has sum <= threshold and prior weight > 0."""
    for j in range(n_dur):
        base = j * n_cells
        for c in range(n_cells):
            if sums[base + c] <= threshold and (prior_w[c] > 0.0 if use_prior else True):
                return True
    return False


@numba.njit(cache=True, nogil=True)
def _gaussian_weights_within(
    sums, threshold, scale, prior_w, use_prior, n_dur, n_cells, out
):  # pragma: no cover
    """One pass: out = prior * exp(-sum * scale) marginalised and normalised, and the count of
    rows within ``threshold`` (prior weight > 0). Returns (accepted, total).

    When a row is accepted its exponent is at most 1/2, so rows past ``_GAUSSIAN_CUTOFF`` weigh
    below e^-49 of it and are skipped without an ``exp``; with none accepted the caller falls
    back to a quantile tolerance (and :func:`_gaussian_weights` with an offset), so then this
    returns (0, 0.0) at once, after a pass without an ``exp`` (``out`` is left as it was).
    """
    if not _any_within(sums, threshold, prior_w, use_prior, n_dur, n_cells):
        return 0, 0.0
    for c in range(n_cells):
        out[c] = 0.0
    limit = _GAUSSIAN_CUTOFF / scale
    accepted = 0
    for j in range(n_dur):
        base = j * n_cells
        for c in range(n_cells):
            s = sums[base + c]
            if s > limit:
                continue
            prior = prior_w[c] if use_prior else 1.0
            if prior <= 0.0:
                continue
            if s <= threshold:
                accepted += 1
            out[c] += prior * math.exp(-s * scale)
    total = _normalise(out)
    return accepted, total


_GAUSSIAN_CUTOFF = 50.0  # kernel exponent beyond which a row's weight is taken as zero


# ------------------------------------------------------------------------- per-reach data


class TrajectoryCache:
    """One reach's cached trajectories (immutable; copying returns the same object).

    ``traj`` is ``(90, 3, rows)`` float32, world frame: sample ``k``, axis ``a`` of row
    ``r = duration_index * n_cells + cell`` at ``traj[k, a, r]``. Held as abstract state by the
    LeafSystem: pydrake deep-copies abstract state on every unrestricted update, and this
    object's copy is free (it is never changed; a new reach gets a new cache).
    """

    __slots__ = ("start", "traj")

    def __init__(self, start: np.ndarray, traj: np.ndarray):
        self.start = np.asarray(start, dtype=float).copy()
        self.start.setflags(write=False)
        self.traj = traj

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

    @property
    def rows(self) -> int:
        return self.traj.shape[2]


# Layout of the per-reach window vector (float64): frames since onset, valid observations,
# skipped (NaN) observations, then the ring of the last ``window`` valid points (k, x, y, z).
_K, _N_OBS, _N_SKIPPED, _RING = 0, 1, 2, 3


def window_vector_size(window: int) -> int:
    return _RING + 4 * window


@dc.dataclass(frozen=True, eq=False)
class Posterior:
    """The posterior over the grid's cells after an observation (immutable).

    ``weights`` (cells,) sums to 1 (marginalised over the duration); the other fields are
    computed on first use. ``tolerance`` is the RMS tolerance used (m): the configured one, or
    the widened quantile when ``fallback``. ``accepted`` counts rows (duration x cell) within
    it. Before any observation (``window_points == 0``) the posterior is the prior.
    """

    abc: GridAbc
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


# ------------------------------------------------------------------------------- GridAbc


def default_grid(surrogate: ReachSurrogate):
    """The grid the surrogate's card was built for, placed as the card's person stood."""
    from systems.reach_grid import ReachGrid

    card = surrogate.card
    X = RigidTransform(np.asarray(card.data["person"]["placement_X_W_base"], dtype=float))
    return ReachGrid(
        spacing=card.spacing,
        z=card.grasp_z,
        origin=card.grid_origin,
        mask=card.grid_mask,
        X_W_base=X,
        height=card.height,
    )


class GridAbc:
    """Grid ABC with a per-reach trajectory cache and running window sums (plain, no Drake).

    ``GridAbc()`` uses the shipped surrogate, the grid of its card and the default tolerance.
    ``grid``: a :class:`systems.reach_grid.ReachGrid` (its person's height and cells must be
    covered by the card unless ``require_coverage=False``, for benchmarks on other grids).
    ``threads``: torch threads for the first inference (None: torch's current setting). On a
    2-core machine, 2 threads take about 2 ms when the other core is free but 40 ms when another
    process holds it (OpenMP threads spin at barriers); 1 thread takes about 3 ms either way.
    Stateful use: ``start_reach(start)`` then ``observe(point)`` per frame. The pure pieces
    (:meth:`make_cache`, :meth:`new_window`, :meth:`step`, :meth:`posterior`) let a LeafSystem
    keep every changing value in its Context.
    """

    def __init__(
        self,
        surrogate: ReachSurrogate | None = None,
        grid=None,
        *,
        durations=DEFAULT_DURATIONS,
        tolerance: float = DEFAULT_TOLERANCE,
        window: int = DEFAULT_WINDOW,
        kernel: str = DEFAULT_KERNEL,
        fallback_quantile: float = DEFAULT_FALLBACK_QUANTILE,
        require_coverage: bool = True,
        start_margin: float = DEFAULT_START_MARGIN,
        threads: int | None = None,
    ):
        self.surrogate = surrogate or load_surrogate()
        card = self.surrogate.card
        self.grid = grid if grid is not None else default_grid(self.surrogate)
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        if tolerance <= 0 or window < 1 or not 0 < fallback_quantile <= 1:
            raise ValueError("need tolerance > 0, window >= 1 and 0 < fallback_quantile <= 1")
        self.durations = np.atleast_1d(np.asarray(durations, dtype=float))
        lo, hi = card.duration_range
        if np.any(self.durations < lo - 1e-9) or np.any(self.durations > hi + 1e-9):
            raise SurrogateCoverageError(
                f"durations {self.durations.tolist()} s lie outside the trained range "
                f"[{lo}, {hi}] s"
            )
        if require_coverage:
            card.check_grid(self.grid.cells_base, self.grid.height)
        self.require_coverage = require_coverage
        self.tolerance = float(tolerance)
        self.window = int(window)
        self.kernel = kernel
        self.fallback_quantile = float(fallback_quantile)
        self.start_margin = float(start_margin)
        self.threads = None if threads is None else int(threads)
        self.cells = np.ascontiguousarray(self.grid.cells_world, dtype=float)
        self.n_cells = len(self.cells)
        self.n_durations = len(self.durations)
        self.n_rows = self.n_cells * self.n_durations
        self.folded = self.surrogate.folded(self.grid.X_W_base)
        targets = np.tile(self.cells, (self.n_durations, 1))
        self._prepared = self.folded.prepare(targets, np.repeat(self.durations, self.n_cells))
        self._scratch = self.folded.buffers(self.n_rows)
        self._out = None  # the stateful path's reusable cache buffer
        self._cache: TrajectoryCache | None = None
        self._window: np.ndarray | None = None
        self._sums: np.ndarray | None = None
        self._weights_w = np.empty(self.n_cells)
        _warm_up()

    # ---- the first inference

    def check_start(self, start_xyz) -> np.ndarray:
        """The start (world) if the card covers it (within ``start_margin``); else raises."""
        start = np.asarray(start_xyz, dtype=float).reshape(3)
        if not np.all(np.isfinite(start)):
            raise ValueError(f"start must be finite, got {start}")
        if self.require_coverage:
            excess = self.surrogate.card.start_excess(self.folded.to_base(start))
            if excess > self.start_margin:
                c = self.surrogate.card
                raise SurrogateCoverageError(
                    f"start {np.round(start, 3)} (world) lies {excess * 100:.1f} cm outside the "
                    f"start region the surrogate was trained on (base frame centre "
                    f"{np.round(c.start_centre, 3)}, half widths {c.start_half_widths})"
                )
        return start

    def make_cache(self, start_xyz, out: torch.Tensor | None = None) -> TrajectoryCache:
        """The first inference: one surrogate trajectory per row from ``start_xyz`` (world)."""
        start = self.check_start(start_xyz)
        if out is None:
            out = torch.empty(N_OUTPUTS, self.n_rows)
        before = torch.get_num_threads()
        if self.threads is not None and self.threads != before:
            torch.set_num_threads(self.threads)  # cheap (0.3 us); restored below
        try:
            with torch.no_grad():
                self.folded.run(self._prepared, start, out, self._scratch)
        finally:
            if torch.get_num_threads() != before:
                torch.set_num_threads(before)
        traj = out.numpy().reshape(N_SAMPLES, 3, self.n_rows)
        return TrajectoryCache(start, traj)

    def new_window(self) -> tuple[np.ndarray, np.ndarray]:
        """(window vector, sums) of a reach before its first observation."""
        return np.zeros(window_vector_size(self.window)), np.zeros(self.n_rows)

    def start_reach(self, start_xyz) -> None:
        """Fills the per-reach cache from the observed start (world) and resets the window."""
        if self._out is None:
            self._out = torch.empty(N_OUTPUTS, self.n_rows)
        self._cache = self.make_cache(start_xyz, self._out)
        self._window, self._sums = self.new_window()

    # ---- later observations

    def step(self, cache: TrajectoryCache, window: np.ndarray, sums: np.ndarray, point, out=None):
        """One observation: returns the new (window vector, sums); the inputs are not changed.

        A NaN point is skipped (counted; the sums returned are ``sums`` itself); the frame
        count advances either way. ``out``: an array (not ``sums``) to write the new sums into
        (None: a new one).
        """
        w = window.copy()
        k = int(w[_K])
        w[_K] = k + 1
        p = np.asarray(point, dtype=float).reshape(3)
        if not np.isfinite(p).all():
            w[_N_SKIPPED] += 1
            return w, sums
        n_obs = int(w[_N_OBS])
        slot = _RING + 4 * (n_obs % self.window)
        idx = min(k, N_SAMPLES - 1)
        if out is None:
            out = np.empty_like(sums)
        if n_obs >= self.window:
            old = w[slot : slot + 4]
            _step_sums(cache.traj, idx, p, int(old[0]), old[1:].copy(), True, sums, out)
        else:
            _step_sums(cache.traj, idx, p, 0, p, False, sums, out)
        w[slot] = idx
        w[slot + 1 : slot + 4] = p
        w[_N_OBS] = n_obs + 1
        return w, out

    def observe(self, point_xyz, prior_log_weights=None) -> Posterior:
        """Updates the window with one observed hand point (world); returns the posterior."""
        if self._cache is None:
            raise RuntimeError("observe() before start_reach(): no reach in progress")
        self._window, self._sums = self.step(self._cache, self._window, self._sums, point_xyz)
        return self.posterior(self._sums, self._window, prior_log_weights)

    # ---- the posterior

    def prior_weights(self, prior_log_weights) -> np.ndarray | None:
        """Linear prior weights (max 1) from log-weights over the cells (None: uniform)."""
        if prior_log_weights is None:
            return None
        lw = np.asarray(prior_log_weights, dtype=float).reshape(-1)
        if len(lw) != self.n_cells:
            raise ValueError(f"prior_log_weights has {len(lw)} entries, the grid {self.n_cells}")
        top = lw.max()
        if not np.isfinite(top):
            raise ValueError("prior_log_weights: no cell has a finite log-weight")
        return np.exp(lw - top)

    def prior_posterior(self, prior_log_weights=None) -> Posterior:
        """The posterior before any observation: the normalised prior."""
        pw = self.prior_weights(prior_log_weights)
        weights = np.full(self.n_cells, 1.0 / self.n_cells) if pw is None else pw / pw.sum()
        return Posterior(self, weights, None, 0, self.n_rows, self.tolerance, False)

    def posterior(self, sums, window, prior_log_weights=None) -> Posterior:
        """Kernel weights from the running sums, marginalised over the durations."""
        n_in = min(int(window[_N_OBS]), self.window)
        frames, skipped = int(window[_K]), int(window[_N_SKIPPED])
        if n_in == 0:
            return dc.replace(
                self.prior_posterior(prior_log_weights), frames=frames, skipped=skipped
            )
        pw = self.prior_weights(prior_log_weights)
        use_prior = pw is not None
        pw_arr = pw if use_prior else _EMPTY
        eps = self.tolerance
        threshold = eps * eps * n_in
        out = np.empty(self.n_cells)
        fallback = False
        if self.kernel == "uniform":
            accepted, total = _uniform_weights(
                sums, threshold, pw_arr, use_prior, self.n_durations, self.n_cells, out
            )
            if accepted == 0 or total <= 0.0:
                fallback = True
                threshold = self._quantile_threshold(sums, pw)
                eps = math.sqrt(threshold / n_in)
                accepted, total = _uniform_weights(
                    sums, threshold, pw_arr, use_prior, self.n_durations, self.n_cells, out
                )
        else:
            scale = 1.0 / (2.0 * eps * eps * n_in)
            accepted, total = _gaussian_weights_within(
                sums, threshold, scale, pw_arr, use_prior, self.n_durations, self.n_cells, out
            )
            if accepted == 0 or total <= 0.0:
                fallback = True
                threshold = self._quantile_threshold(sums, pw)
                eps = math.sqrt(threshold / n_in)
                accepted, best = _count_within(sums, threshold, pw_arr, use_prior, self.n_cells)
                scale = 1.0 / (2.0 * eps * eps * n_in)
                _gaussian_weights(
                    sums, scale, best, pw_arr, use_prior, self.n_durations, self.n_cells, out
                )
        return Posterior(self, out, sums, n_in, int(accepted), eps, fallback, frames, skipped)

    def _quantile_threshold(self, sums, pw) -> float:
        """The fallback quantile of the sums of the rows with a prior weight > 0."""
        s = sums if pw is None or (pw > 0).all() else sums[np.tile(pw > 0, self.n_durations)]
        return float(np.quantile(s, self.fallback_quantile))


_EMPTY = np.zeros(0)


def grid_abc_for(scenario) -> GridAbc:
    """The scenario's GridAbc: its ``estimator`` settings over its reach grid.

    Raises :class:`SurrogateCoverageError` for a person or grid the surrogate's card does not
    cover (checked before the grid is computed) and ``ValueError`` for bad settings.
    """
    from diagrams.layout import reach_grid  # moves to diagrams/adapters.py

    cfg = scenario.estimator
    surrogate = load_surrogate(cfg.surrogate or None)
    surrogate.card.check_person(scenario.human.height)
    return GridAbc(
        surrogate,
        reach_grid(scenario),
        durations=cfg.durations,
        tolerance=cfg.tolerance,
        window=cfg.window,
        kernel=cfg.kernel,
        fallback_quantile=cfg.fallback_quantile,
        threads=cfg.threads or None,
    )


@functools.cache
def _warm_up() -> None:
    """Compiles the numba kernels once (cached on disk), so no first call pays for it."""
    traj = np.zeros((2, 3, 4), dtype=np.float32)
    p = np.zeros(3)
    s, out = np.zeros(4), np.zeros(4)
    _step_sums(traj, 1, p, 0, p, True, s, out)
    _step_sums(traj, 1, p, 0, p, False, s, out)
    w = np.zeros(2)
    for prior, use in ((_EMPTY, False), (np.ones(2), True)):
        _uniform_weights(s, 1.0, prior, use, 2, 2, w)
        _count_within(s, 1.0, prior, use, 2)
        _gaussian_weights(s, 1.0, 0.0, prior, use, 2, 2, w)
        _gaussian_weights_within(s, 1.0, 1.0, prior, use, 2, 2, w)
    _nearest_object_mass(np.zeros((3, 2)), w, np.zeros((1, 3)), 1.0)


# ------------------------------------------------------------------ direct (reference) form


def aligned_window(observed, window: int) -> tuple[np.ndarray, np.ndarray]:
    """(sample indices, points) of the last ``window`` valid observations of a reach.

    ``observed[k]`` is the hand ``k`` frames after the onset (NaN rows skipped); indices past
    the 90th sample are clipped to the last one.
    """
    obs = np.asarray(observed, dtype=float).reshape(-1, 3)
    valid = np.flatnonzero(np.all(np.isfinite(obs), axis=1))[-window:]
    return np.minimum(valid, N_SAMPLES - 1), obs[valid]


def windowed_mse(observed, trajectories, window: int) -> np.ndarray:
    """Windowed MSE (m^2) of each trajectory ``(n, 90, 3)`` against a reach's observations.

    The direct (non-incremental) form of what :class:`GridAbc` keeps in running sums.
    """
    idx, pts = aligned_window(observed, window)
    if len(idx) == 0:
        return np.zeros(len(trajectories))
    time_major = np.asarray(trajectories).transpose(1, 2, 0)  # (90, 3, n): a view
    d = time_major[idx] - pts[:, :, None]  # fast when the generator writes time-major
    return np.einsum("kan,kan->n", d, d) / len(idx)


# --------------------------------------------------------------------- Algorithm 1 (reject)


@dc.dataclass(frozen=True)
class RejectResult:
    """Accepted samples of :func:`abc_reject` (parameter rows as the prior draws them)."""

    samples: np.ndarray  # (m, d)
    mse: np.ndarray  # (m,) windowed MSE of each accepted sample, m^2
    n_simulated: int
    tolerance: float  # RMS tolerance used, m
    fallback: bool  # True: none within the tolerance; the best quantile was kept

    @property
    def accepted(self) -> int:
        return len(self.samples)

    def mean(self) -> np.ndarray:
        """Mean of the accepted samples (the posterior mean under a uniform kernel)."""
        return self.samples.mean(axis=0)


def abc_reject(
    observed,
    prior,
    generator: Callable[[np.ndarray], np.ndarray],
    tolerance: float,
    n: int,
    *,
    budget: int = 100_000,
    batch: int = 10_000,
    window: int = DEFAULT_WINDOW,
    rng=None,
    fallback_quantile: float = DEFAULT_FALLBACK_QUANTILE,
) -> RejectResult:
    """The paper's Algorithm 1, vectorised in batches.

    Draws ``prior.sample(rng, batch)`` parameter rows (e.g. ``[x, y, z, duration]``), makes
    trajectories ``generator(rows) -> (batch, 90, 3)``, keeps rows whose windowed MSE against
    ``observed`` (the reach so far, from its onset) is at most ``tolerance**2``, and stops at
    ``n`` accepted or ``budget`` simulations. If none is accepted within the budget, keeps the
    ``fallback_quantile`` best of all simulated and says so.
    """
    rng = np.random.default_rng(rng)
    eps2 = float(tolerance) ** 2
    kept, kept_mse, every, every_mse = [], [], [], []
    simulated, accepted = 0, 0
    while accepted < n and simulated < budget:
        m = min(batch, budget - simulated)
        params = np.asarray(prior.sample(rng, m))
        mse = windowed_mse(observed, generator(params), window)
        simulated += m
        ok = mse <= eps2
        kept.append(params[ok])
        kept_mse.append(mse[ok])
        accepted += int(ok.sum())
        if accepted == 0:
            every.append(params)
            every_mse.append(mse)
    if accepted > 0:
        samples, mse = np.concatenate(kept)[:n], np.concatenate(kept_mse)[:n]
        return RejectResult(samples, mse, simulated, float(tolerance), False)
    params, mse = np.concatenate(every), np.concatenate(every_mse)
    threshold = float(np.quantile(mse, fallback_quantile))
    ok = mse <= threshold
    return RejectResult(params[ok][:n], mse[ok][:n], simulated, math.sqrt(threshold), True)


class GridPrior:
    """A prior over the grid's cells for :func:`abc_reject`: rows ``[x, y, z, duration]``.

    A cell is drawn by its weight (``log_weights``; None: uniform), a point uniformly inside it
    (in the grid's base-frame x and y), and a duration uniformly from ``durations`` (discrete)
    or ``duration_range``.
    """

    def __init__(self, grid, log_weights=None, durations=None, duration_range=None):
        self.grid = grid
        self.cells = grid.cells_world
        lw = np.zeros(len(self.cells)) if log_weights is None else np.asarray(log_weights, float)
        p = np.exp(lw - lw.max())
        self.p = p / p.sum()
        self.durations = None if durations is None else np.atleast_1d(np.asarray(durations, float))
        self.duration_range = duration_range
        if self.durations is None and duration_range is None:
            raise ValueError("give durations or duration_range")

    def sample(self, rng, n: int) -> np.ndarray:
        idx = rng.choice(len(self.cells), size=n, p=self.p)
        jitter = np.zeros((n, 3))
        jitter[:, :2] = rng.uniform(-0.5, 0.5, size=(n, 2)) * self.grid.spacing
        R = self.grid.X_W_base.rotation().matrix()
        xyz = self.cells[idx] + jitter @ R.T
        if self.durations is not None:
            d = rng.choice(self.durations, size=n)
        else:
            d = rng.uniform(*self.duration_range, size=n)
        return np.concatenate([xyz, d[:, None]], axis=1)


class SurrogateGenerator:
    """The surrogate as an :func:`abc_reject` generator from a fixed start (world).

    ``generator(rows)`` with rows ``[x, y, z, duration]`` (world target) returns
    ``(n, 90, 3)`` world trajectories (a float32 view).
    """

    def __init__(self, surrogate: ReachSurrogate, start_xyz, X_W_base: RigidTransform):
        self.folded = surrogate.folded(X_W_base)
        self.start = np.asarray(start_xyz, dtype=float)

    def __call__(self, rows) -> np.ndarray:
        rows = np.asarray(rows, dtype=float)
        pre = self.folded.prepare(rows[:, :3], rows[:, 3])
        out = torch.empty(N_OUTPUTS, len(rows))
        with torch.no_grad():
            self.folded.run(pre, self.start, out)
        return out.numpy().reshape(N_SAMPLES, 3, -1).transpose(2, 0, 1)


class PhysicsGenerator:
    """The physics generator (:class:`systems.human_arm_generator.HumanArmCore`) as a generator.

    Rows ``[x, y, z, duration]`` (world); every reach starts from the IK posture at
    ``start_xyz`` (world). Slow (one reach at a time): for checks and benchmarks.
    """

    def __init__(self, start_xyz, X_W_base: RigidTransform, height: float, core=None):
        from systems.human_arm_generator import HumanArmCore

        self.core = core or HumanArmCore(height)
        self.X_W_base = X_W_base
        self._R = X_W_base.rotation().matrix()
        self._p = X_W_base.translation()
        start_B = (np.asarray(start_xyz, dtype=float) - self._p) @ self._R
        self.q0 = self.core.start_posture(start_B)

    def __call__(self, rows) -> np.ndarray:
        rows = np.asarray(rows, dtype=float)
        out = np.empty((len(rows), N_SAMPLES, 3))
        targets_B = (rows[:, :3] - self._p) @ self._R
        for i, (t, d) in enumerate(zip(targets_B, rows[:, 3], strict=True)):
            hand = self.core.reach(t, q0=self.q0, duration=float(d)).hand
            out[i] = hand @ self._R.T + self._p
        return out


# ------------------------------------------------------------------------------ LeafSystem

# The small discrete state vector: [mode, frame, onset frame, onset time], then the onset
# detector's state, the replay buffer of recent frames (frame, x, y, z), the window vector.
_IDLE, _REACHING = 0.0, 1.0
_MODE, _FRAME, _ONSET_FRAME, _ONSET_TIME = 0, 1, 2, 3
_HEAD = 4
REPLAY_FRAMES = 16
STATUS_NAMES = (
    "reaching",
    "frames_since_onset",
    "accepted",
    "tolerance",
    "fallback",
    "entropy",
    "skipped",
    "onset_time",
)


class AbcIntentEstimator(LeafSystem):
    """The grid ABC at the observation rate: onset detection, per-reach cache, posterior.

    Ports (world frame): ``hand_position`` (3) the observed hand (NaN: a dropout);
    ``prior_log_weights`` (cells) log prior weights over the grid (unconnected: uniform);
    ``reach_gate`` (1) > 0.5 while the hand may be reaching, i.e. the human is idle or reaching
    (connect it from the phase so transports and retreats are not read as reaches; unconnected:
    always open); ``object_positions`` (3 x max_objects) stacked object centres and
    ``object_mask`` (max_objects) > 0.5 where a row is a present object.

    Outputs: ``posterior`` (cells) normalised weights (the prior before an onset and while the
    gate is closed); ``object_probabilities`` (max_objects + 1) each object's probability of
    being the target, the last entry "none" (sums to 1); ``map_target`` (3) the MAP cell;
    ``estimator_status`` (8): :data:`STATUS_NAMES`.

    Every ``period`` (1/30 s) the update feeds the hand to the onset detector
    (:mod:`systems.reach_onset`, which tracks the rest whatever the gate); at an onset while
    the gate is open and no reach is in progress it runs the first inference from the detected
    start and replays the buffered frames since the back-dated onset; during a reach it adds
    the frame to the running sums. When the gate closes the reach ends. State: the running sums and small vectors in discrete state; the
    trajectory cache in abstract state, a :class:`TrajectoryCache` whose copy is free and which
    is replaced only at an onset. An initialization event resets everything, so re-initialising
    a Context reproduces a run.
    """

    def __init__(
        self,
        abc: GridAbc | None = None,
        max_objects: int = 16,
        object_radius: float = DEFAULT_OBJECT_RADIUS,
        onset: OnsetParams | None = None,
        period: float = 1.0 / 30.0,
    ):
        super().__init__()
        self._abc = abc if abc is not None else GridAbc()
        self._detector = ReachOnsetDetector(onset or OnsetParams(rate=1.0 / period))
        self._max_objects = int(max_objects)
        self._radius = float(object_radius)
        n = self._abc.n_cells
        self._det_size = len(self._detector.initial_state())
        self._replay0 = _HEAD + self._det_size
        self._window0 = self._replay0 + 4 * REPLAY_FRAMES
        self._small_size = self._window0 + window_vector_size(self._abc.window)

        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self._prior = self.DeclareVectorInputPort("prior_log_weights", n)
        self._gate = self.DeclareVectorInputPort("reach_gate", 1)
        self._objects = self.DeclareVectorInputPort("object_positions", 3 * self._max_objects)
        self._object_mask = self.DeclareVectorInputPort("object_mask", self._max_objects)

        self._small = self.DeclareDiscreteState(self._initial_small())
        self._sums = self.DeclareDiscreteState(np.zeros(self._abc.n_rows))
        self._cache = self.DeclareAbstractState(AbstractValue.Make(_NO_CACHE))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._reset)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

        tickets = {
            self.discrete_state_ticket(self._small),
            self.discrete_state_ticket(self._sums),
            self._prior.ticket(),
        }
        self._posterior_entry = self.DeclareCacheEntry(
            "posterior",
            ValueProducer(
                allocate=AbstractValue.Make(self._abc.prior_posterior()).Clone,
                calc=self._calc_posterior,
            ),
            tickets,
        )
        post = {self._posterior_entry.ticket()}
        self.DeclareVectorOutputPort("posterior", BasicVector(n), self._out_posterior, post)
        self.DeclareVectorOutputPort(
            "object_probabilities",
            BasicVector(self._max_objects + 1),
            self._out_objects,
            post | {self._objects.ticket(), self._object_mask.ticket()},
        )
        self.DeclareVectorOutputPort("map_target", BasicVector(3), self._out_map, post)
        self.DeclareVectorOutputPort(
            "estimator_status", BasicVector(len(STATUS_NAMES)), self._out_status, post
        )

    @property
    def abc(self) -> GridAbc:
        """The plain core this system wraps."""
        return self._abc

    # ---- state

    def _initial_small(self) -> np.ndarray:
        s = np.zeros(self._small_size)
        s[_MODE], s[_FRAME], s[_ONSET_FRAME], s[_ONSET_TIME] = _IDLE, 0, -1, -1
        s[_HEAD : _HEAD + self._det_size] = self._detector.initial_state()
        s[self._replay0 : self._window0] = np.nan
        return s

    def _reset(self, context, state):
        state.get_mutable_discrete_state(self._small).set_value(self._initial_small())
        state.get_mutable_discrete_state(self._sums).set_value(np.zeros(self._abc.n_rows))
        state.get_mutable_abstract_state(self._cache).set_value(_NO_CACHE)

    def _update(self, context, state):
        small = context.get_discrete_state(self._small).get_value().copy()
        sums = context.get_discrete_state(self._sums).get_value()
        frame = int(small[_FRAME])
        small[_FRAME] = frame + 1
        point = np.asarray(self._hand.Eval(context), dtype=float)
        replay = small[self._replay0 : self._window0].reshape(REPLAY_FRAMES, 4)
        replay[frame % REPLAY_FRAMES] = (frame, *point)
        gate = not self._gate.HasValue(context) or self._gate.Eval(context)[0] > 0.5
        det = slice(_HEAD, _HEAD + self._det_size)
        win = slice(self._window0, self._small_size)
        abc = self._abc
        new_sums = None
        # The detector follows the hand whatever the gate (so it knows the rest before a
        # reach); its onsets count only while the gate is open and no reach is in progress.
        small[det], onset = self._detector.step(small[det], frame, point)
        if not gate:
            if small[_MODE] == _REACHING:
                small[_MODE], small[_ONSET_FRAME], small[_ONSET_TIME] = _IDLE, -1, -1
                small[win], new_sums = abc.new_window()
        elif small[_MODE] == _IDLE:
            if onset is not None:
                cache = abc.make_cache(onset.start)
                state.get_mutable_abstract_state(self._cache).set_value(cache)
                window, new_sums = abc.new_window()
                rows = replay[np.argsort(replay[:, 0])]
                for _f, *p in rows[(rows[:, 0] >= onset.frame) & (rows[:, 0] <= frame)]:
                    window, new_sums = abc.step(cache, window, new_sums, p)
                small[win] = window
                small[_MODE], small[_ONSET_FRAME] = _REACHING, onset.frame
                small[_ONSET_TIME] = onset.time_frames / self._detector.params.rate
        else:
            # The new sums straight into the state's vector (on input, a copy of the context's:
            # what stays when the point is skipped).
            cache = context.get_abstract_state(self._cache).get_value()
            into = state.get_mutable_discrete_state(self._sums).get_mutable_value()
            small[win], _ = abc.step(cache, small[win], sums, point, out=into)
        state.get_mutable_discrete_state(self._small).set_value(small)
        if new_sums is not None:
            state.get_mutable_discrete_state(self._sums).set_value(new_sums)

    # ---- outputs

    def _calc_posterior(self, context, value):
        small = context.get_discrete_state(self._small).get_value()
        prior = self._prior.Eval(context) if self._prior.HasValue(context) else None
        if small[_MODE] == _REACHING:
            sums = context.get_discrete_state(self._sums).get_value().copy()
            post = self._abc.posterior(sums, small[self._window0 :], prior)
        else:
            post = self._abc.prior_posterior(prior)
        value.set_value(post)

    def posterior(self, context) -> Posterior:
        """The :class:`Posterior` object behind the outputs (for callers and tests)."""
        return self._posterior_entry.Eval(context)

    def _out_posterior(self, context, output):
        output.SetFromVector(self.posterior(context).weights)

    def _out_objects(self, context, output):
        post = self.posterior(context)
        out = np.zeros(self._max_objects + 1)
        if self._objects.HasValue(context):
            objects = np.asarray(self._objects.Eval(context)).reshape(self._max_objects, 3)
            valid = (
                np.asarray(self._object_mask.Eval(context)) > 0.5
                if self._object_mask.HasValue(context)
                else None
            )
            probs = post.object_probabilities(objects, self._radius, valid)
            out[:-1], out[-1] = probs.per_object, probs.none
        else:
            out[-1] = 1.0
        output.SetFromVector(out)

    def _out_map(self, context, output):
        output.SetFromVector(self.posterior(context).map_target)

    def _out_status(self, context, output):
        small = context.get_discrete_state(self._small).get_value()
        post = self.posterior(context)
        reaching = small[_MODE] == _REACHING
        output.SetFromVector(
            [
                float(reaching),
                post.frames if reaching else 0.0,
                post.accepted,
                post.tolerance,
                float(post.fallback),
                post.entropy,
                post.skipped,
                small[_ONSET_TIME],
            ]
        )


class _NoCache:
    """The abstract state's value before any reach (copies are free)."""

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


_NO_CACHE = _NoCache()
