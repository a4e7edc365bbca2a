"""Reach families for held-out evaluation: hand references the estimator was never fitted to.

``hrc evaluate-intent --family NAME`` simulates its reaches with one of these hand references,
tracked by the full arm exactly like the simulated person's (:mod:`systems.human_reach`). Each
family is a seeded draw ``draw(rng, start, aim) -> reference`` whose result has ``duration``
(s, the end of the reach: what the evaluation's fractions refer to) and
``reference(times) -> (x_des, v_ff)`` ``(n, 3)`` (times in s from the onset; the start held
before 0, the end after). Points are in any frame whose z axis is vertical.

The parameters below were set from the cited literature before any evaluation ran and are
never chosen on the evaluation's layouts or seeds.

* ``person``: the simulated person's own family, :func:`systems.human_reach.draw_reach`.
* ``via_point``: minimum jerk through one via point (Flash & Hogan 1985: piecewise quintics,
  position to snap continuous at the via point) aimed at an erroneous endpoint, plus a late
  corrective submovement, a second minimum-jerk displacement superposed on the first
  (Flash & Henis 1991; primary plus corrective submovements: Meyer et al. 1988).
  The primary aims at the target plus an error of 5 % of the distance along the movement and
  2.5 % across it (extent more variable than direction: Gordon, Ghilardi & Ghez 1994); the via
  point, halfway in time, is lifted 2-8 cm and pushed sideways N(0, 2 cm) (gently curved paths:
  Atkeson & Hollerbach 1985). The primary's duration follows Fitts' law
  ``a + b log2(2 A / W)`` with ``a = 0.2`` s, ``b = 0.15`` s/bit (the range of reach and
  pointing studies: Fitts 1954; MacKenzie 1992), ``W`` the cube's 5 cm and a log-normal spread
  of 10 %; the correction starts at 60-80 % of it and lasts 0.2-0.3 s (Meyer et al. 1988).
* ``second_order``: the hand as a damped second-order system pulled toward a virtual
  equilibrium point that moves at constant speed from the start to the endpoint (a gradual
  shift of the equilibrium: Bizzi et al. 1984), with a lift of 2-8 cm along the way.
  Natural frequency 1.5-2.5 Hz and damping ratio 0.6-1.0 (the range of arm stiffness and
  viscosity estimates: Flash 1987; Mussa-Ivaldi, Hogan & Bizzi 1985). The commanded
  acceleration carries signal-dependent noise, its standard deviation 10 % of its magnitude
  (Harris & Wolpert 1998; force variability grows in proportion to force: Schmidt et al. 1979;
  Jones, Hamilton & Wolpert 2002), low-passed with a 40 ms time constant (the twitch of a
  motor unit). The ramp lasts the Fitts time above; the reach ends when the hand stays within
  5 mm of where it comes to rest.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from systems.human_reach import draw_reach

FAMILIES = ("person", "via_point", "second_order")
CUBE_WIDTH = 0.05  # m: Fitts' target width W


@dc.dataclass(frozen=True)
class FittsParams:
    """Movement time ``(a + b log2(2 A / W)) exp(N(0, cv^2))`` (s)."""

    a: float = 0.2
    b: float = 0.15
    width: float = CUBE_WIDTH
    cv: float = 0.10


def fitts_time(rng, distance: float, p: FittsParams = FittsParams()) -> float:
    bits = math.log2(max(2.0 * distance / p.width, 1.0))
    return float((p.a + p.b * bits) * math.exp(rng.normal(0.0, p.cv)))


def _frames(start, end) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal unit vectors along and to the left of the motion."""
    d = np.asarray(end, float) - np.asarray(start, float)
    h = np.array([d[0], d[1], 0.0])
    n = np.linalg.norm(h)
    fwd = h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    return fwd, np.array([-fwd[1], fwd[0], 0.0])


# ------------------------------------------------------------------------------ via point


def via_point_coefficients(x0, xv, xf, tau1: float) -> np.ndarray:
    """Minimum-jerk coefficients through a via point (Flash & Hogan 1985).

    Two quintics in normalised time ``tau`` (powers of ``tau``), ``(2, 6, 3)``: the first on
    ``[0, tau1]``, the second on ``[tau1, 1]``; rest at both ends (zero velocity and
    acceleration), both pass ``xv`` at ``tau1`` with velocity, acceleration, jerk and snap
    continuous there.
    """
    x0, xv, xf = (np.asarray(v, float) for v in (x0, xv, xf))

    def row(t, d):  # d-th derivative of [1, t, ..., t^5]
        r = np.zeros(6)
        for i in range(d, 6):
            r[i] = math.factorial(i) / math.factorial(i - d) * t ** (i - d)
        return r

    A = np.zeros((12, 12))
    b = np.zeros((12, 3))
    eqs = [
        (0, row(0.0, 0), x0),
        (0, row(0.0, 1), 0.0),
        (0, row(0.0, 2), 0.0),
        (1, row(1.0, 0), xf),
        (1, row(1.0, 1), 0.0),
        (1, row(1.0, 2), 0.0),
        (0, row(tau1, 0), xv),
        (1, row(tau1, 0), xv),
    ]
    for k, (seg, r, rhs) in enumerate(eqs):
        A[k, 6 * seg : 6 * seg + 6] = r
        b[k] = rhs
    for j, d in enumerate(range(1, 5)):
        A[8 + j, :6] = row(tau1, d)
        A[8 + j, 6:] = -row(tau1, d)
    return np.linalg.solve(A, b).reshape(2, 6, 3)


def _min_jerk(tau):
    """Minimum-jerk shape ``s(tau)`` and ``ds/dtau`` (Flash & Hogan 1985), tau clipped."""
    t = np.clip(tau, 0.0, 1.0)
    s = t**3 * (10 - 15 * t + 6 * t * t)
    ds = 30 * t * t * (1 - t) ** 2
    return s, ds


@dc.dataclass(frozen=True)
class ViaPointParams:
    fitts: FittsParams = FittsParams()
    aim_error: tuple[float, float] = (0.05, 0.025)  # sd, fraction of distance: along, across
    via_time: float = 0.5  # fraction of the primary's duration
    via_lift: tuple[float, float] = (0.02, 0.08)  # m, uniform
    via_side_sd: float = 0.02  # m
    correction_start: tuple[float, float] = (0.6, 0.8)  # fraction of the primary, uniform
    correction_duration: tuple[float, float] = (0.2, 0.3)  # s, uniform
    endpoint_sigma: float = 0.003  # m, final scatter about the aim (isotropic)


@dc.dataclass(frozen=True)
class ViaPointReach:
    start: np.ndarray
    endpoint: np.ndarray
    primary_end: np.ndarray
    coefficients: np.ndarray  # (2, 6, 3)
    primary_duration: float
    via_time: float
    correction_start: float  # s
    correction_duration: float  # s

    @property
    def duration(self) -> float:
        return max(self.primary_duration, self.correction_start + self.correction_duration)

    def reference(self, times) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(times, float).reshape(-1)
        D = self.primary_duration
        tau = np.clip(t / D, 0.0, 1.0)
        seg = (tau > self.via_time).astype(int)
        powers = tau[:, None] ** np.arange(6)
        dpowers = np.zeros_like(powers)
        dpowers[:, 1:] = np.arange(1, 6) * tau[:, None] ** np.arange(5)
        c = self.coefficients[seg]  # (n, 6, 3)
        x = np.einsum("ni,nia->na", powers, c)
        v = np.einsum("ni,nia->na", dpowers, c) / D
        v[(t < 0) | (t > D)] = 0.0
        # The correction: a minimum-jerk displacement from the primary's end to the endpoint.
        tc = (t - self.correction_start) / self.correction_duration
        s, ds = _min_jerk(tc)
        delta = self.endpoint - self.primary_end
        x = x + s[:, None] * delta
        inside = (tc >= 0) & (tc <= 1)
        v = v + np.where(inside, ds / self.correction_duration, 0.0)[:, None] * delta
        return x, v


def draw_via_point(rng, start, aim, p: ViaPointParams = ViaPointParams()) -> ViaPointReach:
    start, aim = np.asarray(start, float), np.asarray(aim, float)
    fwd, left = _frames(start, aim)
    distance = float(np.linalg.norm(aim - start))
    e = rng.standard_normal(2) * np.asarray(p.aim_error) * distance
    primary_end = aim + e[0] * fwd + e[1] * left
    endpoint = aim + rng.normal(0.0, p.endpoint_sigma, 3)
    mid = 0.5 * (start + primary_end)
    via = mid + np.array([0.0, 0.0, rng.uniform(*p.via_lift)]) + rng.normal(0, p.via_side_sd) * left
    duration = fitts_time(rng, distance, p.fitts)
    coefficients = via_point_coefficients(start, via, primary_end, p.via_time)
    c_start = rng.uniform(*p.correction_start) * duration
    c_duration = rng.uniform(*p.correction_duration)
    return ViaPointReach(
        start, endpoint, primary_end, coefficients, duration, p.via_time, c_start, c_duration
    )


# ---------------------------------------------------------------------------- second order


@dc.dataclass(frozen=True)
class SecondOrderParams:
    fitts: FittsParams = FittsParams()
    frequency: tuple[float, float] = (1.5, 2.5)  # Hz, uniform
    damping: tuple[float, float] = (0.6, 1.0)  # ratio, uniform
    noise: float = 0.10  # sd of the acceleration noise / |commanded acceleration|
    noise_time_constant: float = 0.04  # s
    lift: tuple[float, float] = (0.02, 0.08)  # m, uniform, of the equilibrium path
    settle: float = 0.005  # m: the reach ends once the hand stays this close to its rest
    tail: float = 1.0  # s simulated after the ramp
    dt: float = 0.001  # s


@dc.dataclass(frozen=True)
class SampledReach:
    """A reference sampled on a uniform time grid from the onset (interpolated linearly)."""

    times: np.ndarray  # (n,) s, from 0
    x: np.ndarray  # (n, 3)
    v: np.ndarray  # (n, 3)
    duration: float

    def reference(self, times) -> tuple[np.ndarray, np.ndarray]:
        t = np.clip(np.asarray(times, float).reshape(-1), self.times[0], self.times[-1])
        x = np.column_stack([np.interp(t, self.times, self.x[:, a]) for a in range(3)])
        v = np.column_stack([np.interp(t, self.times, self.v[:, a]) for a in range(3)])
        raw = np.asarray(times, float).reshape(-1)
        v[(raw < 0) | (raw > self.times[-1])] = 0.0
        return x, v


def draw_second_order(rng, start, aim, p: SecondOrderParams = SecondOrderParams()):
    start, aim = np.asarray(start, float), np.asarray(aim, float)
    distance = float(np.linalg.norm(aim - start))
    ramp = fitts_time(rng, distance, p.fitts)
    w = 2.0 * math.pi * rng.uniform(*p.frequency)
    zeta = rng.uniform(*p.damping)
    lift = rng.uniform(*p.lift)
    n = int(round((ramp + p.tail) / p.dt)) + 1
    times = np.arange(n) * p.dt
    s = np.clip(times / ramp, 0.0, 1.0)
    goal = start + s[:, None] * (aim - start)
    goal[:, 2] += lift * np.sin(math.pi * s)
    white = rng.standard_normal((n, 3))
    alpha = p.dt / p.noise_time_constant
    gain = math.sqrt((2.0 - alpha) / alpha)  # unit stationary sd of the low-passed noise
    x = np.empty((n, 3))
    v = np.empty((n, 3))
    x[0], v[0] = start, 0.0
    eps = np.zeros(3)
    for k in range(n - 1):
        u = w * w * (goal[k] - x[k]) - 2.0 * zeta * w * v[k]
        eps = (1.0 - alpha) * eps + alpha * gain * white[k]
        a = u + p.noise * np.linalg.norm(u) * eps
        v[k + 1] = v[k] + p.dt * a
        x[k + 1] = x[k] + p.dt * v[k + 1]
    far = np.flatnonzero(np.linalg.norm(x - x[-1], axis=1) > p.settle)
    end = times[far[-1] + 1] if len(far) and far[-1] + 1 < n else times[-1]
    return SampledReach(times, x, v, float(end))


def draw(family: str, rng, start, aim):
    """One seeded reference of ``family`` from ``start`` to the object at ``aim``."""
    if family == "person":
        return draw_reach(rng, start, aim)
    if family == "via_point":
        return draw_via_point(rng, start, aim)
    if family == "second_order":
        return draw_second_order(rng, start, aim)
    raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
