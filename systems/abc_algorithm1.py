"""The paper's Algorithm 1 (ABC rejection) with its grid prior and its generators.

Felip et al.'s reaching-intent ABC, in its direct form: :func:`abc_reject` samples parameter
rows from any prior (:class:`GridPrior`: a cell by its weight, a point inside it, a duration),
generates reaches with any generator (the surrogate, :class:`SurrogateGenerator`, or the physics
generator, :class:`PhysicsGenerator`), and keeps the samples whose windowed MSE against the
observed reach is within the tolerance, in vectorised batches, until ``n`` are accepted or the
budget is spent. :func:`windowed_mse` is the direct (non-incremental) form of what
:class:`systems.grid_abc.GridAbc` keeps in running sums.

Units: metres, seconds; points are world-frame.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
import torch
from pydrake.math import RigidTransform

from systems.grid_abc import DEFAULT_FALLBACK_QUANTILE, DEFAULT_WINDOW
from systems.human_arm_generator import HumanArmCore
from systems.reach_nuisance import draw_shapes
from systems.reach_surrogate import N_OUTPUTS, N_SAMPLES, ReachSurrogate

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
    """A prior over the grid's cells for :func:`abc_reject`: rows ``[x, y, z, duration]``, and
    with ``priors`` the shape nuisances after them (``[..., duration, shape (4)]``).

    A cell is drawn by its weight (``log_weights``; None: uniform), a point uniformly inside it
    (in the grid's base-frame x and y), a duration uniformly from ``durations`` (discrete)
    or ``duration_range``, and the shapes from ``priors``
    (:class:`systems.reach_nuisance.NuisancePriors`; None: none drawn).
    """

    def __init__(self, grid, log_weights=None, durations=None, duration_range=None, priors=None):
        self.grid = grid
        self.cells = grid.cells_world
        lw = np.zeros(len(self.cells)) if log_weights is None else np.asarray(log_weights, float)
        p = np.exp(lw - lw.max())
        self.p = p / p.sum()
        self.durations = None if durations is None else np.atleast_1d(np.asarray(durations, float))
        self.duration_range = duration_range
        self.priors = priors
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
        rows = [xyz, d[:, None]]
        if self.priors is not None:
            rows.append(draw_shapes(rng, n, self.priors))
        return np.concatenate(rows, axis=1)


class SurrogateGenerator:
    """The surrogate as an :func:`abc_reject` generator from a fixed start (world).

    ``generator(rows)`` with rows ``[x, y, z, duration]`` (world target), or with the shape
    nuisances after them, returns ``(n, 90, 3)`` world trajectories (a float32 view).
    """

    def __init__(self, surrogate: ReachSurrogate, start_xyz, X_W_base: RigidTransform):
        self.folded = surrogate.folded(X_W_base)
        self.start = np.asarray(start_xyz, dtype=float)

    def __call__(self, rows) -> np.ndarray:
        rows = np.asarray(rows, dtype=float)
        pre = self.folded.prepare(
            rows[:, :3], rows[:, 3], rows[:, 4:8] if rows.shape[1] > 4 else None
        )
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
