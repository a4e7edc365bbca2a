"""The LCM messages, the service's inbox (faults) and the systems around them."""

import numpy as np
import pytest
from drake import lcmt_drake_signal
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from systems.lcm_sensors import (
    STREAMS,
    InboxParams,
    IntentReceiver,
    SensorInbox,
    SignalEncoder,
    decode_signal,
    encode_signal,
    stream_names,
    stream_sizes,
)

PERIOD = 1 / 30


def test_streams_and_round_trip():
    sizes = stream_sizes(2)
    assert sizes == {"hand": 3, "gaze": 6, "torso": 3, "objects": 8}
    assert stream_names(2)["objects"][3:5] == ["cube1_x", "cube1_y"]
    t, v = decode_signal(encode_signal([1.0, np.nan, -2.5], 1.2345678))
    assert t == pytest.approx(1.234568)  # microseconds
    assert v[0] == 1.0 and np.isnan(v[1]) and v[2] == -2.5


def test_signal_encoder_stamps_the_context_time():
    encoder = SignalEncoder(["a", "b"])
    context = encoder.CreateDefaultContext()
    context.SetTime(0.5)
    encoder.get_input_port().FixValue(context, [3.0, 4.0])
    msg = encoder.get_output_port().Eval(context)
    assert isinstance(msg, lcmt_drake_signal)
    assert (msg.dim, list(msg.val), msg.coord, msg.timestamp) == (2, [3.0, 4.0], ["a", "b"], 500000)


def _inbox(**kw):
    return SensorInbox({"hand": 3, "gaze": 6}, PERIOD, InboxParams(**kw))


def _frame(inbox, k, streams=("hand", "gaze"), value=None):
    for s in streams:
        v = np.full(inbox.sizes[s], float(k) if value is None else value)
        inbox.receive(s, k * PERIOD, v)


def test_inbox_in_order_frames_are_processed_once_each():
    inbox = _inbox()
    assert inbox.ready() is None
    _frame(inbox, 0, ("hand",))
    assert inbox.ready() is None  # the gaze of frame 0 may still come
    _frame(inbox, 0, ("gaze",))
    assert inbox.ready() == 0
    values, stale = inbox.take(0)
    assert values.tolist() == [0.0] * 9 and stale.tolist() == [0.0, 0.0]
    assert inbox.ready() is None
    _frame(inbox, 1)
    assert inbox.ready() == 1
    assert inbox.take(1)[0][0] == 1.0
    assert inbox.counts.frames == 2 and inbox.counts.received == 4


def test_inbox_faults_are_ignored_and_counted():
    inbox = _inbox(max_lag=2 * PERIOD, stale_after=0.2)
    for k in range(3):
        _frame(inbox, k)
        inbox.take(inbox.ready())
    assert inbox.receive("hand", 2 * PERIOD, np.zeros(3)) == "duplicate"
    assert inbox.receive("hand", 1 * PERIOD, np.zeros(3)) == "out_of_order"
    assert inbox.receive("hand", 0.0, np.zeros(2)) == "malformed"
    # frame 3 of the hand is dropped; frame 4 of the gaze waits for the hand until frame 5 leads
    _frame(inbox, 4, ("hand",))
    assert inbox.counts.dropped == 1
    _frame(inbox, 3, ("gaze",))
    assert inbox.ready() == 3
    values, stale = inbox.take(3)
    assert values[0] == 2.0 and values[3] == 3.0  # the hand held from frame 2
    _frame(inbox, 4, ("gaze",))
    inbox.take(inbox.ready())
    # the gaze of frame 5 comes after frame 5 went (the hand was 2 frames ahead): late
    _frame(inbox, 5, ("hand",))
    _frame(inbox, 6, ("hand",))
    _frame(inbox, 7, ("hand",))
    assert inbox.ready() == 5
    inbox.take(5)
    assert inbox.receive("gaze", 5 * PERIOD, np.full(6, 5.0)) == "late"
    c = inbox.counts
    assert (c.duplicates, c.out_of_order, c.malformed, c.late, c.dropped) == (1, 1, 1, 1, 1)


def test_inbox_marks_a_stopped_stream_stale():
    inbox = _inbox(stale_after=0.1, max_lag=PERIOD)  # 3 frames
    _frame(inbox, 0)
    inbox.take(inbox.ready())
    stale_seen = []
    for k in range(1, 8):
        _frame(inbox, k, ("hand",))
        while (j := inbox.ready()) is not None:
            values, stale = inbox.take(j)
            stale_seen.append((j, stale[1], np.isnan(values[3:]).all()))
    assert [j for j, s, _ in stale_seen if s] == [4, 5, 6]  # older than 3 frames
    assert all(nan for _, s, nan in stale_seen if s)
    assert not any(nan for _, s, nan in stale_seen if not s)
    assert inbox.counts.stale_frames == 3


def test_inbox_a_jump_back_is_a_new_session():
    inbox = _inbox()
    for k in range(60):
        _frame(inbox, k)
        inbox.take(inbox.ready())
    assert inbox.receive("hand", 1.5, np.zeros(3)) == "out_of_order"  # within restart_after
    assert inbox.receive("hand", 0.0, np.zeros(3)) == "restart"
    assert inbox.session == 1 and inbox.counts.restarts == 1 and inbox.processed is None
    _frame(inbox, 0, ("gaze",))
    assert inbox.ready() == 0
    inbox.take(0)
    assert inbox.receive("hand", 2.0, np.zeros(3)) == "restart"  # forwards, past the gap
    assert inbox.session == 2


def test_intent_receiver_holds_the_reply_to_each_frame():
    lcm = DrakeLcm("memq://")
    receiver = IntentReceiver(lcm, "HRC_INTENT", 3, PERIOD, timeout=0.05)
    simulator = Simulator(receiver)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    assert np.isnan(receiver.get_output_port().Eval(context)).all()
    lcm.Publish("HRC_INTENT", encode_signal([0.2, 0.3, 0.5, 0.0], 1e-4))
    simulator.AdvanceTo(0.5 * PERIOD)
    assert receiver.get_output_port().Eval(context).tolist() == [0.2, 0.3, 0.5]
    # frame 1 says the hand is stale: NaN; frame 2 never comes: NaN
    lcm.Publish("HRC_INTENT", encode_signal([0.1, 0.1, 0.8, 1.0], PERIOD + 1e-4))
    simulator.AdvanceTo(1.5 * PERIOD)
    assert np.isnan(receiver.get_output_port().Eval(context)).all()
    simulator.AdvanceTo(2.5 * PERIOD)
    x = context.get_discrete_state_vector().get_value()
    assert x[0] == 1 and x[1] == 1  # the held frame, one missed
    lcm.Publish("HRC_INTENT", encode_signal([0.6, 0.3, 0.1, 0.0], 3 * PERIOD + 1e-4))
    simulator.AdvanceTo(3.5 * PERIOD)
    assert receiver.get_output_port().Eval(context).tolist() == [0.6, 0.3, 0.1]


def test_streams_order():
    assert STREAMS == ("hand", "gaze", "torso", "objects")
