"""Tracking one reach at a time: onset, first inference, replay, running sums, posterior.

The one loop behind the intent estimator (:class:`systems.abc_intent_estimator.AbcIntentEstimator`),
``hrc predict`` and ``hrc evaluate-intent``. Each hand frame (at the observation rate; NaN: a
dropout) goes to the onset detector (:mod:`systems.reach_onset`), which follows the hand whatever
the gate, so it knows the rest before a reach. At an onset, while the gate is open and no reach
is in progress, the grid ABC (:class:`systems.grid_abc.GridAbc`) runs its first inference from
the detected start and the frames since the back-dated onset are replayed from a short buffer;
during a reach each frame goes into the running sums. When the gate closes the reach ends.

:class:`ReachTracker` is pure: :meth:`ReachTracker.step` returns a new :class:`TrackerState`
and never changes the one it is given, so a LeafSystem keeps the state in its Context (one
abstract-state value whose copy is free) and two Contexts, or a re-initialised one, give the
same run. A start the surrogate does not cover ends the step in :class:`StartNotCovered`, which
carries the onset (its frame, time and start), so a caller can name the reach.
"""

from __future__ import annotations

import numpy as np

from systems.grid_abc import GridAbc, TrajectoryCache
from systems.posterior import Posterior
from systems.reach_onset import Onset, OnsetParams, ReachOnsetDetector
from systems.surrogate_card import SurrogateCoverageError

REPLAY_FRAMES = 16  # recent frames kept for the replay (more than any back-dating)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class StartNotCovered(SurrogateCoverageError):
    """A detected onset whose start the surrogate's card does not cover; ``onset``: that onset."""

    def __init__(self, message: str, onset: Onset):
        super().__init__(message)
        self.onset = onset


class TrackerState:
    """One tracker's state after some frames (never changed: copying returns the same object;
    its detector and replay arrays are read-only, the window and sums are left writeable for the
    compiled kernels but are never written).

    ``frame``: frames fed so far (the next frame's index); ``detector``: the onset detector's
    state vector; ``replay``: ``(REPLAY_FRAMES, 4)`` rows (frame, x, y, z) of the latest frames
    (frame NaN: empty), row ``frame % REPLAY_FRAMES``; while ``reaching``: the onset's frame and
    time (s, the fitted start of motion), the reach's trajectory cache, window vector and running
    sums (:meth:`GridAbc.step`); otherwise ``onset_frame`` and ``onset_time`` are -1 and the rest
    None.
    """

    __slots__ = (
        "frame",
        "detector",
        "replay",
        "reaching",
        "onset_frame",
        "onset_time",
        "cache",
        "window",
        "sums",
    )

    def __init__(
        self,
        frame: int,
        detector: np.ndarray,
        replay: np.ndarray,
        reaching: bool = False,
        onset_frame: int = -1,
        onset_time: float = -1.0,
        cache: TrajectoryCache | None = None,
        window: np.ndarray | None = None,
        sums: np.ndarray | None = None,
    ):
        self.frame = frame
        self.detector = detector
        self.replay = replay
        self.reaching = reaching
        self.onset_frame = onset_frame
        self.onset_time = onset_time
        self.cache = cache
        self.window = window
        self.sums = sums

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


class ReachTracker:
    """The per-frame loop over a :class:`GridAbc` and a :class:`ReachOnsetDetector` (plain).

    ``onset``: the detector's thresholds; its ``rate`` is the frame rate (Hz).
    """

    def __init__(self, abc: GridAbc, onset: OnsetParams):
        if onset.max_backdate_frames >= REPLAY_FRAMES:
            raise ValueError(
                f"max_backdate_frames must be below {REPLAY_FRAMES}, got {onset.max_backdate_frames}"
            )
        self.abc = abc
        self.detector = ReachOnsetDetector(onset)
        self.rate = float(onset.rate)

    def initial_state(self) -> TrackerState:
        """Before any frame: no reach, the detector waiting for rest."""
        replay = np.full((REPLAY_FRAMES, 4), np.nan)
        return TrackerState(0, _frozen(self.detector.initial_state()), _frozen(replay))

    def step(self, state: TrackerState, point, gate: bool = True) -> TrackerState:
        """The state after one more frame: the hand ``point`` (3, world; NaN: a dropout) and the
        gate (True while the hand may be reaching). ``state`` is not changed."""
        abc = self.abc
        frame = state.frame
        point = np.asarray(point, dtype=float)
        replay = state.replay.copy()
        replay[frame % REPLAY_FRAMES] = (frame, *point)
        detector, onset = self.detector.step(state.detector, frame, point)
        _frozen(detector)
        _frozen(replay)
        if not gate:  # the reach (if any) ends
            return TrackerState(frame + 1, detector, replay)
        if not state.reaching:
            if onset is None:
                return TrackerState(frame + 1, detector, replay)
            try:
                cache = abc.make_cache(onset.start)
            except SurrogateCoverageError as e:
                raise StartNotCovered(str(e), onset) from e
            window, sums = abc.new_window()
            rows = replay[np.argsort(replay[:, 0])]
            for row in rows[(rows[:, 0] >= onset.frame) & (rows[:, 0] <= frame)]:
                window, sums = abc.step(cache, window, sums, row[1:])
            return TrackerState(
                frame + 1,
                detector,
                replay,
                True,
                onset.frame,
                onset.time_frames / self.rate,
                cache,
                window,
                sums,
            )
        window, sums = abc.step(state.cache, state.window, state.sums, point)
        return TrackerState(
            frame + 1,
            detector,
            replay,
            True,
            state.onset_frame,
            state.onset_time,
            state.cache,
            window,
            sums,
        )

    def run(self, frames, gate=None) -> list[TrackerState]:
        """The state after each of the ``(T, 3)`` frames (``gate``: ``(T,)`` bools; None: open)."""
        state, out = self.initial_state(), []
        for i, point in enumerate(np.asarray(frames, dtype=float)):
            state = self.step(state, point, True if gate is None else bool(gate[i]))
            out.append(state)
        return out

    def posterior(self, state: TrackerState, prior_log_weights=None) -> Posterior:
        """The posterior during a reach; before an onset (or with the gate closed) the prior."""
        if state.reaching:
            return self.abc.posterior(state.sums, state.window, prior_log_weights)
        return self.abc.prior_posterior(prior_log_weights)
