"""The nuisance parameters of a reach and their priors: how people's reaches differ in shape and timing.

The estimator's generator (:mod:`systems.human_arm_generator`) follows a reference
``x_des(t)`` from the start to the target; the nuisances set its shape and timing. Each is a
plain number per reach, drawn independently from the priors of :class:`NuisancePriors`:

* ``peak_fraction``: where the hand's speed peaks, as a fraction of the movement time,
  uniform in 30-55 % (reach-to-grasp: early peaks with a long deceleration, later ones when the
  object must be grasped precisely; Jeannerod 1984; Marteniuk et al. 1987). The reference's
  timing is the time-warped minimum jerk ``s = MJ(tau^gamma)``; :func:`gamma_for_peak` gives the
  ``gamma`` whose speed peaks there.
* ``lift``: the hand's rise above the straight line at mid-path, uniform in 0-12 cm.
* ``bow``: a lateral bow of the horizontal path, + to the left of the direction of motion,
  uniform in -4..4 cm (reaches are slightly curved; Atkeson & Hollerbach 1985).
* ``correction``: the primary submovement ends this far beyond (+) or short of (-) the
  target along the direction of motion and a corrective submovement, from
  :data:`CORRECTION_ONSET` of the movement time on, brings the hand to the target, uniform in
  -3..3 cm (the stochastic optimised-submovement model, Meyer et al. 1988).
* ``duration`` given the distance ``d``: Fitts' law (Fitts 1954)
  ``MT = a + b log2(2 d / W)`` (``W`` the target's width, an object of
  :data:`FITTS_WIDTH`) times a log-normal scatter ``exp(sigma z)``, ``z ~ N(0, 1)`` (people of
  one task differ by about a quarter in speed), clipped to 0.4-2 s.

A reach is thus ``(start, target, duration, peak_fraction, lift, bow, correction)``; the
surrogate takes all of them as inputs (:data:`SHAPE_NAMES` after the duration). Units: m, s.
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numpy as np

#: The shape nuisances in the surrogate's input order (after start, target and duration).
SHAPE_NAMES = ("peak_fraction", "lift", "bow", "correction")
#: The corrective submovement starts at this fraction of the movement time.
CORRECTION_ONSET = 0.7
#: Width of the grasped object in Fitts' index of difficulty, m (a 5 cm cube).
FITTS_WIDTH = 0.05


@dc.dataclass(frozen=True)
class NuisancePriors:
    """Independent priors of a reach's nuisances (uniform ranges; duration by Fitts' law)."""

    peak_fraction: tuple[float, float] = (0.30, 0.55)
    lift: tuple[float, float] = (0.0, 0.12)  # m
    bow: tuple[float, float] = (-0.04, 0.04)  # m, + to the left of the motion
    correction: tuple[float, float] = (-0.03, 0.03)  # m, + an overshoot of the primary
    fitts_a: float = 0.25  # s, the intercept
    fitts_b: float = 0.15  # s per bit of 2 d / W
    duration_sigma: float = 0.30  # log-normal scatter of the duration
    duration_range: tuple[float, float] = (0.4, 2.0)  # s

    def ranges(self) -> dict[str, tuple[float, float]]:
        """Each nuisance's range, duration first (the card records them)."""
        return {
            "duration": self.duration_range,
            **{name: getattr(self, name) for name in SHAPE_NAMES},
        }


DEFAULT_PRIORS = NuisancePriors()


def fitts_duration(distance, priors: NuisancePriors = DEFAULT_PRIORS, z=0.0) -> np.ndarray:
    """Movement time for ``distance`` (m) and standard-normal scatter ``z``, clipped, s."""
    d = np.maximum(np.asarray(distance, dtype=float), FITTS_WIDTH / 2)  # ID >= 0 bits
    mt = priors.fitts_a + priors.fitts_b * np.log2(2.0 * d / FITTS_WIDTH)
    lo, hi = priors.duration_range
    return np.clip(mt * np.exp(priors.duration_sigma * np.asarray(z, dtype=float)), lo, hi)


def draw_shapes(rng: np.random.Generator, n: int, priors: NuisancePriors = DEFAULT_PRIORS):
    """``(n, 4)`` shape nuisances (:data:`SHAPE_NAMES` order) drawn from the priors."""
    cols = [rng.uniform(*getattr(priors, name), size=n) for name in SHAPE_NAMES]
    return np.stack(cols, axis=1)


def draw(rng: np.random.Generator, distances, priors: NuisancePriors = DEFAULT_PRIORS):
    """(durations (n,), shapes (n, 4)) for reaches of the given start-target ``distances``."""
    distances = np.asarray(distances, dtype=float).reshape(-1)
    z = rng.standard_normal(len(distances))
    return fitts_duration(distances, priors, z), draw_shapes(rng, len(distances), priors)


def _speed_peak(gamma: float) -> float:
    """Where the speed of ``MJ(tau^gamma)`` peaks, as a fraction of the movement (fine lattice)."""
    tau = np.linspace(1e-4, 1.0 - 1e-4, 20001)
    u = tau**gamma
    speed = u**2 * (1.0 - u) ** 2 * gamma * tau ** (gamma - 1.0)
    return float(tau[np.argmax(speed)])


@functools.cache
def _peak_table() -> tuple[np.ndarray, np.ndarray]:
    gammas = np.linspace(0.4, 2.0, 161)
    return gammas, np.array([_speed_peak(g) for g in gammas])


def gamma_for_peak(peak_fraction) -> np.ndarray:
    """The time warp ``gamma`` whose ``MJ(tau^gamma)`` speed peaks at ``peak_fraction``.

    The peak moves monotonically later with gamma (gamma 1: 50 %, 0.8: 39 %); interpolated on a
    table over gamma 0.4-2 (peaks about 18-73 %), clipped to it.
    """
    gammas, peaks = _peak_table()
    return np.interp(np.asarray(peak_fraction, dtype=float), peaks, gammas)
