"""The gaze sensor as real trackers behave (plain core, seeded).

:class:`GazeTrackerCore` turns the person's true fixation (a point seen from the eye) into the
ray a tracker reports, one frame at a time; :class:`systems.perception_systems.GazeTracker`
samples it in the simulation and ``hrc evaluate-intent`` calls it on recorded reaches. Two kinds
(``kind``):

* ``eye``, a head-mounted eye tracker: indoors its accuracy is 0.8-1.4 degrees (MacInnes et al.
  2018), a bias fixed by the calibration for a recording (``calibration``, magnitude uniform,
  direction uniform), to which the tracker's slipping on the head adds a drift growing to 0.8-3.1
  degrees (Niehorster et al. 2020) over ``slippage_time`` s; a smaller bias per fixation
  (``fixation_bias``); blinks and lost pupils drop 5-10 % of the samples (``dropout_rate`` starts
  per frame, geometric lengths of mean ``dropout_mean_frames``; dropped frames are NaN rays).
* ``head``, head pose only (markers on the head, the paper's setup): the head points several
  degrees away from where the eyes look (Pelz, Hayhoe & Loeber 2001), a per-fixation offset of
  ``head_offset`` instead of the eye tracker's per-fixation bias; the same calibration, no
  slippage, dropouts as set.

On top of the bias, frame noise from a Student-t distribution with ``noise_dof`` degrees of
freedom (heavy tails: a bad frame now and then) of scale ``noise`` (0 dof: Gaussian, ``noise``
then the RMS angle). The biases are angles about two axes perpendicular to the true ray.
Every draw comes from ``numpy.random.default_rng([*seed, stream, k])``.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from systems.perception import _perpendicular_basis

KINDS = ("eye", "head")
_FRAME, _FIXATION, _RECORDING = 12, 13, 16  # rng streams


@dc.dataclass(frozen=True)
class TrackerParams:
    """The gaze sensor (angles in rad, times in s)."""

    kind: str = "eye"
    calibration: tuple[float, float] = (math.radians(0.8), math.radians(1.4))
    slippage: tuple[float, float] = (math.radians(0.8), math.radians(3.1))
    slippage_time: float = 60.0
    fixation_bias: tuple[float, float] = (0.0, math.radians(1.0))
    noise: float = math.radians(0.5)
    noise_dof: float = 3.0
    dropout_rate: float = 0.02
    dropout_mean_frames: float = 4.0
    head_offset: tuple[float, float] = (math.radians(3.0), math.radians(8.0))

    @classmethod
    def ideal(cls) -> TrackerParams:
        """A per-fixation bias of 2-3 degrees and 1 degree Gaussian frame noise, nothing else."""
        return cls(
            calibration=(0.0, 0.0), slippage=(0.0, 0.0), fixation_bias=(math.radians(2.0),
            math.radians(3.0)), noise=math.radians(1.0), noise_dof=0.0, dropout_rate=0.0,
        )  # fmt: skip


def _angle_pair(rng, magnitude_range) -> np.ndarray:
    """(2,) a small-angle vector: magnitude uniform in the range, direction uniform."""
    m = rng.uniform(*magnitude_range)
    phase = rng.uniform(0.0, 2.0 * math.pi)
    return np.array([m * math.cos(phase), m * math.sin(phase)])


class GazeTrackerCore:
    """One recording of the tracker: ``step(state, frame, t, eye, point, fixation_id)``; state =
    [frames of dropout still to come]. ``seed``: an int or a sequence of ints (a recording's
    key); ``t``: s since the recording started (the slippage grows with it)."""

    def __init__(self, seed=0, params: TrackerParams | None = None):
        self.params = p = params or TrackerParams()
        if p.kind not in KINDS:
            raise ValueError(f"tracker kind must be one of {KINDS}, got {p.kind!r}")
        self._seed = [int(s) for s in np.atleast_1d(seed)]
        rng = np.random.default_rng([*self._seed, _RECORDING])
        self.calibration = _angle_pair(rng, p.calibration)
        slip = _angle_pair(rng, p.slippage)
        self.slippage = slip if p.kind == "eye" else np.zeros(2)
        self._fixations: dict[int, np.ndarray] = {}

    def fixation_bias(self, fixation_id: int) -> np.ndarray:
        """(2,) the bias of one fixation (the head's offset for ``head``)."""
        fid = int(fixation_id)
        if fid not in self._fixations:
            p = self.params
            rng = np.random.default_rng([*self._seed, _FIXATION, fid])
            span = p.fixation_bias if p.kind == "eye" else p.head_offset
            self._fixations[fid] = _angle_pair(rng, span)
        return self._fixations[fid]

    def bias(self, t: float, fixation_id: int) -> np.ndarray:
        """(2,) the whole bias at ``t`` s into the recording."""
        p = self.params
        grown = min(max(t, 0.0) / p.slippage_time, 1.0) if p.slippage_time > 0 else 1.0
        return self.calibration + grown * self.slippage + self.fixation_bias(fixation_id)

    def step(self, state, frame: int, t: float, eye, point, fixation_id: int):
        """(new state, ray (6,): origin and unit direction, NaN during a dropout)."""
        p = self.params
        rng = np.random.default_rng([*self._seed, _FRAME, int(frame)])
        if p.noise_dof > 0:
            noise = rng.standard_t(p.noise_dof, size=2)
        else:
            noise = rng.standard_normal(2)
        starts = rng.random() < p.dropout_rate
        length = float(rng.geometric(1.0 / max(p.dropout_mean_frames, 1.0)))
        remaining = float(state[0])
        if starts:
            remaining = max(remaining, length)
        if remaining > 0:
            return np.array([remaining - 1.0]), np.full(6, np.nan)
        eye = np.asarray(eye, dtype=float).reshape(3)
        d = np.asarray(point, dtype=float).reshape(3) - eye
        d = (d / np.linalg.norm(d)).reshape(1, 3)
        e1, e2 = _perpendicular_basis(d)
        a = self.bias(t, fixation_id) + noise * (p.noise / math.sqrt(2.0))
        out = d[0] + math.tan(a[0]) * e1[0] + math.tan(a[1]) * e2[0]
        return np.array([0.0]), np.concatenate([eye, out / np.linalg.norm(out)])

    def rays(self, frames, times, eyes, points, fixation_ids) -> np.ndarray:
        """``(n, 6)`` rays of consecutive frames (a dropout carries over between them)."""
        state = np.zeros(1)
        out = np.empty((len(frames), 6))
        for i, (k, t, e, q, f) in enumerate(
            zip(frames, times, eyes, points, fixation_ids, strict=True)
        ):
            state, out[i] = self.step(state, int(k), float(t), e, q, int(f))
        return out
