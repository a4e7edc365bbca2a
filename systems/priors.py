"""Informative priors over the reach target (the paper's Section III-D): the plain densities.

Every prior is a density over the **table plane at the grasp height** (targets and grid cells
sit at a cube centre's height): ``log_prob(points)`` takes world points ``(N, 3)`` (or
``(N, 2)``), reads their x and y, and returns the log density in 1/m^2; ``sample(rng, n)``
returns ``(n, 3)`` world points on that plane.

* :func:`proximity_prior`: a Normal near the person, ``N(mu_human, 0.1 I)`` by default (the
  paper's; 0.1 I is the covariance, sigma about 0.32 m). ``mu_human`` is the person's base
  position plus a body-frame offset (default: under the left shoulder, the reaching side).
* :func:`gaze_prior`: a fixation is evidence, not proof. Each gaze ray (origin, direction)
  meets the plane; rays pointing upward or level, and hits off the table, are ignored. The rays
  of the last ``window`` s (:func:`in_gaze_window`; default 1 s) are split into fixations (a turn
  of more than ``break_angle`` from the current fixation's mean direction starts a new one). A
  fixation weighs the sum of its rays' ``exp(-age / recency)`` (recent and long fixations count
  most); one on the box (an ``exclude`` rectangle) weighs nothing, and a glance at the robot
  lands off the table or on it as any other brief fixation. Each fixation gives a robust
  likelihood: a Normal at its hits' median with covariance ``gain * cov(hits) + floor``, plus a
  wide tail mode (``tail_weight`` of its weight, ``tail_scale`` times the spread), a two-scale
  approximation of a Student-t, so a fixation off the target (a bias, a glance at a candidate)
  does not rule the target out. The floor is the tracker's accuracy (an angle, default 2.5
  degrees) projected on the table at the fixation's distance: ``L tan(a)`` across the ray and
  ``L tan(a) / sin(elevation)`` along it, so a bias, which the hits' own scatter cannot show, is
  covered.
* :func:`object_prior`: a Gaussian mixture with one mode per detected object, weight
  proportional to the detection confidence ``c``, isotropic sigma ``(size / 2) / sqrt(c)``: a
  confident detection puts one sigma at the cube's half edge, a doubtful one widens it.
* :class:`MixturePrior`: a weighted mixture of the above with the scenario's weights; a
  component without data (no gaze hits, no objects) drops out and the rest renormalise.

:class:`systems.prior_mixture.PriorMixture` wraps them as a Drake system.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba
import numpy as np

LOG_2PI = math.log(2.0 * math.pi)
_EYE2 = np.eye(2)
_EYE2.setflags(write=False)
DEFAULT_PROXIMITY_COV = 0.1  # m^2: the paper's N(0, 0.1 I)
DEFAULT_GAZE_WINDOW = 1.0  # s: the rays that make the gaze prior (weighted by recency)
DEFAULT_GAZE_FLOOR_ANGLE = math.radians(2.5)  # rad: the tracker's per-fixation accuracy
DEFAULT_GAZE_GAIN = 1.0  # covariance = gain * cov(hits) + floor
DEFAULT_GAZE_RECENCY = 0.3  # s: a ray's weight exp(-age / recency)
DEFAULT_GAZE_TAIL_WEIGHT = 0.2  # share of each fixation's weight in its wide (tail) mode
DEFAULT_GAZE_TAIL_SCALE = 3.0  # the tail mode's spread over the core's
DEFAULT_GAZE_BREAK_ANGLE = math.radians(4.0)  # rad: a turn this large starts a new fixation


# ------------------------------------------------------------------------------ densities


def _xy(points) -> np.ndarray:
    p = np.atleast_2d(np.asarray(points, dtype=float))
    if p.shape[1] not in (2, 3):
        raise ValueError(f"points must be (N, 2) or (N, 3), got shape {p.shape}")
    return p[:, :2]


# A term below e^-_LOG_CUTOFF of its group's largest changes the group's sum by less than 1e-21
# relative (far below a double's resolution): it is skipped, without an exp.
_LOG_CUTOFF = 50.0


@numba.njit(cache=True, nogil=True)
def _group_log_probs(pts, modes, starts, out):  # pragma: no cover (compiled)
    """``out[g, i] = log sum_k exp(t_k)`` at point ``i`` (``pts`` ``(2, N)``: x and y rows)
    over the modes ``k`` of group ``g`` (rows ``starts[g]:starts[g + 1]`` of ``modes``), with
    ``t_k = log_norm_k - q_k / 2``, ``q_k`` the quadratic form [a b/2; b/2 c] of the point minus
    the mean; a mode row is (mean x, mean y, a, b, c, log_norm). Per group: every ``t_k`` and
    their running maximum over the points (a loop over the points, per mode), then the sum of
    ``exp(t_k - max)`` per point, in mode order."""
    n = pts.shape[1]
    x, y = pts[0], pts[1]
    terms = np.empty((modes.shape[0], n))
    for g in range(len(starts) - 1):
        lo, hi = starts[g], starts[g + 1]
        top = out[g]
        for i in range(n):
            top[i] = -np.inf
        for k in range(lo, hi):
            mx, my, a, b, c, log_norm = modes[k]
            tk = terms[k]
            for i in range(n):
                dx, dy = x[i] - mx, y[i] - my
                t = log_norm - 0.5 * ((a * dx + b * dy) * dx + c * dy * dy)
                tk[i] = t
                top[i] = t if t > top[i] else top[i]
        if hi - lo == 1:  # one mode: its term plus log(exp(0)); NaN where it is not finite
            for i in range(n):
                t = terms[lo, i]
                top[i] = t + 0.0 if np.isfinite(t) else np.nan
            continue
        for i in range(n):
            peak = top[i]
            total = 0.0
            for k in range(lo, hi):
                d = terms[k, i] - peak
                if d == 0.0:  # the largest term (its exp is 1)
                    total += 1.0
                elif not d <= -_LOG_CUTOFF:  # (a NaN goes on to the exp)
                    total += np.exp(d)
            top[i] = peak + (0.0 if total == 1.0 else np.log(total))


def _factor(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Cholesky factors, inverses) of covariances ``(m, 2, 2)``; raises ``LinAlgError`` for one
    that is not positive definite. Diagonal ones (the proximity and object priors) in closed
    form: the square roots and reciprocals of the diagonal, exactly what LAPACK computes for a
    diagonal matrix (each a single correctly rounded operation), without its call overhead."""
    m = len(cov)
    flat = cov.reshape(m, 4)
    if m == 1:
        a, b, c, d = flat[0].tolist()
        if b == 0.0 and c == 0.0 and a > 0.0 and d > 0.0:
            chol = np.array([[[math.sqrt(a), 0.0], [0.0, math.sqrt(d)]]])
            return chol, np.array([[[1.0 / a, 0.0], [0.0, 1.0 / d]]])
    elif not flat[:, 1:3].any() and (flat[:, ::3] > 0).all():
        chol, inv = np.zeros((m, 4)), np.zeros((m, 4))
        chol[:, ::3] = np.sqrt(flat[:, ::3])
        inv[:, ::3] = 1.0 / flat[:, ::3]
        return chol.reshape(m, 2, 2), inv.reshape(m, 2, 2)
    return np.linalg.cholesky(cov), np.linalg.inv(cov)


class GaussianMixture2D:
    """A Gaussian mixture on the plane ``z``: weights ``(m,)``, means ``(m, 2)``, covs ``(m, 2, 2)``.

    A single Normal is a mixture of one. Immutable (arrays are read-only copies).
    """

    def __init__(self, weights, means, covs, z: float):
        w = np.atleast_1d(np.asarray(weights, dtype=float))
        mu = np.atleast_2d(np.asarray(means, dtype=float))
        cov = np.asarray(covs, dtype=float).reshape(len(mu), 2, 2)
        if len(w) != len(mu) or len(w) == 0:
            raise ValueError("need as many weights as means, at least one")
        total = w.sum()
        if (w < 0).any() or total <= 0 or not np.isfinite(w).all():
            raise ValueError(f"weights must be non-negative and finite with a positive sum: {w}")
        if not (np.isfinite(mu).all() and np.isfinite(cov).all()):
            raise ValueError("means and covariances must be finite")
        chol, inv = _factor(cov)  # raises for a covariance that is not positive definite
        self.weights = w / total
        self.means, self.covs, self.z = mu, cov, float(z)
        self._chol = chol
        self._inv = inv
        self._log_norm = (
            np.log(np.maximum(self.weights, 1e-300))
            - LOG_2PI
            - np.log(chol[:, 0, 0] * chol[:, 1, 1])
        )
        # The kernel's rows: mean x, mean y, the quadratic form's a, b, c, log_norm.
        self._modes = np.empty((len(w), 6))
        self._modes[:, :2] = mu
        self._modes[:, 2] = inv[:, 0, 0]
        self._modes[:, 3] = inv[:, 0, 1] + inv[:, 1, 0]
        self._modes[:, 4] = inv[:, 1, 1]
        self._modes[:, 5] = self._log_norm
        for a in (self.weights, self.means, self.covs, self._inv, self._log_norm, self._chol):
            a.setflags(write=False)
        self._modes.setflags(write=False)
        self._bounds = np.array([0, len(w)])  # the kernel's group bounds: one group

    def __len__(self) -> int:
        return len(self.weights)

    def component_log_probs(self, points) -> np.ndarray:
        """``(N, m)``: log of weight x density of each component at each point."""
        xy = _xy(points)
        dx = xy[:, 0:1] - self.means[None, :, 0]
        dy = xy[:, 1:2] - self.means[None, :, 1]
        a, b, c = self._inv[:, 0, 0], self._inv[:, 0, 1] + self._inv[:, 1, 0], self._inv[:, 1, 1]
        m = (a * dx + b * dy) * dx + c * dy * dy  # the quadratic form, without a 3-way einsum
        return self._log_norm[None] - 0.5 * m

    def log_prob(self, points) -> np.ndarray:
        """Log density (1/m^2) at each point's (x, y) (one fused pass: a compiled kernel)."""
        pts = np.ascontiguousarray(_xy(points).T, dtype=float)
        out = np.empty((1, pts.shape[1]))
        _group_log_probs(pts, self._modes, self._bounds, out)
        return out[0]

    def sample(self, rng, n: int) -> np.ndarray:
        """``(n, 3)`` world points on the plane."""
        rng = np.random.default_rng(rng)
        k = rng.choice(len(self.weights), size=n, p=self.weights)
        e = rng.standard_normal((n, 2))
        xy = self.means[k] + np.einsum("nij,nj->ni", self._chol[k], e)
        return np.column_stack([xy, np.full(n, self.z)])

    @property
    def mean(self) -> np.ndarray:
        """(2,) the mixture's mean (x, y)."""
        return self.weights @ self.means


def normal_prior(mean_xy, cov, z: float) -> GaussianMixture2D:
    """One Normal on the plane ``z``; ``cov`` a scalar (times I) or a 2 x 2 matrix."""
    cov = np.asarray(cov, dtype=float)
    cov = cov * _EYE2 if cov.ndim == 0 else cov.reshape(2, 2)
    return GaussianMixture2D([1.0], [np.asarray(mean_xy, dtype=float)[:2]], [cov], z)


def proximity_prior(
    human_pose, z: float, cov: float = DEFAULT_PROXIMITY_COV, offset=(0.0, 0.0)
) -> GaussianMixture2D:
    """``N(mu_human, cov I)``: ``human_pose`` (x, y, yaw) of the person's base in the world;
    ``mu_human`` is the base plus ``offset`` (body frame: x forward, y to the left), m."""
    x, y, yaw = np.asarray(human_pose, dtype=float).reshape(3)
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy = offset
    return normal_prior([x + c * ox - s * oy, y + s * ox + c * oy], cov, z)


# ------------------------------------------------------------------------------ gaze


def in_gaze_window(times, now: float, window: float) -> np.ndarray:
    """Which rays (their times ``(k,)``, s) make the gaze prior at ``now``: those younger than
    ``window`` s and not from the future, ``now - window < t <= now`` (1 ns margins, so frame
    times that land on the bounds count the same way everywhere); NaN times: none."""
    age = now - np.asarray(times, dtype=float)
    return np.isfinite(age) & (age < window - 1e-9) & (age >= -1e-9)


def gaze_hits(origins, directions, z: float, table_half=None) -> tuple[np.ndarray, np.ndarray]:
    """Where rays meet the plane ``z``: (hits ``(k, 2)``, the index of each hit's ray).

    Rays that point upward or level, that are not finite, or whose hit lies off the table
    (``|x| > table_half[0]`` or ``|y| > table_half[1]``; None: no table bound) are ignored.
    """
    o = np.asarray(origins, dtype=float).reshape(-1, 3)
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    finite = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    all_finite = finite.all()  # (the usual case: the window holds finite rays only)
    norm = np.linalg.norm(d if all_finite else np.where(finite[:, None], d, 0.0), axis=1)
    if all_finite and (norm > 0).all():
        dz = d[:, 2] / norm
    else:
        dz = np.where(finite & (norm > 0), d[:, 2] / np.where(norm > 0, norm, 1.0), 0.0)
    down = finite & (dz < -1e-6) & (o[:, 2] > z)
    idx = np.flatnonzero(down)
    if len(idx) == 0:
        return np.zeros((0, 2)), idx
    s = (z - o[idx, 2]) / d[idx, 2]
    hits = o[idx, :2] + s[:, None] * d[idx, :2]
    if table_half is not None:
        h = np.asarray(table_half, dtype=float)
        on = (np.abs(hits) <= h + 1e-12).all(axis=1)
        if not on.all():
            hits, idx = hits[on], idx[on]
    return hits, idx


def _fixations(directions: np.ndarray, break_angle: float) -> np.ndarray:
    """A fixation number per ray (rays oldest first): a new fixation starts where a ray turns
    more than ``break_angle`` from the running mean direction of the current one."""
    labels = np.zeros(len(directions), dtype=int)
    cos_break = math.cos(break_angle)
    total = directions[0].copy()
    for i in range(1, len(directions)):
        mean = total / np.linalg.norm(total)
        if float(directions[i] @ mean) < cos_break:
            labels[i] = labels[i - 1] + 1
            total = directions[i].copy()
        else:
            labels[i] = labels[i - 1]
            total += directions[i]
    return labels


def _in_rectangles(points: np.ndarray, rectangles) -> np.ndarray:
    """Which points (k, 2) lie in any axis-aligned rectangle row (cx, cy, half x, half y)."""
    r = np.asarray(rectangles, dtype=float).reshape(-1, 4)
    if not len(r):
        return np.zeros(len(points), dtype=bool)
    d = np.abs(points[:, None, :] - r[None, :, :2]) <= r[None, :, 2:]
    return d.all(axis=2).any(axis=1)


def _floor(mean, eye, z: float, floor_angle: float) -> list[list[float]]:
    """The angular accuracy projected on the plane at ``mean`` seen from ``eye`` (2 x 2)."""
    rel = np.array([mean[0] - eye[0], mean[1] - eye[1], z - eye[2]])
    length = float(np.linalg.norm(rel))
    horizontal = float(np.hypot(rel[0], rel[1]))
    sin_el = max(abs(float(rel[2])) / length, 0.2)  # grazing rays: cap the stretch at 5x
    across = length * math.tan(floor_angle)
    along = across / sin_el
    u = (
        (float(rel[0]) / horizontal, float(rel[1]) / horizontal)
        if horizontal > 1e-9
        else (1.0, 0.0)
    )
    v = (-u[1], u[0])
    return [[along**2 * (u[i] * u[j]) + across**2 * (v[i] * v[j]) for j in (0, 1)] for i in (0, 1)]


def gaze_prior(
    origins,
    directions,
    z: float,
    table_half=None,
    gain: float = DEFAULT_GAZE_GAIN,
    floor_angle: float = DEFAULT_GAZE_FLOOR_ANGLE,
    ages=None,
    recency: float = DEFAULT_GAZE_RECENCY,
    tail_weight: float = DEFAULT_GAZE_TAIL_WEIGHT,
    tail_scale: float = DEFAULT_GAZE_TAIL_SCALE,
    break_angle: float = DEFAULT_GAZE_BREAK_ANGLE,
    exclude=(),
) -> GaussianMixture2D | None:
    """The gaze mixture from the rays of the window (see the module docstring); None: no hit
    that counts. ``ages``: s since each ray (None: all now); ``exclude``: rectangles (cx, cy,
    half x, half y) whose fixations carry no weight (the box)."""
    hits, idx = gaze_hits(origins, directions, z, table_half)
    if len(hits) == 0:
        return None
    o = np.asarray(origins, dtype=float).reshape(-1, 3)[idx]
    d = np.asarray(directions, dtype=float).reshape(-1, 3)[idx]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    age = np.zeros(len(idx)) if ages is None else np.asarray(ages, dtype=float).reshape(-1)[idx]
    order = np.argsort(-age, kind="stable")  # oldest first
    hits, o, d, age = hits[order], o[order], d[order], age[order]
    labels = _fixations(d, break_angle)
    frame_w = np.exp(-np.maximum(age, 0.0) / recency) if recency > 0 else np.ones(len(age))
    weights, means, covs = [], [], []
    for j in range(labels[-1] + 1):
        sel = labels == j
        h = hits[sel]
        mean = np.median(h, axis=0) if len(h) > 2 else h.mean(axis=0)
        if _in_rectangles(mean[None], exclude)[0]:
            continue
        w = float(frame_w[sel].sum())
        spread = np.cov(h.T, bias=True) if len(h) > 1 else np.zeros((2, 2))
        cov = gain * spread + np.asarray(_floor(mean, o[sel].mean(axis=0), z, floor_angle))
        weights.append((1.0 - tail_weight) * w)
        means.append(mean)
        covs.append(cov)
        if tail_weight > 0:
            weights.append(tail_weight * w)
            means.append(mean)
            covs.append(tail_scale**2 * cov)
    if not weights or sum(weights) <= 0:
        return None
    return GaussianMixture2D(weights, means, covs, z)


# ---------------------------------------------------------------------------- objects


def object_prior(
    positions, z: float, sizes=0.045, confidences=None, min_confidence: float = 0.05
) -> GaussianMixture2D | None:
    """One mode per object ``(m, 3)`` (or ``(m, 2)``): weight ~ confidence, sigma
    ``(size / 2) / sqrt(confidence)``; confidences are clipped to ``[min_confidence, 1]``.
    None when there is no object."""
    p = np.asarray(positions, dtype=float)
    if p.size == 0:
        return None
    xy = _xy(p)
    m = len(xy)
    c = np.ones(m) if confidences is None else np.asarray(confidences, dtype=float).reshape(m)
    c = np.minimum(np.maximum(c, min_confidence), 1.0)  # (np.clip, without its overhead)
    size = np.asarray(sizes, dtype=float)
    if size.ndim:
        size = np.broadcast_to(size, (m,))
    sigma = (size / 2.0) / np.sqrt(c)
    covs = sigma[:, None, None] ** 2 * _EYE2[None]
    return GaussianMixture2D(c, xy, covs, z)


# ---------------------------------------------------------------------------- mixture


COMPONENTS = ("proximity", "gaze", "objects")


@dc.dataclass(frozen=True)
class PriorWeights:
    """Mixture weights of the three priors (renormalised over those with data)."""

    proximity: float = 0.004
    gaze: float = 0.98
    objects: float = 0.016

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in COMPONENTS}


class MixturePrior:
    """A weighted mixture of priors; components given as None (no data) or with weight 0 drop
    out and the remaining weights renormalise. ``components``: name -> :class:`GaussianMixture2D`
    or None."""

    def __init__(self, components: dict, weights: dict[str, float]):
        used = {
            k: (float(weights.get(k, 0.0)), p)
            for k, p in components.items()
            if p is not None and float(weights.get(k, 0.0)) > 0.0
        }
        if any(w < 0 for w, _ in used.values()):
            raise ValueError(f"mixture weights must be non-negative, got {weights}")
        total = sum(w for w, _ in used.values())
        self.names = tuple(used)
        self.weights = np.array([w / total for w, _ in used.values()]) if used else np.zeros(0)
        self.components = tuple(p for _, p in used.values())
        self.z = self.components[0].z if self.components else float("nan")
        if used:  # the components' kernel rows and group bounds, and their log weights
            self._modes = np.concatenate([p._modes for p in self.components])
            self._bounds = np.cumsum([0] + [len(p) for p in self.components])
            self._log_weights = np.array([np.log(w) for w in self.weights])

    @property
    def empty(self) -> bool:
        """True when no component has data (log_prob is then flat: 0 everywhere)."""
        return len(self.components) == 0

    def log_prob(self, points) -> np.ndarray:
        """Log mixture density (1/m^2); all zeros (flat) when empty."""
        pts = np.ascontiguousarray(_xy(points).T, dtype=float)
        if self.empty:
            return np.zeros(pts.shape[1])
        # Each component's log density (one compiled pass for all), a row per component, then
        # the log-sum-exp over the weighted components (down the rows).
        c = np.empty((len(self.components), pts.shape[1]))
        _group_log_probs(pts, self._modes, self._bounds, c)
        c += self._log_weights[:, None]
        top = c.max(axis=0)
        return top + np.log(np.exp(c - top).sum(axis=0))

    def sample(self, rng, n: int) -> np.ndarray:
        """``(n, 3)`` points: a component drawn by weight, then a point from it."""
        if self.empty:
            raise ValueError("an empty mixture (no component has data) cannot be sampled")
        rng = np.random.default_rng(rng)
        k = rng.choice(len(self.components), size=n, p=self.weights)
        out = np.empty((n, 3))
        for i, p in enumerate(self.components):
            sel = np.flatnonzero(k == i)
            if len(sel):
                out[sel] = p.sample(rng, len(sel))
        return out


@dc.dataclass(frozen=True)
class PriorParams:
    """Settings of the three priors and their mixture."""

    weights: PriorWeights = dc.field(default_factory=PriorWeights)
    proximity_cov: float = DEFAULT_PROXIMITY_COV  # m^2 (times I)
    proximity_offset: tuple[float, float] = (0.0, 0.22)  # m, body frame: the left shoulder
    gaze_window: float = DEFAULT_GAZE_WINDOW  # s
    gaze_gain: float = DEFAULT_GAZE_GAIN
    gaze_floor_angle: float = DEFAULT_GAZE_FLOOR_ANGLE  # rad
    gaze_recency: float = DEFAULT_GAZE_RECENCY  # s
    gaze_tail_weight: float = DEFAULT_GAZE_TAIL_WEIGHT
    gaze_tail_scale: float = DEFAULT_GAZE_TAIL_SCALE
    gaze_break_angle: float = DEFAULT_GAZE_BREAK_ANGLE  # rad
    # Rectangles (cx, cy, half x, half y), m, where a fixation is on the box (the default
    # scene's box, outer footprint).
    gaze_exclude: tuple = ((-0.05, 0.48, 0.138, 0.138),)
    object_size: float = 0.045  # m, the cubes' edge


def gaze_prior_of(
    params: PriorParams, origins, directions, z: float, table_half=None, ages=None
) -> GaussianMixture2D | None:
    """:func:`gaze_prior` with the settings of ``params``."""
    return gaze_prior(
        origins,
        directions,
        z,
        table_half,
        params.gaze_gain,
        params.gaze_floor_angle,
        ages,
        params.gaze_recency,
        params.gaze_tail_weight,
        params.gaze_tail_scale,
        params.gaze_break_angle,
        params.gaze_exclude,
    )


def make_mixture(
    params: PriorParams,
    z: float,
    human_pose=None,
    gaze_origins=None,
    gaze_directions=None,
    objects=None,
    confidences=None,
    table_half=None,
    gaze_ages=None,
) -> MixturePrior:
    """The mixture from raw data (any part None: that component has no data; ``gaze_ages``: s
    since each ray, None: all now)."""
    parts = {
        "proximity": None
        if human_pose is None
        else proximity_prior(human_pose, z, params.proximity_cov, params.proximity_offset),
        "gaze": None
        if gaze_origins is None
        else gaze_prior_of(params, gaze_origins, gaze_directions, z, table_half, gaze_ages),
        "objects": None
        if objects is None
        else object_prior(objects, z, params.object_size, confidences),
    }
    return MixturePrior(parts, params.weights.as_dict())


def grid_log_weights(prior: MixturePrior | GaussianMixture2D | None, cells) -> np.ndarray:
    """Log-weights over grid cells ``(N, 3)`` or their ``(N, 2)`` x and y (cells are equal
    squares: the log density).

    None or an empty mixture: zeros (uniform).
    """
    cells = np.asarray(cells, dtype=float)
    if prior is None or (isinstance(prior, MixturePrior) and prior.empty):
        return np.zeros(len(cells))
    return prior.log_prob(cells)
