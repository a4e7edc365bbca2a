"""The reach-onset detector: the hand leaving rest, back-dated to the true start of motion.

One detector serves the intent estimator (time alignment of the observation with the cached
trajectories, which start at the onset) and the phase segmenter. It works on hand positions at
the observation rate (30 Hz by default), causally, one frame at a time; NaN frames (mocap dropouts) are
skipped.

* Rest: the hand's speed over the last two frames stays below ``rest_speed`` for
  ``rest_frames`` frames; the rest position (the anchor) is the mean of those frames.
* Detection: armed at rest, the hand is farther than ``detect_distance`` from the anchor and
  faster than ``detect_speed``. Detection lags the true start by 4-6 frames, so the onset is
  back-dated: the displacements of the last frames along the direction of motion (signed, so
  noise at rest averages out) are fitted by least squares with a minimum-jerk start
  ``d(t) = A s((t - t0) / D)`` over a lattice of t0 (0.05 frames) and D (0.4-1.4 s), A in
  closed form. On synthetic reaches (minimum-jerk and a skewed, earlier-peaking profile) the
  onset frame is within one frame of the truth on all noise-free reaches and on most with
  1 mm of mocap noise (tests/test_reach_onset.py).
* The onset frame is t0 rounded to the nearest frame (at most ``max_backdate_frames`` before
  detection, never after it); the start is the anchor.
* A recording that starts with the hand already moving (no rest before its first
  ``moving_start_frames`` valid frames, all faster than ``detect_speed`` and away from the
  first point by more than ``detect_distance``): the onset is the first valid frame and the
  start its point (the reach's earlier part is unseen; its later frames are read as a reach
  from there). Afterwards the detector waits for rest as usual.

State is a small float vector (:meth:`ReachOnsetDetector.initial_state`), so a LeafSystem can
keep it in its Context; :meth:`ReachOnsetDetector.step` is pure.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from systems.rates import OBSERVATION_RATE

WAITING, ARMED, MOVING = 0, 1, 2
_FIT_DURATIONS = np.linspace(0.4, 1.4, 11)  # s: the fit's movement durations
_HISTORY = 16  # valid frames kept for speed and the back-dating fit
# state layout
_MODE, _REST_COUNT, _ANCHOR, _LAST_REST = 0, 1, slice(2, 5), 5
_N_HIST = 6
_HIST_FRAMES = slice(7, 7 + _HISTORY)
_HIST_POINTS = slice(7 + _HISTORY, 7 + 4 * _HISTORY)
_SETTLED = 7 + 4 * _HISTORY  # 1 once the recording's start is decided (rest seen or moving)
STATE_SIZE = 8 + 4 * _HISTORY


@dc.dataclass(frozen=True)
class OnsetParams:
    """Thresholds of the detector (SI units)."""

    rate: float = OBSERVATION_RATE  # Hz, frames per second
    rest_speed: float = 0.09  # m/s: below it (over two frames) the hand is at rest
    rest_frames: int = 2  # frames at rest that arm the detector
    detect_distance: float = 0.015  # m from the rest position
    detect_speed: float = 0.10  # m/s
    max_backdate_frames: int = 12  # the onset lies at most this many frames before detection
    moving_start_frames: int = 3  # valid frames that tell a recording starting in motion


@dc.dataclass(frozen=True)
class Onset:
    """A detected reach onset."""

    frame: int  # the onset frame (sample 0 of the aligned reach)
    time_frames: float  # the fitted start of motion, in frames (fractional)
    detected_frame: int  # the frame at which it was detected
    start: np.ndarray  # (3,) the rest position the reach left


def minimum_jerk_shape(tau) -> np.ndarray:
    """The minimum-jerk displacement fraction ``10 tau^3 - 15 tau^4 + 6 tau^5``, clipped."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


class ReachOnsetDetector:
    """Causal onset detection with back-dating; state in a plain vector (see module doc)."""

    def __init__(self, params: OnsetParams | None = None):
        self.params = params or OnsetParams()

    @staticmethod
    def initial_state() -> np.ndarray:
        s = np.zeros(STATE_SIZE)
        s[_LAST_REST] = -1.0
        return s

    @staticmethod
    def mode(state: np.ndarray) -> int:
        return int(state[_MODE])

    @staticmethod
    def anchor(state: np.ndarray) -> np.ndarray:
        return state[_ANCHOR].copy()

    def step(self, state: np.ndarray, frame: int, point) -> tuple[np.ndarray, Onset | None]:
        """Feeds frame ``frame``'s hand position; returns the new state and an onset or None."""
        p = self.params
        point = np.asarray(point, dtype=float)
        s = state.copy()
        if not np.all(np.isfinite(point)):
            return s, None
        n = int(s[_N_HIST])
        frames = s[_HIST_FRAMES]
        points = s[_HIST_POINTS].reshape(_HISTORY, 3)
        # history, newest last
        if n == _HISTORY:
            frames[:-1], points[:-1] = frames[1:].copy(), points[1:].copy()
            n -= 1
        frames[n], points[n] = frame, point
        n += 1
        s[_N_HIST] = n
        s[_HIST_FRAMES], s[_HIST_POINTS] = frames, points.ravel()
        if n < 2:
            return s, None
        back = max(0, n - 3)  # two frames back when available
        dt = (frames[n - 1] - frames[back]) / p.rate
        speed = float(np.linalg.norm(points[n - 1] - points[back]) / dt) if dt > 0 else 0.0
        mode = int(s[_MODE])
        at_rest = speed < p.rest_speed
        if s[_SETTLED] == 0.0:
            if at_rest or s[_LAST_REST] >= 0:
                s[_SETTLED] = 1.0
            elif n >= p.moving_start_frames:
                # still moving since the first valid frame: the recording starts mid-reach
                s[_SETTLED] = 1.0
                gone = float(np.linalg.norm(points[n - 1] - points[0]))
                if speed > p.detect_speed and gone > p.detect_distance:
                    s[_MODE], s[_REST_COUNT] = MOVING, 0
                    first = float(frames[0])
                    return s, Onset(
                        frame=int(first),
                        time_frames=first,
                        detected_frame=int(frame),
                        start=points[0].copy(),
                    )
        if mode == ARMED:
            anchor = s[_ANCHOR]
            d = float(np.linalg.norm(point - anchor))
            if d > p.detect_distance and speed > p.detect_speed:
                onset = self._backdate(s, frames[:n], points[:n], anchor, frame)
                s[_MODE], s[_REST_COUNT] = MOVING, 0
                return s, onset
            if at_rest and d <= p.detect_distance:
                c = s[_REST_COUNT]
                s[_ANCHOR] = (anchor * c + point) / (c + 1)
                s[_REST_COUNT] = c + 1
                s[_LAST_REST] = frame
            elif at_rest:  # drifted away slowly: a new rest position
                s[_ANCHOR], s[_REST_COUNT], s[_LAST_REST] = point, 1, frame
            return s, None
        # WAITING or MOVING: look for rest
        if at_rest:
            c = s[_REST_COUNT]
            s[_ANCHOR] = point if c == 0 else (s[_ANCHOR] * c + point) / (c + 1)
            s[_REST_COUNT] = c + 1
            s[_LAST_REST] = frame
            if c + 1 >= p.rest_frames:
                s[_MODE] = ARMED
        else:
            s[_REST_COUNT] = 0
        return s, None

    def _backdate(self, s, frames, points, anchor, frame) -> Onset:
        t0 = self._fit(frames, points, anchor, frame)
        # The running rest mean may hold the first frames of motion: take the frames before
        # the fitted start instead, and fit once more.
        before = frames <= np.floor(t0) - 1
        if before.sum() >= 2:
            anchor = points[before].mean(axis=0)
            t0 = self._fit(frames, points, anchor, frame)
        return Onset(
            frame=int(np.floor(t0 + 0.5)),
            time_frames=t0,
            detected_frame=int(frame),
            start=np.asarray(anchor, dtype=float).copy(),
        )

    def _fit(self, frames, points, anchor, frame) -> float:
        p = self.params
        direction = points[-1] - anchor
        direction /= np.linalg.norm(direction)
        d = (points - anchor) @ direction  # signed: zero-mean noise at rest
        t = frames.astype(float)
        cand = np.arange(frame - p.max_backdate_frames, frame + 0.025, 0.05)
        best, t0 = np.inf, float(frame)
        for duration in _FIT_DURATIONS * p.rate:
            b = minimum_jerk_shape((t[None, :] - cand[:, None]) / duration)
            bb = np.einsum("ij,ij->i", b, b)
            a = np.maximum((b @ d) / np.where(bb > 0, bb, 1.0), 0.0)
            residual = np.sum((d[None, :] - a[:, None] * b) ** 2, axis=1)
            i = int(np.argmin(residual))
            if residual[i] < best:
                best, t0 = float(residual[i]), float(cand[i])
        return t0

    def run(self, points, start_frame: int = 0) -> list[Onset]:
        """Convenience: every onset in a ``(T, 3)`` sequence of frames."""
        state, found = self.initial_state(), []
        for i, point in enumerate(np.asarray(points, dtype=float)):
            state, onset = self.step(state, start_frame + i, point)
            if onset is not None:
                found.append(onset)
        return found
