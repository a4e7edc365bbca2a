"""The robot's sensor streams and its intent output as LCM messages, and the systems around them.

Every message is Drake's ``lcmt_drake_signal``: ``val`` the values, ``coord`` their names,
``dim`` their count, ``timestamp`` the sample time in microseconds (the sensor's clock; a frame
is the tick ``round(timestamp / period)`` of the observation rate). The streams
(:data:`STREAMS`, ``m`` the cube count): ``hand`` (3: the mocap hand, NaN in a dropout),
``gaze`` (6: origin, unit direction; NaN: no ray), ``torso`` (3: x, y, yaw of the person's
pelvis), ``objects`` (4 m: each cube's measured centre, then each confidence).

* :class:`SignalEncoder`: a vector in, the ``lcmt_drake_signal`` of it stamped with the
  Context's time out, for Drake's ``LcmPublisherSystem``.
* :class:`SensorInbox`: the plain core of a live service's input: the newest frame per stream
  by timestamp, duplicates, out-of-order and late messages ignored and counted, gaps counted as
  dropped frames, a stream with nothing newer than ``stale_after`` s marked stale (its values
  NaN), a jump of the timestamps by more than ``restart_after`` s (backwards: the sender
  restarted; forwards: every stream paused) read as a new session (the service
  re-initialises there rather than step through the gap). It decides when a frame is
  complete (:meth:`SensorInbox.ready`), so each frame is processed once, in order, whatever the
  wall clock does.
* :class:`IntentReceiver`: the remote estimator's per-cube probabilities as an input to the
  robot's supervisor: at each frame it waits (up to ``timeout`` wall seconds) for the reply to
  that frame; a reply that does not come, or says the hand is stale, gives NaN (the supervisor
  then acts as without a posterior).
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from drake import lcmt_drake_signal
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

#: Sensor streams in frame-vector order.
STREAMS = ("hand", "gaze", "torso", "objects")
#: The channel of each sensor stream and of the service's outputs.
CHANNELS = {
    "hand": "HRC_HAND",
    "gaze": "HRC_GAZE",
    "torso": "HRC_TORSO",
    "objects": "HRC_OBJECTS",
    "intent": "HRC_INTENT",
    "posterior": "HRC_POSTERIOR",
    "status": "HRC_STATUS",
}
#: Publishers run this long (s) after each frame: Drake handles a time's publish events before
#: its discrete updates, so a publish at the frame itself would show the previous frame.
PUBLISH_OFFSET = 1e-4


def stream_names(max_objects: int) -> dict[str, list[str]]:
    """The value names of every stream (their count is the stream's size)."""
    m = int(max_objects)
    objects = [f"cube{i}_{a}" for i in range(m) for a in "xyz"]
    return {
        "hand": ["x", "y", "z"],
        "gaze": ["ox", "oy", "oz", "dx", "dy", "dz"],
        "torso": ["x", "y", "yaw"],
        "objects": objects + [f"cube{i}_confidence" for i in range(m)],
    }


def stream_sizes(max_objects: int) -> dict[str, int]:
    return {k: len(v) for k, v in stream_names(max_objects).items()}


def to_microseconds(t: float) -> int:
    return int(round(float(t) * 1e6))


def encode_signal(values, t: float, names=None) -> bytes:
    """The encoded ``lcmt_drake_signal`` of ``values`` stamped ``t`` (s)."""
    msg = lcmt_drake_signal()
    msg.val = [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]
    msg.dim = len(msg.val)
    msg.coord = list(names) if names is not None else [str(i) for i in range(msg.dim)]
    msg.timestamp = to_microseconds(t)
    return msg.encode()


def decode_signal(data: bytes) -> tuple[float, np.ndarray]:
    """(timestamp s, values) of an encoded ``lcmt_drake_signal``."""
    msg = lcmt_drake_signal.decode(data)
    return msg.timestamp * 1e-6, np.asarray(msg.val, dtype=float)


class SignalEncoder(LeafSystem):
    """``value`` (size) in; ``message`` (abstract ``lcmt_drake_signal``) out: the value, its
    names and the Context's time in microseconds."""

    def __init__(self, names):
        super().__init__()
        self._names = list(names)
        self._value = self.DeclareVectorInputPort("value", len(self._names))
        self.DeclareAbstractOutputPort(
            "message", lambda: AbstractValue.Make(lcmt_drake_signal()), self._calc
        )

    def _calc(self, context, output):
        msg = lcmt_drake_signal()
        msg.val = [float(v) for v in self._value.Eval(context)]
        msg.dim = len(msg.val)
        msg.coord = self._names
        msg.timestamp = to_microseconds(context.get_time())
        output.set_value(msg)


@dc.dataclass(frozen=True)
class InboxParams:
    """The inbox's thresholds, s of message time (:class:`SensorInbox`)."""

    stale_after: float = 0.5
    max_lag: float = 0.1
    restart_after: float = 1.0


@dc.dataclass
class InboxCounts:
    """What a live service saw (per session and in total over restarts)."""

    received: int = 0
    duplicates: int = 0  # a frame of a stream already received
    out_of_order: int = 0  # older than the stream's newest frame: ignored
    late: int = 0  # newer than the stream's newest, but its frame was already processed
    dropped: int = 0  # frames missing between two of a stream's messages (ignored ones too)
    malformed: int = 0  # undecodable, or of the wrong size: ignored
    restarts: int = 0  # timestamp jumps (backwards: the sender restarted): new sessions
    frames: int = 0  # frames processed
    stale_frames: int = 0  # processed frames with at least one stale stream

    def line(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in dc.asdict(self).items())


class SensorInbox:
    """The newest sensor frames by timestamp and the counts of what else came (module doc).

    ``sizes``: each stream's size (:func:`stream_sizes`); ``period``: the observation period;
    ``params``: ``stale_after``: a stream whose newest frame is older than this is stale;
    ``max_lag``: a frame is processed once every stream has reached it, or once any stream is
    this far ahead of it (a dropped, late or stopped stream waits no longer);
    ``restart_after``: a message this far behind or ahead of the last processed frame starts a
    new session.
    """

    def __init__(self, sizes: dict[str, int], period: float, params: InboxParams | None = None):
        p = params or InboxParams()
        self.sizes = dict(sizes)
        self.period = float(period)
        self.stale_frames = int(round(p.stale_after / self.period))
        self.lag_frames = max(1, int(round(p.max_lag / self.period)))
        self.restart_frames = int(round(p.restart_after / self.period))
        self.counts = InboxCounts()
        self.session = 0
        self._new_session()

    def _new_session(self):
        self.processed: int | None = None  # the last processed frame
        self._newest = {s: None for s in self.sizes}  # newest frame received per stream
        self._pending = {s: {} for s in self.sizes}  # frame -> values, not yet processed
        self._held = {s: (None, np.full(n, np.nan)) for s, n in self.sizes.items()}

    def tick(self, t: float) -> int:
        return int(round(float(t) / self.period))

    def receive(self, stream: str, t: float, values) -> str:
        """Files one message; returns what it was: ``new``, ``late``, ``duplicate``,
        ``out_of_order``, ``restart`` (new, in a new session) or ``malformed``."""
        values = np.asarray(values, dtype=float).reshape(-1)
        if stream not in self.sizes or len(values) != self.sizes[stream] or not np.isfinite(t):
            self.counts.malformed += 1
            return "malformed"
        self.counts.received += 1
        k = self.tick(t)
        verdict = "new"
        if self.processed is not None and abs(k - self.processed) > self.restart_frames:
            self.counts.restarts += 1
            self.session += 1
            self._new_session()
            verdict = "restart"
        newest = self._newest[stream]
        if newest is not None and k == newest:
            self.counts.duplicates += 1
            return "duplicate"
        if newest is not None and k < newest:
            self.counts.out_of_order += 1
            return "out_of_order"
        if newest is not None and k > newest + 1:
            self.counts.dropped += k - newest - 1
        self._newest[stream] = k
        if self.processed is not None and k <= self.processed:
            self.counts.late += 1
            verdict = "late"
        self._pending[stream][k] = values
        return verdict

    def ready(self) -> int | None:
        """The next frame to process, or None while it may still be incomplete."""
        seen = [k for k in self._newest.values() if k is not None]
        if not seen:
            return None
        if self.processed is None:
            k = min(min(p) for p in self._pending.values() if p)
        else:
            k = self.processed + 1
        complete = all(j is not None and j >= k for j in self._newest.values())
        if complete or max(seen) >= k + self.lag_frames:
            return k
        return None

    def take(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``k``: (the streams' values in :data:`STREAMS` order, each the newest at or
        before ``k``, NaN where stale; the stale flags (one per stream))."""
        out, stale = [], []
        for s in self.sizes:
            pending = self._pending[s]
            due = [j for j in pending if j <= k]
            if due:
                j = max(due)
                self._held[s] = (j, pending[j])
                for d in due:
                    del pending[d]
            j, values = self._held[s]
            old = j is None or j < k - self.stale_frames
            stale.append(1.0 if old else 0.0)
            out.append(np.full(self.sizes[s], np.nan) if old else values)
        self.processed = k
        self.counts.frames += 1
        self.counts.stale_frames += int(any(stale))
        return np.concatenate(out), np.asarray(stale)


class IntentReceiver(LeafSystem):
    """The remote estimator's ``object_probabilities`` (size) for the robot's supervisor.

    ``lcm``: a ``DrakeLcm`` (the receiver subscribes to ``channel``); a reply is an
    ``lcmt_drake_signal`` of ``size`` probabilities then the streams' stale flags (the hand's
    first). Every ``period`` s, ``offset`` s after each frame (when the simulation's sensors
    publish it, before its updates), a discrete update takes the reply to that frame, waiting
    up to ``timeout`` wall seconds for it (only one period while replies are missing, so a
    dead service slows the simulation little); the output holds it: NaN
    before the first, while replies are missing, or while the hand is stale. State:
    [frame of the held reply, missed frames in a row, probabilities...].
    """

    def __init__(
        self,
        lcm,
        channel: str,
        size: int,
        period: float,
        timeout: float,
        offset: float = PUBLISH_OFFSET,
    ):
        super().__init__()
        self._lcm, self._size = lcm, int(size)
        self._period, self._timeout, self._offset = float(period), float(timeout), float(offset)
        self._replies: dict[int, np.ndarray] = {}  # the I/O buffer: frame -> reply values
        lcm.Subscribe(channel, self._on_message)
        self._xd = self.DeclareDiscreteState(np.concatenate([[-1.0, 0.0], np.full(size, np.nan)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, self._offset, self._update)
        self.DeclareVectorOutputPort(
            "object_probabilities", BasicVector(self._size), self._calc, {self.xd_ticket()}
        )

    def _on_message(self, data: bytes):
        try:
            t, values = decode_signal(data)
        except Exception:  # noqa: BLE001 - a malformed reply is skipped, as a missing one
            return
        if len(values) > self._size:
            self._replies[int(round(t / self._period))] = values

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._xd).get_value()
        k = int(round((context.get_time() - self._offset) / self._period))
        wait = self._timeout if x[1] == 0 else self._period
        deadline = time.monotonic() + wait
        self._lcm.HandleSubscriptions(0)
        while k not in self._replies and time.monotonic() < deadline:
            self._lcm.HandleSubscriptions(5)
        new = discrete_state.get_mutable_vector(self._xd).get_mutable_value()
        reply = self._replies.pop(k, None)
        for j in [j for j in self._replies if j < k]:
            del self._replies[j]
        if reply is None:
            new[0], new[1], new[2:] = x[0], x[1] + 1.0, np.nan
            return
        stale_hand = reply[self._size] > 0.5
        new[0], new[1] = k, 0.0
        new[2:] = np.nan if stale_hand else reply[: self._size]

    def _calc(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._xd).get_value()[2:])
