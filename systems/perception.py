"""What the robot's sensors report about the person and the cubes (plain core, seeded).

Plain functions of a numpy Generator, vectorised over frames, so the same draws serve offline
evaluation and simulation (:mod:`systems.perception_systems` wraps them as LeafSystems). The
defaults are the scenario's (``perception`` section, ``diagrams/adapters.py``).

* **Mocap** (:func:`observe_hand`): the hand at 30 Hz with isotropic Gaussian noise (1 mm per
  axis) and dropouts: a dropout starts at a frame with probability ``dropout_rate`` and lasts a
  geometric number of frames (mean ``dropout_mean_frames``); dropped frames are NaN rows.
* **Gaze** (:func:`gaze_rays`): a ray from the eye towards the current fixation point, turned
  by a per-fixation bias (magnitude uniform in 2-3 degrees, direction uniform around the ray,
  drawn once per fixation) plus per-frame noise (Gaussian, 1 degree RMS). The
  fixation schedule comes from :func:`fixation_schedule`: gaze fixates grasp and target points,
  never the moving hand, and leaves the cube for the box as the grasp closes (the caller gives
  those instants).
* **Objects** (:func:`detect_objects`): cube centres with Gaussian noise of 2.5 mm per axis
  clipped to +-5 mm (the paper's "+-5 mm precision") and a detection confidence uniform in
  ``confidence_range``.

Units: metres, seconds, radians; world frame.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from systems.rates import OBSERVATION_RATE


@dc.dataclass(frozen=True)
class MocapParams:
    """Hand motion capture."""

    rate: float = OBSERVATION_RATE  # Hz
    noise: float = 0.001  # m, per-axis standard deviation
    dropout_rate: float = 0.02  # probability that a dropout starts at a frame
    dropout_mean_frames: float = 2.0  # mean dropout length, frames (geometric)


@dc.dataclass(frozen=True)
class GazeParams:
    """Eye tracker."""

    bias: tuple[float, float] = (math.radians(2.0), math.radians(3.0))  # per fixation, rad
    noise: float = math.radians(1.0)  # per frame, RMS angle, rad


@dc.dataclass(frozen=True)
class ObjectParams:
    """Object pose estimation."""

    noise: float = 0.0025  # m, per-axis standard deviation
    clip: float = 0.005  # m: the +-5 mm bound
    confidence_range: tuple[float, float] = (0.7, 1.0)


def observe_hand(rng, hand, params: MocapParams | None = None) -> np.ndarray:
    """Mocap frames ``(n, 3)`` of true hand positions ``(n, 3)``; NaN rows are dropouts."""
    p = params or MocapParams()
    rng = np.random.default_rng(rng)
    hand = np.asarray(hand, dtype=float).reshape(-1, 3)
    n = len(hand)
    obs = hand + rng.normal(0.0, p.noise, size=(n, 3))
    starts = rng.random(n) < p.dropout_rate
    lengths = rng.geometric(1.0 / max(p.dropout_mean_frames, 1.0), size=n)
    dropped = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(starts):
        dropped[i : i + lengths[i]] = True
    obs[dropped] = np.nan
    return obs


def _cross(a, b) -> tuple:
    """The cross product of 3-vectors ``a`` and ``b`` (floats or arrays of them), component by
    component: what ``np.cross`` computes, without its per-call cost."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _perpendicular_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(n, 3)`` perpendicular to unit rays ``d`` ``(n, 3)`` and to each other."""
    z_ref = np.abs(d[:, 2]) < 0.9  # the reference axis: z, or x for a steep ray
    ref = (np.where(z_ref, 0.0, 1.0), np.zeros(len(d)), np.where(z_ref, 1.0, 0.0))
    e1 = np.column_stack(_cross(d.T, ref))
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.column_stack(_cross(d.T, e1.T))


def fixation_schedule(times, fixations) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame fixation points ``(n, 3)`` and fixation numbers ``(n,)``.

    ``fixations``: rows ``(t_start, x, y, z)`` in increasing ``t_start``; a frame before the
    first fixation looks at the first point. The number changes at every new fixation, so each
    fixation draws its own bias in :func:`gaze_rays`.
    """
    f = np.asarray(fixations, dtype=float).reshape(-1, 4)
    if np.any(np.diff(f[:, 0]) < 0):
        raise ValueError("fixations must be in increasing start time")
    t = np.asarray(times, dtype=float).reshape(-1)
    idx = np.clip(np.searchsorted(f[:, 0], t, side="right") - 1, 0, len(f) - 1)
    return f[idx, 1:], idx


def gaze_rays(rng, eyes, points, fixation_ids, params: GazeParams | None = None) -> np.ndarray:
    """Gaze rays ``(n, 6)`` (origin, unit direction) from eyes ``(n, 3)`` to ``points`` ``(n, 3)``.

    Frames sharing a fixation id share one bias (drawn in the order the ids first appear).
    """
    p = params or GazeParams()
    rng = np.random.default_rng(rng)
    eyes = np.asarray(eyes, dtype=float).reshape(-1, 3)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    ids = np.asarray(fixation_ids).reshape(-1)
    n = len(eyes)
    d = points - eyes
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e1, e2 = _perpendicular_basis(d)
    unique, first = np.unique(ids, return_index=True)
    order = unique[np.argsort(first)]
    magnitude = rng.uniform(*p.bias, size=len(order))
    phase = rng.uniform(0.0, 2.0 * math.pi, size=len(order))
    lookup = {int(k): i for i, k in enumerate(order)}
    which = np.array([lookup[int(k)] for k in ids], dtype=int)
    bias = np.column_stack([magnitude * np.cos(phase), magnitude * np.sin(phase)])[which]
    noise = rng.normal(0.0, p.noise / math.sqrt(2.0), size=(n, 2))
    a = bias + noise  # small angles about e1, e2
    out = d + np.tan(a[:, :1]) * e1 + np.tan(a[:, 1:]) * e2
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return np.concatenate([eyes, out], axis=1)


def single_gaze_ray(rng, eye, point, params: GazeParams | None = None) -> tuple[float, ...]:
    """:func:`gaze_rays` for one frame (one fixation), as six floats (origin, unit direction):
    the same draws and the same arithmetic, done on floats, since numpy's cost per call is what
    a 3-vector pays; the tangents are numpy's, as there."""
    p = params or GazeParams()
    rng = np.random.default_rng(rng)
    ex, ey, ez = (float(v) for v in np.ravel(eye))
    px, py, pz = (float(v) for v in np.ravel(point))
    d = _unit(px - ex, py - ey, pz - ez)
    ref = (0.0, 0.0, 1.0) if abs(d[2]) < 0.9 else (1.0, 0.0, 0.0)
    e1 = _unit(*_cross(d, ref))
    e2 = _cross(d, e1)
    magnitude = rng.uniform(*p.bias, size=1)
    phase = rng.uniform(0.0, 2.0 * math.pi, size=1)
    bias = np.column_stack([magnitude * np.cos(phase), magnitude * np.sin(phase)])
    a = bias + rng.normal(0.0, p.noise / math.sqrt(2.0), size=(1, 2))
    t1, t2 = float(np.tan(a[:, :1])[0, 0]), float(np.tan(a[:, 1:])[0, 0])
    out = _unit(*(d[i] + t1 * e1[i] + t2 * e2[i] for i in range(3)))
    return ex, ey, ez, *out


def _unit(x: float, y: float, z: float) -> tuple[float, float, float]:
    """(x, y, z) over its length (the length as ``np.linalg.norm`` sums the squares)."""
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n


def detect_objects(rng, positions, params: ObjectParams | None = None):
    """(noisy positions ``(m, 3)``, confidences ``(m,)``) of true object centres ``(m, 3)``."""
    p = params or ObjectParams()
    rng = np.random.default_rng(rng)
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    noise = np.clip(rng.normal(0.0, p.noise, size=pos.shape), -p.clip, p.clip)
    confidence = rng.uniform(*p.confidence_range, size=len(pos))
    return pos + noise, confidence
