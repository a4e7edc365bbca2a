"""The human's phase from observed hand positions: idle, reach, grasp, transport, release, retreat.

Causal, one 30 Hz mocap frame at a time (NaN frames, dropouts, are skipped), as the paper
segments the observed hand by speed and position:

* **Movement starts** (idle -> reach, grasp -> transport, release -> retreat) are the onsets of
  :class:`~systems.reach_onset.ReachOnsetDetector`, back-dated to the fitted start of motion
  (but not before the start of the phase they end).
  Leaving a grasp is a transport (a carry first rises, so its early direction says little); a
  "transport" that comes to rest at home instead of the box was a given-up grasp and ends idle.
* **Movement ends** come from speed and position: the hand slower than ``slow_speed`` (over the
  last ``speed_frames`` valid frames) and low, within ``grasp_height_tol`` of the grasp height,
  ends a reach (grasp) away from home; slow within ``release_radius`` of the box's release point ends a
  transport (release); slow within ``home_radius`` of home ends a retreat (idle). The start of
  the new phase is the detection time less ``end_lead`` (the speed window's lag), at most as far
  back as the last frame the hand was still fast.

The state is one float vector (:meth:`PhaseSegmenterCore.initial_state`; the onset detector's
state is its tail), so :class:`PhaseSegmenter` keeps it in its Context.
"""

from __future__ import annotations

import bisect
import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.packing_task import GRASP, IDLE, PHASE_NAMES, REACH, RELEASE, RETREAT, TRANSPORT
from systems.rates import OBSERVATION_RATE
from systems.reach_onset import STATE_SIZE as ONSET_STATE_SIZE
from systems.reach_onset import OnsetParams, ReachOnsetDetector

_K = 6  # valid frames kept for the speed
# state layout
_PHASE, _START, _FRAME, _N, _FAST = 0, 1, 2, 3, 4
_HF = slice(5, 5 + _K)
_HP = slice(5 + _K, 5 + 4 * _K)
_ONSET = 5 + 4 * _K
STATE_SIZE = _ONSET + ONSET_STATE_SIZE


@dc.dataclass(frozen=True)
class SegmenterParams:
    """Thresholds of the segmenter (SI units)."""

    rate: float = OBSERVATION_RATE  # Hz
    speed_frames: int = 4  # the speed is taken over this many frames back
    slow_speed: float = 0.06  # m/s: below it a movement has ended
    grasp_height_tol: float = 0.05  # m above the grasp height
    # m from the release point: the person lets go in any of the box's slots, up to about 14 cm
    # from its centre
    release_radius: float = 0.17
    home_radius: float = 0.10  # m from home
    end_lead: float = 0.0  # s subtracted from the end detection time


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """|a - b| of two 3-vectors: np.linalg.norm's arithmetic (the same dot product), without
    its per-call overhead."""
    d = a - b
    return math.sqrt(d.dot(d))


class PhaseSegmenterCore:
    """Pure step function over a float state vector (see module doc)."""

    def __init__(
        self,
        home,
        release_point,
        grasp_height: float,
        params: SegmenterParams | None = None,
        onset: OnsetParams | None = None,
    ):
        self.home = np.asarray(home, dtype=float).reshape(3)
        self.release_point = np.asarray(release_point, dtype=float).reshape(3)
        self.grasp_height = float(grasp_height)
        self.params = params or SegmenterParams()
        self.detector = ReachOnsetDetector(onset or OnsetParams(rate=self.params.rate))

    def initial_state(self, phase: int = IDLE, phase_start: float = 0.0) -> np.ndarray:
        s = np.zeros(STATE_SIZE)
        s[_PHASE], s[_START], s[_FAST] = phase, phase_start, -1.0
        s[_ONSET:] = self.detector.initial_state()
        return s

    @staticmethod
    def phase(state) -> int:
        return int(state[_PHASE])

    @staticmethod
    def phase_start(state) -> float:
        return float(state[_START])

    def step(self, state, point) -> np.ndarray:
        """Feeds the next frame's hand position (NaN: dropout); returns the new state."""
        p = self.params
        s = np.array(state, dtype=float)
        frame = int(s[_FRAME])
        s[_FRAME] = frame + 1
        point = np.asarray(point, dtype=float).reshape(3)
        onset_state, onset = self.detector.step(s[_ONSET:], frame, point)
        s[_ONSET:] = onset_state
        if not all(map(math.isfinite, point.tolist())):
            return s
        n = int(s[_N])
        frames, points = s[_HF], s[_HP].reshape(_K, 3)  # views: the history is updated in s
        if n == _K:
            frames[:-1], points[:-1] = frames[1:].copy(), points[1:].copy()
            n -= 1
        frames[n], points[n] = frame, point
        n += 1
        s[_N] = n
        phase = int(s[_PHASE])
        if onset is not None and phase in (IDLE, GRASP, RELEASE):
            if phase == GRASP:  # a grasp is followed by its transport (see the end rules)
                nxt = TRANSPORT
            else:
                nxt = REACH if phase == IDLE else RETREAT
            # Back-dated, but never into the phase it ends (a carry's settling tail can pull
            # the fitted start of the next movement before the hand stopped).
            s[_PHASE], s[_START] = nxt, max(onset.time_frames / p.rate, s[_START])
            return s
        if n < 2:
            return s
        back = min(bisect.bisect_left(frames[:n].tolist(), frame - p.speed_frames), n - 2)
        dt = (frame - frames[back]) / p.rate
        if _distance(point, points[back]) >= p.slow_speed * dt:
            s[_FAST] = frame
            return s
        # Slow: the end rule of the current phase only (the others' distances are unused).
        nxt = None
        if phase == REACH:
            away = _distance(point, self.home) >= p.home_radius
            if away and point[2] < self.grasp_height + p.grasp_height_tol:
                nxt = GRASP
        elif phase == TRANSPORT:
            if _distance(point, self.release_point) < p.release_radius:
                nxt = RELEASE
            elif _distance(point, self.home) < p.home_radius:
                nxt = IDLE  # it came home without letting go: a given-up grasp
        elif phase == RETREAT:
            if _distance(point, self.home) < p.home_radius:
                nxt = IDLE
        if nxt is not None:
            s[_PHASE], s[_START] = nxt, max(frame / p.rate - p.end_lead, s[_FAST] / p.rate)
        return s

    def run(self, points, state=None) -> tuple[np.ndarray, np.ndarray]:
        """(phase per frame, phase start per frame) of a ``(T, 3)`` sequence of frames."""
        s = self.initial_state() if state is None else state
        phases, starts = [], []
        for point in np.asarray(points, dtype=float):
            s = self.step(s, point)
            phases.append(self.phase(s))
            starts.append(self.phase_start(s))
        return np.array(phases, dtype=int), np.array(starts)


class PhaseSegmenter(LeafSystem):
    """The segmenter at the mocap rate: input ``hand_position`` (3, NaN for a dropout); outputs
    ``phase`` (1, the codes of :mod:`systems.packing_task`), ``phase_start`` (1, s) and
    ``reach_gate`` (1: 1 while idle or reaching, the estimator's gate; 0 otherwise).

    Frame ``k`` is the sample at ``t = k / rate``; phase starts are in simulated seconds."""

    def __init__(self, core: PhaseSegmenterCore):
        super().__init__()
        self._core = core
        period = 1.0 / core.params.rate
        self._state = self.DeclareDiscreteState(core.initial_state())
        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "phase", 1, self._calc_phase, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "phase_start", 1, self._calc_start, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "reach_gate", 1, self._calc_gate, prerequisites_of_calc={self.xd_ticket()}
        )

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value()
        point = self._hand.Eval(context)
        discrete_state.get_mutable_vector(self._state).set_value(self._core.step(s, point))

    def _calc_phase(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state).GetAtIndex(_PHASE))

    def _calc_gate(self, context, output: BasicVector):
        phase = int(context.get_discrete_state(self._state).GetAtIndex(_PHASE))
        output.SetAtIndex(0, 1.0 if phase in (IDLE, REACH) else 0.0)

    def _calc_start(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state).GetAtIndex(_START))


def transitions(intervals) -> list[tuple[int, float]]:
    """(phase entered, time) of every change in a phase record, ``[[phase, start, end], ...]``
    (phase codes or :data:`~systems.packing_task.PHASE_NAMES`), in time order."""
    out, last = [], None
    for row in sorted(intervals, key=lambda r: r[1]):
        phase = row[0] if not isinstance(row[0], str) else PHASE_NAMES.index(row[0])
        if phase != last and last is not None:
            out.append((int(phase), float(row[1])))
        last = phase
    return out


def transition_errors(truth, estimate) -> np.ndarray:
    """For every ground-truth transition, the time to the nearest estimated transition into
    the same phase, s (inf when the segmenter never entered that phase)."""
    est = transitions(estimate)
    errors = []
    for phase, t in transitions(truth):
        times = [s for p, s in est if p == phase]
        errors.append(min((abs(s - t) for s in times), default=np.inf))
    return np.asarray(errors)
