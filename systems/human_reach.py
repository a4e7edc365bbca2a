"""The simulated person's hand reference for one reach (plain core), independent of the generator.

The estimator's generator follows its own reference (by default a time-warped minimum jerk with a
fixed 6 cm lift, :mod:`systems.human_arm_generator`); the simulated person does not. Its reference
is a different, human-like motion family:

* **Timing**: the distance travelled along the path is ``L I_tau(a, b)`` (``L`` the path's
  length, ``tau = t / D``, ``I`` the regularised incomplete Beta function), so the hand's speed
  is the Beta(a, b) density: an asymmetric bell with ``a = 3`` (speed and acceleration start
  from zero) and ``b`` drawn so its peak ``(a - 1) / (a + b - 2)`` falls at 35-45 % of the
  movement; the long tail of the deceleration is the slow final approach (at 75 % of the
  movement the speed is about a fifth of its peak, Jeannerod 1984).
* **Path**: the straight line from the start to the endpoint plus a lift in the vertical plane,
  ``lift * c u^2 (1 - u)^3`` (``c`` makes its peak, 40 % of the way, equal to ``lift``; the
  hand leaves and meets the object without a vertical kick), and a lateral bow
  ``bow * 4 u (1 - u)`` to the left of the direction of motion (negative: to the right)
  (Atkeson & Hollerbach 1985). The lift is 3-10 cm, at most half the reach's horizontal
  distance (a short reach down to a cube does not climb over it). A movement into or out of the
  box adds a ``hump``, ``hump (1 - (2u - 1)^4)``, and eases the horizontal motion in and out
  (smoothstep in ``u``): the hand rises first, crosses at height and is over its place before
  it goes down, so a held cube clears the box's rim and is lowered into (or lifted out of) the
  box instead of crossing its wall.
* **Duration**: ``D = (d0 + k |target - start|) * exp(N(0, cv^2))`` clipped to 0.6-1.1 s, so
  it grows with the distance (0.62 s for 10 cm, about 1.0 s for 43 cm).
* **Variability**: every trial draws its own peak time, lift, bow, duration and an endpoint
  scattered anisotropically around the aimed point: sigma 6 mm along the horizontal direction
  of motion, 3 mm across it, 2 mm vertically (up to 2x along the movement, van Beers et al.
  2004).

Points are in any frame whose z axis is vertical (world or the person's base). The reference
holds the start before ``t = 0`` and the endpoint after ``t = D``; its velocity is analytic.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math

import numpy as np

_SHAPE_A = 3.0
_TABLE_POINTS = 2001
_LIFT_GAIN = 1.0 / (0.4**2 * 0.6**3)  # u^2 (1 - u)^3 peaks at u = 0.4 with this value


@dc.dataclass(frozen=True)
class HumanReachParams:
    """Ranges of the person's trial-to-trial variability (SI units)."""

    peak_fraction: tuple[float, float] = (0.35, 0.45)  # speed peak, fraction of D (uniform)
    duration_offset: float = 0.50  # s: d0
    duration_per_metre: float = 1.2  # s/m: k
    duration_cv: float = 0.08  # log-normal spread of the duration
    duration_range: tuple[float, float] = (0.6, 1.1)  # s
    lift: tuple[float, float] = (0.03, 0.10)  # m, uniform
    bow_mean: float = 0.01  # m, to the left of the motion
    bow_sd: float = 0.01  # m
    endpoint_sigma: tuple[float, float, float] = (0.006, 0.003, 0.002)  # m: along, across, up

    def scaled(self, factor: float) -> HumanReachParams:
        """The same family with every duration ``factor`` times as long (a slower person)."""
        lo, hi = self.duration_range
        return dc.replace(
            self,
            duration_offset=self.duration_offset * factor,
            duration_per_metre=self.duration_per_metre * factor,
            duration_range=(lo * factor, hi * factor),
        )


def _beta_table(b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tau, u, du/dtau) of the Beta(3, b) timing law on a fine lattice."""
    tau = np.linspace(0.0, 1.0, _TABLE_POINTS)
    density = tau ** (_SHAPE_A - 1.0) * (1.0 - tau) ** (b - 1.0)
    area = np.concatenate([[0.0], np.cumsum((density[1:] + density[:-1]) / 2 * np.diff(tau))])
    return tau, area / area[-1], density / area[-1]


@dc.dataclass(frozen=True)
class HumanReach:
    """One reach of the simulated person (immutable)."""

    start: np.ndarray  # (3,) m
    aim: np.ndarray  # (3,) the point aimed at (the cube), m
    endpoint: np.ndarray  # (3,) where this trial ends (aim + scatter), m
    duration: float  # s
    peak_fraction: float  # the speed peak, fraction of the duration
    lift: float  # m
    bow: float  # m, + to the left of the motion
    hump: float = 0.0  # m: the rim-clearing hump of moves into or out of the box

    @property
    def shape_b(self) -> float:
        """The Beta law's b for the peak: (a - 1) / (a + b - 2) = peak_fraction."""
        return (_SHAPE_A - 1.0) / self.peak_fraction - _SHAPE_A + 2.0

    def _frames(self):
        delta = self.endpoint - self.start
        horizontal = np.array([delta[0], delta[1], 0.0])
        h = np.linalg.norm(horizontal)
        fwd = horizontal / h if h > 1e-9 else np.array([1.0, 0.0, 0.0])
        left = np.array([-fwd[1], fwd[0], 0.0])
        return delta, left

    def path(self, u) -> tuple[np.ndarray, np.ndarray]:
        """Points ``P(u)`` and tangents ``dP/du`` ``(n, 3)`` of the path, ``u`` in [0, 1]."""
        u = np.clip(np.asarray(u, dtype=float).reshape(-1), 0.0, 1.0)[:, None]
        delta, left = self._frames()
        up = np.array([0.0, 0.0, 1.0])
        lift = self.lift * _LIFT_GAIN * u**2 * (1.0 - u) ** 3
        dlift = self.lift * _LIFT_GAIN * u * (1.0 - u) ** 2 * (2.0 - 5.0 * u)
        bow, dbow = self.bow * 4.0 * u * (1.0 - u), self.bow * 4.0 * (1.0 - 2.0 * u)
        if self.hump == 0.0:
            return (
                self.start + u * delta + lift * up + bow * left,
                delta + dlift * up + dbow * left,
            )
        w = 2.0 * u - 1.0
        lift = lift + self.hump * (1.0 - w**4)
        dlift = dlift - self.hump * 8.0 * w**3
        # Over the box the horizontal motion eases in and out (smoothstep), so the hand rises
        # before it moves across and is over its place before it goes down.
        horizontal = delta * np.array([1.0, 1.0, 0.0])
        vertical = delta - horizontal
        s, ds = u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)
        return (
            self.start + s * horizontal + u * vertical + lift * up + bow * left,
            ds * horizontal + vertical + dlift * up + dbow * left,
        )

    @functools.cached_property
    def _tables(self):
        """The timing law's and the path's lookup tables, built once per reach."""
        return _beta_table(self.shape_b), self._arc_table()

    def _arc_table(self):
        u = np.linspace(0.0, 1.0, _TABLE_POINTS)
        _, tangent = self.path(u)
        speed = np.linalg.norm(tangent, axis=1)
        arc = np.concatenate([[0.0], np.cumsum((speed[1:] + speed[:-1]) / 2 * np.diff(u))])
        return u, arc

    def reference(self, times) -> tuple[np.ndarray, np.ndarray]:
        """Hand reference positions and velocities ``(n, 3)`` at ``times`` (s from onset).

        The distance travelled along the path is ``L I_tau(a, b)`` (``L`` the path's length),
        so the hand's speed is exactly ``L Beta(tau; a, b) / D``.
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        tau = np.clip(t / self.duration, 0.0, 1.0)
        (table_tau, table_s, table_ds), (table_u, arc) = self._tables
        length = arc[-1]
        s = np.interp(tau, table_tau, table_s) * length
        speed = np.interp(tau, table_tau, table_ds) * length / self.duration
        speed = np.where((t < 0) | (t > self.duration), 0.0, speed)
        u = np.interp(s, arc, table_u)
        x, tangent = self.path(u)
        norm = np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
        return x, tangent / norm * speed[:, None]

    @functools.cached_property
    def _constants(self):
        """start, delta (start to endpoint) and the horizontal unit ``left`` as Python floats,
        for :meth:`reference_at`."""
        delta, left = self._frames()
        return tuple(self.start.tolist()), tuple(delta.tolist()), (float(left[0]), float(left[1]))

    def reference_at(self, t: float) -> tuple[list[float], list[float]]:
        """The reference position and velocity at one time ``t`` (s from onset), as lists.

        :meth:`reference` and :meth:`path` written out on Python floats for one time (equal
        to them to rounding): a few microseconds instead of tens for numpy on one-row arrays.
        """
        t = float(t)
        duration = self.duration
        tau = min(max(t / duration, 0.0), 1.0)
        (table_tau, table_s, table_ds), (table_u, arc) = self._tables
        length = float(arc[-1])
        s = float(np.interp(tau, table_tau, table_s)) * length
        speed = float(np.interp(tau, table_tau, table_ds)) * length / duration
        if t < 0 or t > duration:
            speed = 0.0
        u = min(max(float(np.interp(s, arc, table_u)), 0.0), 1.0)
        # The path at u and its tangent: the lift acts on z, the bow along ``left`` (horizontal).
        (sx, sy, sz), (dx, dy, dz), (lx, ly) = self._constants
        lift = self.lift * _LIFT_GAIN * (u * u) * (1.0 - u) ** 3
        dlift = self.lift * _LIFT_GAIN * u * ((1.0 - u) * (1.0 - u)) * (2.0 - 5.0 * u)
        bow, dbow = self.bow * 4.0 * u * (1.0 - u), self.bow * 4.0 * (1.0 - 2.0 * u)
        if self.hump == 0.0:
            x = [sx + u * dx + bow * lx, sy + u * dy + bow * ly, sz + u * dz + lift]
            tx, ty, tz = dx + dbow * lx, dy + dbow * ly, dz + dlift
        else:
            # The hump on z; the horizontal motion eased in and out (smoothstep).
            w = 2.0 * u - 1.0
            lift = lift + self.hump * (1.0 - w**4)
            dlift = dlift - self.hump * 8.0 * w**3
            ease, dease = u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)
            x = [sx + ease * dx + bow * lx, sy + ease * dy + bow * ly, sz + u * dz + lift]
            tx, ty, tz = dease * dx + dbow * lx, dease * dy + dbow * ly, dz + dlift
        norm = max(math.sqrt(tx * tx + ty * ty + tz * tz), 1e-12)
        return x, [tx / norm * speed, ty / norm * speed, tz / norm * speed]


def reach_duration(distance: float, params: HumanReachParams, noise: float = 0.0) -> float:
    """``(d0 + k distance) exp(noise)``, clipped to the duration range (s)."""
    lo, hi = params.duration_range
    d = (params.duration_offset + params.duration_per_metre * distance) * math.exp(noise)
    return float(min(max(d, lo), hi))


def draw_reach(
    rng, start, aim, params: HumanReachParams | None = None, hump: float = 0.0
) -> HumanReach:
    """One seeded trial from ``start`` to the object at ``aim`` (both (3,), z vertical);
    ``hump`` (m, not drawn) for a move into or out of the box."""
    p = params or HumanReachParams()
    rng = np.random.default_rng(rng)
    start, aim = np.asarray(start, dtype=float).copy(), np.asarray(aim, dtype=float).copy()
    delta = aim - start
    horizontal = np.array([delta[0], delta[1], 0.0])
    h = np.linalg.norm(horizontal)
    fwd = horizontal / h if h > 1e-9 else np.array([1.0, 0.0, 0.0])
    left = np.array([-fwd[1], fwd[0], 0.0])
    sa, sc, sz = p.endpoint_sigma
    e = rng.standard_normal(3)
    endpoint = aim + e[0] * sa * fwd + e[1] * sc * left + np.array([0.0, 0.0, e[2] * sz])
    peak = float(rng.uniform(*p.peak_fraction))
    duration = reach_duration(
        float(np.linalg.norm(delta)), p, float(rng.normal(0.0, p.duration_cv))
    )
    lift = float(min(rng.uniform(*p.lift), 0.5 * h))
    bow = float(rng.normal(p.bow_mean, p.bow_sd))
    for a in (start, aim, endpoint):
        a.setflags(write=False)
    return HumanReach(start, aim, endpoint, duration, peak, lift, bow, float(hump))
