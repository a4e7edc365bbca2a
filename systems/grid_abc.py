"""The grid ABC core: one row per (nuisance draw, cell), a per-reach trajectory cache, running sums.

The inference (Felip et al., real-time approximate Bayesian computation for reaching intent):

* **Generator**: the neural surrogate (:mod:`systems.reach_surrogate`) of the human-arm
  generator, obstacle-free (the dataset has no obstacles), conditioned on the hand start, the
  target and the nuisances (:mod:`systems.reach_nuisance`: duration, speed-peak fraction, lift,
  bow, correction).
* **Rows**: every cell is tried under ``nuisance_draws`` seeded draws of the nuisances from the
  card's priors (the paper's Algorithm 1 samples them with the target; here each row draws its
  own, so neighbouring cells cover the nuisance space between them). The duration is drawn as a
  scatter ``z``, turned into seconds at the first inference from the start-target distance
  (Fitts' law); ``durations`` given instead fixes the rows' durations (one block per duration).
  A right-handed person (``mirror``) is read as the mirror image of the trained left arm.
* **Similarity**: over the last ``window`` valid observed points, time-aligned from the reach
  onset (observation ``k`` frames after the onset is compared with sample ``k`` of a generated
  reach; past the 90th sample, with the last one, where generated reaches have settled), the
  squared position error plus ``velocity_weight`` times the squared error of the hand's
  displacement per frame (over the last two frames: direction of travel and speed), so a row
  whose path heads elsewhere scores badly even where positions are still close, and a row whose
  timing differs is not judged by position alone. ``velocity_weight`` is
  ``(tolerance * rate / velocity_tolerance)^2``: a velocity error of ``velocity_tolerance`` m/s
  counts as a position error of ``tolerance``. NaN observations (mocap dropouts) are skipped
  and counted.
* **Heading**: the kernel's weights are multiplied, per cell, by a likelihood of the hand's
  direction of travel (x-y, over the last ``HEADING_SPAN`` frames, as the velocity-ray baseline
  measures it): a cell at ``along`` metres ahead of the hand and ``perp`` across its path weighs
  ``exp(-perp^2 / (2 (heading_width^2 + (heading_spread along)^2)))``, a cell behind it
  ``exp(-along^2 / (2 heading_width^2))`` more. This is a lateral spread that grows with the
  distance ahead (an angular spread of ``heading_spread`` rad: reaches' initial directions scatter
  by a few degrees, Gordon, Ghilardi & Ghez 1994) on a floor of ``heading_width`` (a path bows by
  a few centimetres, Atkeson & Hollerbach 1985). It reads the direction of travel without time
  alignment, so a person whose timing or path shape the rows do not share still points the
  posterior where it heads. It weighs the cells as the prior does (never below e^-30, so the
  kernel's best row and fallback are unchanged). Below ``HEADING_SPEED`` (the hand all but
  still) it is left out; ``heading_width`` 0 leaves it out always.
* **Kernel**: ``"uniform"`` (accept/reject: a row is accepted when its windowed MSE is at most
  ``tolerance**2``; the posterior is the prior restricted to the accepted set) or
  ``"gaussian"`` (weights ``prior * exp(-MSE / (2 tolerance**2))``). When no row is within the
  tolerance, the tolerance widens to the ``fallback_quantile`` of the rows' windowed RMS error
  (0, the default: the best row's, the smallest tolerance that accepts a row),
  and the posterior says so (``fallback``); it is never NaN.
* **Grid** (:class:`GridAbc`): ``make_cache`` runs the surrogate once for every row from the
  observed start (the "first inference") into a time-major cache; every later ``step`` adds the
  new point's squared error to each row's running sum and removes the point leaving the window,
  O(rows), in one compiled pass (numba); ``posterior`` normalises the kernel weights,
  marginalised over the nuisance draws (each weighs the same).

The defaults equal the scenario's (``diagrams.scenario.EstimatorConfig``); the tolerances are
calibrated on the generator's own held-out reaches (``diagrams/calibrate_likelihood.py``). The
early posterior is flat by design (the reach has said little yet).

Units: metres, seconds; tolerances are RMS distances (m). Points are world-frame; the
surrogate's base frame is handled inside.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math

import numba
import numpy as np
import torch
from pydrake.math import RigidTransform

from systems.posterior import ObjectProbabilities, Posterior
from systems.reach_grid import ReachGrid
from systems.reach_nuisance import FITTS_WIDTH, draw_shapes
from systems.reach_surrogate import (
    N_OUTPUTS,
    N_SAMPLES,
    ReachSurrogate,
    SurrogateCoverageError,
    load_surrogate,
)

KERNELS = ("uniform", "gaussian")
DEFAULT_DURATIONS = None  # fixed row durations, s; None: drawn per row from the Fitts prior
DEFAULT_NUISANCE_DRAWS = 5  # nuisance draws per cell
DEFAULT_NUISANCE_SEED = 0
DEFAULT_TOLERANCE = 0.06  # m: windowed RMS error of an accepted row (the kernel's scale)
DEFAULT_VELOCITY_TOLERANCE = 0.10  # m/s: a velocity error weighing as ``tolerance`` does
DEFAULT_RATE = 30.0  # Hz: the observations' rate (the window's frames)
DEFAULT_WINDOW = 10  # observed points (1/3 s at 30 Hz)
DEFAULT_KERNEL = "gaussian"
DEFAULT_FALLBACK_QUANTILE = 0.0  # of the rows' errors, when none is within the tolerance (0: best)
DEFAULT_START_MARGIN = 0.02  # m a start may lie outside the card's start region
DEFAULT_THREADS = 1  # torch threads of the first inference (about 3 ms, immune to a busy core)
# Samples the first inference computes (0.43 s: the onset is found at most 12 frames after it
# happened, so the window reads no later sample then); the rest are computed once, by the update
# that first reads sample 13 (a few ms in that one update). The results are the same whatever
# this is.
DEFAULT_FIRST_SAMPLES = 13
DEFAULT_HEADING_WIDTH = 0.02  # m: the heading likelihood's lateral floor (0: no heading term)
DEFAULT_HEADING_SPREAD = 0.1  # rad: its lateral spread per metre ahead
HEADING_SPAN = 3  # frames (0.1 s at 30 Hz) over which the direction of travel is measured
HEADING_SPEED = 0.05  # m/s: below it the heading term is left out
_HEADING_FLOOR = -30.0  # the heading exponent's floor (never a zero weight)


# --------------------------------------------------------------------------- kernels (numba)

# Floating-point liberties of the hot loops: fused multiply-adds and reassociated sums (so they
# vectorise); never assumed finite (NaN observations are tested for before them).
_FAST = {"contract", "reassoc", "nsz"}
_GAUSSIAN_CUTOFF = 30.0  # exponent above the best row's beyond which a weight is taken as zero


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _step_sums(
    traj, k_new, p_new, span_new, k_old, p_old, span_old, remove, lam, sums_in, sums_out
):  # pragma: no cover
    """sums_out = sums_in + error(k_new, p_new, span_new) - remove * error(k_old, p_old, ...).

    error(k, p, span) of row r = |traj[k, :, r] - p[:3]|^2 + lam |(traj[k, :, r] -
    traj[k - span, :, r]) / span - p[3:6]|^2, the velocity term absent for span 0. ``p_*``: (6,)
    the observed point and its displacement per frame. One branch-free pass over the rows (the
    sample slabs are taken first, so the loop vectorises).
    """
    a, b, c = traj[k_new, 0], traj[k_new, 1], traj[k_new, 2]
    jn = k_new - span_new if span_new > 0 else k_new
    an, bn, cn = traj[jn, 0], traj[jn, 1], traj[jn, 2]
    inv_n = 1.0 / span_new if span_new > 0 else 0.0
    w_n = lam if span_new > 0 else 0.0
    a0, b0, c0 = traj[k_old, 0], traj[k_old, 1], traj[k_old, 2]
    jo = k_old - span_old if span_old > 0 else k_old
    ao, bo, co = traj[jo, 0], traj[jo, 1], traj[jo, 2]
    inv_o = 1.0 / span_old if span_old > 0 else 0.0
    w_o = lam if (remove and span_old > 0) else 0.0
    rm = 1.0 if remove else 0.0
    x, y, z, vx, vy, vz = p_new[0], p_new[1], p_new[2], p_new[3], p_new[4], p_new[5]
    x0, y0, z0 = p_old[0], p_old[1], p_old[2]
    vx0, vy0, vz0 = p_old[3], p_old[4], p_old[5]
    for r in range(sums_in.shape[0]):
        dx, dy, dz = a[r] - x, b[r] - y, c[r] - z
        ux = (a[r] - an[r]) * inv_n - vx
        uy = (b[r] - bn[r]) * inv_n - vy
        uz = (c[r] - cn[r]) * inv_n - vz
        ex, ey, ez = a0[r] - x0, b0[r] - y0, c0[r] - z0
        tx = (a0[r] - ao[r]) * inv_o - vx0
        ty = (b0[r] - bo[r]) * inv_o - vy0
        tz = (c0[r] - co[r]) * inv_o - vz0
        s = (
            sums_in[r]
            + (dx * dx + dy * dy + dz * dz)
            + w_n * (ux * ux + uy * uy + uz * uz)
            - rm * (ex * ex + ey * ey + ez * ez)
            - w_o * (tx * tx + ty * ty + tz * tz)
        )
        sums_out[r] = s if s > 0.0 else 0.0


@numba.njit(cache=True, nogil=True)
def _observe(traj, w, p, window, lam, sums_in, sums_out):  # pragma: no cover
    """One observation ``p`` (3,) into the window vector ``w`` (in place) and the sums: the
    frame count advances; a NaN point is counted as skipped (returns False, ``sums_out``
    untouched); else the point's error is added, the one leaving the window removed, and the
    point and its displacement per frame (over the last ``VELOCITY_SPAN`` frames, or one,
    when observed; none while ``lam`` is 0) enter the ring (returns True)."""
    k = int(w[_K])
    w[_K] = k + 1
    if not (np.isfinite(p[0]) and np.isfinite(p[1]) and np.isfinite(p[2])):
        w[_N_SKIPPED] += 1
        return False
    n_obs = int(w[_N_OBS])
    slot = _RING + _ENTRY * (n_obs % window)
    idx = min(k, traj.shape[0] - 1)
    new = np.zeros(6)
    new[0], new[1], new[2] = p[0], p[1], p[2]
    span = 0
    if lam > 0.0:
        for prev in (_PREV2, _PREV1):
            gap = k - int(w[prev])
            if w[prev] >= 0.0 and 1 <= gap <= VELOCITY_SPAN and idx - gap >= 0:
                span = gap
                for a in range(3):
                    new[3 + a] = (p[a] - w[prev + 1 + a]) / gap
                break
    if n_obs >= window:
        old = w[slot : slot + _ENTRY].copy()
        _step_sums(
            traj, idx, new, span, int(old[0]), old[1:7], int(old[7]), True, lam, sums_in,
            sums_out,
        )  # fmt: skip
    else:
        _step_sums(traj, idx, new, span, 0, new, 0, False, lam, sums_in, sums_out)
    w[slot] = idx
    w[slot + 1 : slot + 7] = new
    w[slot + 7] = span
    w[slot + 8] = k
    w[_PREV2 : _PREV2 + 4] = w[_PREV1 : _PREV1 + 4]
    w[_PREV1] = k
    w[_PREV1 + 1], w[_PREV1 + 2], w[_PREV1 + 3] = p[0], p[1], p[2]
    w[_N_OBS] = n_obs + 1
    return True


@numba.njit(cache=True, nogil=True)
def _fitts_durations(cells, start, z, n_cells, a, b, sigma, width, lo, hi, out):  # pragma: no cover
    """Per row r (cell r % n_cells): (a + b log2(2 d / width)) exp(sigma z[r]), clipped to
    [lo, hi], d the start-cell distance (at least width / 2)."""
    for c in range(n_cells):
        dx, dy, dz = cells[c, 0] - start[0], cells[c, 1] - start[1], cells[c, 2] - start[2]
        d = max(math.sqrt(dx * dx + dy * dy + dz * dz), 0.5 * width)
        mt = a + b * math.log2(2.0 * d / width)
        for r in range(c, out.shape[0], n_cells):
            v = mt * math.exp(sigma * z[r])
            out[r] = lo if v < lo else (hi if v > hi else v)


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _total(out):  # pragma: no cover
    """The sum of ``out`` (reassociated, so the reduction vectorises)."""
    total = 0.0
    for c in range(out.shape[0]):
        total += out[c]
    return total


@numba.njit(cache=True, nogil=True)
def _normalise(out):  # pragma: no cover
    """Scales ``out`` to sum 1 (left as is when its sum is not positive); returns the sum."""
    total = _total(out)
    if total > 0.0:
        inv = 1.0 / total
        for c in range(out.shape[0]):
            out[c] *= inv
    return total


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
    """(whether a row has sum <= threshold and prior weight > 0, the smallest sum of a row with
    prior weight > 0)."""
    found = False
    best = np.inf
    for j in range(n_dur):
        base = j * n_cells
        for c in range(n_cells):
            if use_prior and prior_w[c] <= 0.0:
                continue
            s = sums[base + c]
            best = s if s < best else best
    if best <= threshold:
        found = True
    return found, best


@numba.njit(cache=True, nogil=True)
def _gaussian_weights_within(
    sums, threshold, scale, prior_w, use_prior, n_dur, n_cells, out
):  # pragma: no cover
    """One pass: out = prior * exp(-sum * scale) marginalised and normalised, and the count of
    rows within ``threshold`` (prior weight > 0). Returns (accepted, total).

    The weights are taken relative to the best row, ``exp(-(sum - best) * scale)`` (the same
    once normalised), and rows whose exponent exceeds ``_GAUSSIAN_CUTOFF`` weigh below e^-30 of
    the best row's and are skipped without an ``exp``; with none accepted the caller falls
    back to a quantile tolerance (and :func:`_gaussian_weights` with an offset), so then this
    returns (0, 0.0) at once, after a pass without an ``exp`` (``out`` is left as it was).
    """
    found, best = _any_within(sums, threshold, prior_w, use_prior, n_dur, n_cells)
    if not found:
        return 0, 0.0
    for c in range(n_cells):
        out[c] = 0.0
    limit = best + _GAUSSIAN_CUTOFF / scale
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
            out[c] += prior * math.exp(-(s - best) * scale)
    total = _normalise(out)
    return accepted, total


@numba.njit(cache=True, nogil=True)
def _exponents(sums, best, scale, threshold, e):  # pragma: no cover
    """e = (best - sums) * scale (float32, for numpy's vectorised exp), -inf below
    -``_GAUSSIAN_CUTOFF`` (a weight under e^-30 of the best row's is taken as zero, as in
    :func:`_gaussian_weights_within`; exp of -inf is exact and fast, while exps that underflow
    into float32's subnormals cost ten times as much); returns the count of rows with
    sum <= threshold."""
    n = 0
    for r in range(sums.shape[0]):
        s = sums[r]
        x = (best - s) * scale
        e[r] = x if x > -_GAUSSIAN_CUTOFF else -np.inf
        n += 1 if s <= threshold else 0
    return n


@numba.njit(cache=True, nogil=True)
def _marginalise(w, prior_w, use_prior, n_dur, n_cells, out):  # pragma: no cover
    """out[c] = prior[c] * sum_j w[j n_cells + c], normalised; returns the sum before."""
    for c in range(n_cells):
        out[c] = w[c]
    for j in range(1, n_dur):
        base = j * n_cells
        for c in range(n_cells):
            out[c] += w[base + c]
    if use_prior:
        for c in range(n_cells):
            out[c] *= prior_w[c]
    return _normalise(out)


@numba.njit(cache=True, nogil=True)
def _heading(w, window, span, rate):  # pragma: no cover
    """(found, x, y, vx, vy): the hand's latest valid point and x-y velocity (m/s) over at
    least ``span`` frames, from the window vector's ring; ``found`` False when the ring holds
    no point ``span`` frames before the latest."""
    n_obs = int(w[_N_OBS])
    last = _RING + _ENTRY * ((n_obs - 1) % window)
    for back in range(1, min(n_obs, window)):
        j = _RING + _ENTRY * ((n_obs - 1 - back) % window)
        gap = w[last + 8] - w[j + 8]
        if gap >= span:
            vx = (w[last + 1] - w[j + 1]) * rate / gap
            vy = (w[last + 2] - w[j + 2]) * rate / gap
            return True, w[last + 1], w[last + 2], vx, vy
    return False, 0.0, 0.0, 0.0, 0.0


@numba.njit(cache=True, nogil=True)
def _heading_log_weights(
    w, window, rate, min_speed, cx, cy, width2, spread2, e
):  # pragma: no cover
    """The heading term's exponents of every cell into ``e`` (:func:`_heading_exponents`) from the
    window vector ``w``; False (``e`` untouched) without a direction of travel over
    ``HEADING_SPAN`` frames or below ``min_speed``."""
    found, x, y, vx, vy = _heading(w, window, HEADING_SPAN, rate)
    speed = math.sqrt(vx * vx + vy * vy)
    if not found or speed < min_speed:
        return False
    _heading_exponents(cx, cy, x, y, vx / speed, vy / speed, width2, spread2, e)
    return True


# error_model "numpy": a division by zero gives inf instead of raising, so the loop vectorises
@numba.njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def _heading_exponents(cx, cy, x, y, ux, uy, width2, spread2, e):  # pragma: no cover
    """e = the log heading likelihood of each cell at ``cx, cy`` (unit direction ``ux, uy``
    from ``x, y``), floored at ``_HEADING_FLOOR``; all float32 (for numpy's vectorised ``exp``;
    0.1 um at 1 m). Branch-free, so the loop vectorises."""
    x, y, ux, uy = np.float32(x), np.float32(y), np.float32(ux), np.float32(uy)
    width2, spread2 = np.float32(width2), np.float32(spread2)
    inv_w2 = np.float32(1.0) / width2
    zero, half, floor = np.float32(0.0), np.float32(-0.5), np.float32(_HEADING_FLOOR)
    for c in range(cx.shape[0]):
        rx = cx[c] - x
        ry = cy[c] - y
        along = rx * ux + ry * uy
        perp = ry * ux - rx * uy
        ahead = max(along, zero)
        behind = min(along, zero)
        v = half * (perp * perp / (width2 + spread2 * ahead * ahead) + behind * behind * inv_w2)
        e[c] = max(v, floor)


# ------------------------------------------------------------------------- per-reach data


class TrajectoryCache:
    """One reach's cached trajectories (immutable to its readers; copying returns the same
    object).

    ``traj`` is ``(90, 3, rows)`` float32, world frame: sample ``k``, axis ``a`` of row
    ``r = draw_index * n_cells + cell`` at ``traj[k, a, r]``. Held in the LeafSystem's
    abstract state (inside a :class:`systems.reach_tracker.TrackerState`): pydrake deep-copies
    abstract state on every unrestricted update, and this object's copy is free (a new reach
    gets a new cache).

    The first inference may leave the samples from ``ready`` on to ``rest`` (a callable that
    writes them): they are filled the first time a reader needs them (:meth:`upto`, or
    :attr:`traj` for all), always with the same values, so no reader can tell.
    """

    __slots__ = ("start", "_traj", "_ready", "_rest")

    def __init__(self, start: np.ndarray, traj: np.ndarray, ready: int | None = None, rest=None):
        self.start = np.asarray(start, dtype=float).copy()
        self.start.setflags(write=False)
        self._traj = traj
        self._ready = traj.shape[0] if ready is None or rest is None else int(ready)
        self._rest = rest

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

    def upto(self, k: int) -> np.ndarray:
        """The trajectories with samples 0..k filled (all of them once one past ``ready`` is)."""
        if k >= self._ready:
            self._rest()
            self._ready, self._rest = self._traj.shape[0], None
        return self._traj

    @property
    def ready(self) -> int:
        """Samples filled so far."""
        return self._ready

    @property
    def traj(self) -> np.ndarray:
        return self.upto(self._traj.shape[0] - 1)

    @property
    def rows(self) -> int:
        return self._traj.shape[2]


# Layout of the per-reach window vector (float64): frames since onset, valid observations,
# skipped (NaN) observations, the last two valid observations (frame since onset, x, y, z;
# frame -1: none), then the ring of the last ``window`` valid points (the generated sample it
# is compared with, x, y, z, the displacement per frame (3), its span in frames: 0 none, 1 or 2,
# the frame since onset).
_K, _N_OBS, _N_SKIPPED, _PREV1, _PREV2, _RING = 0, 1, 2, 3, 7, 11
_ENTRY = 9
VELOCITY_SPAN = 2  # frames: the displacement is taken over the last two frames when it can


def window_vector_size(window: int) -> int:
    return _RING + _ENTRY * window


# ------------------------------------------------------------------------------- GridAbc


def default_grid(surrogate: ReachSurrogate) -> ReachGrid:
    """The grid the surrogate's card was built for, placed as the card's person stood."""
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

    ``GridAbc()`` uses the shipped surrogate, the grid of its card and the scenario's defaults.
    ``grid``: a :class:`systems.reach_grid.ReachGrid` (its person's height and cells must be
    covered by the card unless ``require_coverage=False``, for benchmarks on other grids).
    ``threads``: torch threads for the first inference (None: torch's current setting). On a
    2-core machine, 2 threads take about 2 ms when the other core is free but 40 ms when another
    process holds it (OpenMP threads spin at barriers); 1 thread (the default) takes about 3 ms
    either way. ``durations`` None: each row's duration from the Fitts prior (per-row scatter,
    ``nuisance_draws`` blocks of the cells); a sequence: one block per duration. The shape
    nuisances are drawn per row from the card's priors with ``nuisance_seed``. A mirrored grid
    (a right-handed person, :class:`systems.reach_grid.ReachGrid`) mirrors the surrogate.
    Stateful use: ``start_reach(start)`` then ``observe(point)`` per frame. The pure
    pieces (:meth:`make_cache`, :meth:`new_window`, :meth:`step`, :meth:`posterior`) are what
    :class:`systems.reach_tracker.ReachTracker` runs, keeping every changing value in its state.
    """

    def __init__(
        self,
        surrogate: ReachSurrogate | None = None,
        grid=None,
        *,
        durations=DEFAULT_DURATIONS,
        tolerance: float = DEFAULT_TOLERANCE,
        velocity_tolerance: float = DEFAULT_VELOCITY_TOLERANCE,
        rate: float = DEFAULT_RATE,
        nuisance_draws: int = DEFAULT_NUISANCE_DRAWS,
        nuisance_seed: int = DEFAULT_NUISANCE_SEED,
        window: int = DEFAULT_WINDOW,
        kernel: str = DEFAULT_KERNEL,
        fallback_quantile: float = DEFAULT_FALLBACK_QUANTILE,
        require_coverage: bool = True,
        start_margin: float = DEFAULT_START_MARGIN,
        threads: int | None = DEFAULT_THREADS,
        first_samples: int = DEFAULT_FIRST_SAMPLES,
        heading_width: float = DEFAULT_HEADING_WIDTH,
        heading_spread: float = DEFAULT_HEADING_SPREAD,
    ):
        self.surrogate = surrogate or load_surrogate()
        card = self.surrogate.card
        self.grid = grid if grid is not None else default_grid(self.surrogate)
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        if tolerance <= 0 or window < 1 or not 0 <= fallback_quantile <= 1:
            raise ValueError("need tolerance > 0, window >= 1 and 0 <= fallback_quantile <= 1")
        if velocity_tolerance < 0 or rate <= 0 or nuisance_draws < 1:
            raise ValueError("need velocity_tolerance >= 0, rate > 0 and nuisance_draws >= 1")
        if heading_width < 0 or heading_spread < 0:
            raise ValueError("need heading_width >= 0 and heading_spread >= 0")
        lo, hi = card.duration_range
        self.priors = card.priors
        if durations is not None and len(np.atleast_1d(durations)) > 0:
            self.durations = np.atleast_1d(np.asarray(durations, dtype=float))
            if np.any(self.durations < lo - 1e-9) or np.any(self.durations > hi + 1e-9):
                raise SurrogateCoverageError(
                    f"durations {self.durations.tolist()} s lie outside the trained range "
                    f"[{lo}, {hi}] s"
                )
        else:
            self.durations = None
        if require_coverage:
            card.check_grid(self.grid.cells_base, self.grid.height)
        self.require_coverage = require_coverage
        self.tolerance = float(tolerance)
        self.velocity_tolerance = float(velocity_tolerance)
        self.rate = float(rate)
        # velocity_tolerance 0: positions only
        self.velocity_weight = (
            (self.tolerance * self.rate / self.velocity_tolerance) ** 2
            if self.velocity_tolerance > 0
            else 0.0
        )
        self.mirror = bool(getattr(self.grid, "mirror", False))
        self.nuisance_seed = int(nuisance_seed)
        self.window = int(window)
        self.kernel = kernel
        self.fallback_quantile = float(fallback_quantile)
        self.start_margin = float(start_margin)
        self.threads = None if threads is None else int(threads)
        if not 1 <= first_samples <= N_SAMPLES:
            raise ValueError(f"first_samples must be in [1, {N_SAMPLES}], got {first_samples}")
        self.first_samples = int(first_samples)
        self.heading_width = float(heading_width)
        self.heading_spread = float(heading_spread)
        self.cells = np.ascontiguousarray(self.grid.cells_world, dtype=float)
        self.n_cells = len(self.cells)
        # blocks of rows (one per fixed duration, or per nuisance draw)
        self.n_durations = len(self.durations) if self.durations is not None else nuisance_draws
        self.n_rows = self.n_cells * self.n_durations
        self.folded = self.surrogate.folded(self.grid.X_W_base, self.mirror)
        targets = np.tile(self.cells, (self.n_durations, 1))
        rng = np.random.default_rng([self.nuisance_seed, _RNG_STREAM_ROWS])
        self.row_shapes = draw_shapes(rng, self.n_rows, self.priors)
        self.row_scatter = rng.standard_normal(self.n_rows)  # the Fitts durations' z
        fixed = None if self.durations is None else np.repeat(self.durations, self.n_cells)
        self._prepared = self.folded.prepare(targets, fixed, self.row_shapes)
        self._row_durations = torch.empty(self.n_rows)
        self._scratch = self.folded.buffers(self.n_rows)
        self._cache: TrajectoryCache | None = None
        self._window: np.ndarray | None = None
        self._sums: np.ndarray | None = None
        self._weights_w = np.empty(self.n_cells)
        self._heading_exp = np.empty(self.n_cells, dtype=np.float32)
        self._cells_x = self.cells[:, 0].astype(np.float32)
        self._cells_y = self.cells[:, 1].astype(np.float32)
        self._exp_buffer = np.empty(self.n_rows, dtype=np.float32)  # the kernel's exponents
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
        first = self.first_samples
        try:
            with torch.no_grad():
                self.folded.run(
                    self._prepared, start, out, self._scratch, self.row_durations(start), first
                )
            fill = self.folded.rest(self._scratch, out, first) if first < N_SAMPLES else None
        finally:
            if torch.get_num_threads() != before:
                torch.set_num_threads(before)
        traj = out.numpy().reshape(N_SAMPLES, 3, self.n_rows)
        return TrajectoryCache(start, traj, first, self._threaded(fill) if fill else None)

    def _threaded(self, fn):
        """``fn`` run on this estimator's torch threads (restored afterwards)."""

        def run() -> None:
            before = torch.get_num_threads()
            if self.threads is not None and self.threads != before:
                torch.set_num_threads(self.threads)
            try:
                fn()
            finally:
                if torch.get_num_threads() != before:
                    torch.set_num_threads(before)

        return run

    def row_durations(self, start_W) -> torch.Tensor | None:
        """The rows' Fitts durations from ``start_W`` (float32, a reused buffer; fixed
        durations: None)."""
        if self.durations is not None:
            return None
        p = self.priors
        _fitts_durations(
            self.cells, np.asarray(start_W, dtype=float), self.row_scatter, self.n_cells,
            p.fitts_a, p.fitts_b, p.duration_sigma, FITTS_WIDTH, *p.duration_range,
            self._row_durations.numpy(),
        )  # fmt: skip
        return self._row_durations

    def new_window(self) -> tuple[np.ndarray, np.ndarray]:
        """(window vector, sums) of a reach before its first observation."""
        w = np.zeros(window_vector_size(self.window))
        w[_PREV1] = w[_PREV2] = -1.0
        return w, np.zeros(self.n_rows)

    def start_reach(self, start_xyz) -> None:
        """Fills the per-reach cache from the observed start (world) and resets the window."""
        # a new buffer per reach, as in the loop: a cache left part-filled writes into its own
        self._cache = self.make_cache(start_xyz)
        self._window, self._sums = self.new_window()

    # ---- later observations

    def step(self, cache: TrajectoryCache, window: np.ndarray, sums: np.ndarray, point, out=None):
        """One observation: returns the new (window vector, sums); the inputs are not changed.

        A NaN point is skipped (counted; the sums returned are ``sums`` itself); the frame
        count advances either way. ``out``: an array (not ``sums``) to write the new sums into
        (None: a new one).
        """
        w = window.copy()
        p = np.asarray(point, dtype=float).reshape(3)
        if out is None:
            out = np.empty_like(sums)
        traj = cache.upto(min(int(w[_K]), N_SAMPLES - 1))
        if _observe(traj, w, p, self.window, self.velocity_weight, sums, out):
            return w, out
        return w, sums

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
        """Kernel weights from the running sums, marginalised over the nuisance draws."""
        n_in = min(int(window[_N_OBS]), self.window)
        frames, skipped = int(window[_K]), int(window[_N_SKIPPED])
        if n_in == 0:
            return dc.replace(
                self.prior_posterior(prior_log_weights), frames=frames, skipped=skipped
            )
        pw = self.prior_weights(prior_log_weights)
        h = self.heading_weights(window)
        positive = False
        if h is not None:  # a factor per cell, as the prior is (float32 alone: no copy)
            positive = pw is None  # the heading's weights are never zero
            pw = h if pw is None else pw * h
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
            if not use_prior or positive or self._prior_positive(pw):
                accepted, total = self._gaussian_numpy(sums, threshold, scale, pw, out)
            else:  # rows of zero prior weight are left out of the best row and the count
                accepted, total = _gaussian_weights_within(
                    sums, threshold, scale, pw_arr, use_prior, self.n_durations, self.n_cells,
                    out,
                )  # fmt: skip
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

    def heading_weights(self, window, width=None, spread=None) -> np.ndarray | None:
        """(cells,) the heading likelihood (module doc) of each cell from the reach's ``window``
        vector (float32, a buffer the next call overwrites); ``width`` and ``spread`` (None: the
        configured ones) are its parameters. None without a heading term, a measured direction
        of travel, or a speed of at least ``HEADING_SPEED``. Never zero (the exponent is floored
        at -30), so the kernel's best row and fallback are those of the prior alone."""
        width = self.heading_width if width is None else float(width)
        spread = self.heading_spread if spread is None else float(spread)
        e = self._heading_exp
        if width <= 0 or not _heading_log_weights(
            window, self.window, self.rate, HEADING_SPEED, self._cells_x, self._cells_y,
            width * width, spread * spread, e,
        ):  # fmt: skip
            return None
        return np.exp(e, out=e)

    @staticmethod
    def _prior_positive(pw) -> bool:
        return bool(pw.min() > 0.0)

    def _gaussian_numpy(self, sums, threshold, scale, pw, out) -> tuple[int, float]:
        """:func:`_gaussian_weights_within` for priors without zeros, with numpy's vectorised
        float32 ``exp`` between two compiled passes (about three times faster at 9,100 rows):
        weights relative to the best row, marginalised, times the prior, normalised into
        ``out``. Returns (accepted, total); (0, 0.0) with ``out`` untouched when no row is
        within ``threshold``."""
        best = float(sums.min())  # numpy's vectorised minimum
        if best > threshold:
            return 0, 0.0
        e = self._exp_buffer
        accepted = _exponents(sums, best, scale, threshold, e)
        np.exp(e, out=e)
        use_prior = pw is not None
        total = _marginalise(
            e, pw if use_prior else _EMPTY, use_prior, self.n_durations, self.n_cells, out
        )
        return accepted, total

    def _quantile_threshold(self, sums, pw) -> float:
        """The fallback quantile of the sums of the rows with a prior weight > 0."""
        s = sums if pw is None or (pw > 0).all() else sums[np.tile(pw > 0, self.n_durations)]
        return float(np.quantile(s, self.fallback_quantile))


_EMPTY = np.zeros(0)
_RNG_STREAM_ROWS = 15  # the rows' nuisance draws


@functools.cache
def _warm_up() -> None:
    """Compiles the numba kernels once (cached on disk), so no first call pays for it."""
    traj = np.zeros((2, 3, 4), dtype=np.float32)
    p = np.zeros(6)
    s, out = np.zeros(4), np.zeros(4)
    _step_sums(traj, 1, p, 1, 0, p, 0, True, 1.0, s, out)
    _step_sums(traj, 1, p, 1, 0, p, 0, False, 1.0, s, out)
    e = np.zeros(4, dtype=np.float32)
    _exponents(s, 0.0, 1.0, 1.0, e)
    w2 = np.zeros(2)
    f32 = np.ones(2, dtype=np.float32)  # the heading's weights as the prior
    for prior, use in ((_EMPTY, False), (np.ones(2), True), (f32, True)):
        _marginalise(e, prior, use, 2, 2, w2)
    w = np.zeros(window_vector_size(2))
    for lam in (0.0, 1.0):
        _observe(traj, w.copy(), np.zeros(3), 2, lam, s, out)
    _fitts_durations(np.zeros((2, 3)), np.zeros(3), s, 2, 0.2, 0.1, 0.3, 0.05, 0.4, 2.0, out)
    h = np.zeros(2, dtype=np.float32)
    _heading_log_weights(w, 2, 30.0, 0.05, h.copy(), h.copy(), 1e-3, 1e-2, h)
    _fitts_durations(
        np.zeros((2, 3)), np.zeros(3), s, 2, 0.2, 0.1, 0.3, 0.05, 0.4, 2.0, out.astype(np.float32)
    )
    w = np.zeros(2)
    for prior, use in ((_EMPTY, False), (np.ones(2), True), (f32, True)):
        _uniform_weights(s, 1.0, prior, use, 2, 2, w)
        _count_within(s, 1.0, prior, use, 2)
        _gaussian_weights(s, 1.0, 0.0, prior, use, 2, 2, w)
        _gaussian_weights_within(s, 1.0, 1.0, prior, use, 2, 2, w)
    ObjectProbabilities.from_weights(w, np.zeros((2, 3)), np.zeros((1, 3)), 1.0)
