"""The robot's side as a live service over LCM (``hrc serve``), and its two feeders.

* :func:`MakeServeDiagram`: the sensor frame in (an exported input port, written by the
  service loop) -> Drake's ``ZeroOrderHold`` at the observation rate (the robot's samplers: the
  frame stamped ``t_k`` is taken at ``t_k``, as the simulation's perception systems sample) ->
  the simulation's own inference chain (:func:`diagrams.methods.add_intent_chain`: the phase
  segmenter's reach gate, ``PriorMixture``, ``AbcIntentEstimator``) -> ``LcmPublisherSystem``\\ s
  of the per-cube probabilities, the posterior and the status at every frame
  (:data:`systems.lcm_sensors.CHANNELS`).
* :class:`Service`: the loop. It subscribes to the sensor channels, files every message in a
  :class:`~systems.lcm_sensors.SensorInbox` and, for every frame the inbox calls complete,
  writes the frame to the Diagram's input and advances the ``Simulator`` to half a period
  past it. The clock so follows the message timestamps: the service runs as fast as frames come
  (real time against a live sender), never ahead of its data, and each frame is processed once,
  in order. A restart of the sender (timestamps back by more than ``restart_after``; or
  forwards, after every stream paused) re-initialises the Context at the new first frame; a restart of the service starts at the
  first frame it hears.
* :func:`lcm_inference`: ``hrc simulate --lcm``'s robot side: the simulated sensors published
  on the same channels, and the supervisor reading the service's replies
  (:class:`~systems.lcm_sensors.IntentReceiver`).
* :func:`replay_sensors`: ``hrc replay-sensors``: a recording in ``hrc predict``'s formats
  played onto the channels in real time.
"""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable

import numpy as np
from drake import lcmt_drake_signal
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import Demultiplexer, Multiplexer, ZeroOrderHold

from diagrams import human_side, methods, predict
from diagrams.adapters import inbox_params, person_pose
from diagrams.scenario import Scenario
from systems.abc_intent_estimator import STATUS_NAMES
from systems.lcm_sensors import (
    CHANNELS,
    PUBLISH_OFFSET,
    STREAMS,
    IntentReceiver,
    SensorInbox,
    SignalEncoder,
    decode_signal,
    encode_signal,
    stream_names,
    stream_sizes,
)


def cube_count(scenario: Scenario) -> int:
    return int(scenario.scene.cube_count)


def intent_names(n: int) -> list[str]:
    """``HRC_INTENT``'s values: each cube's probability, ``none``, the streams' stale flags."""
    return [f"cube{i}" for i in range(n)] + ["none"] + [f"stale_{s}" for s in STREAMS]


def _publish(builder, lcm, port, names, channel, period):
    encoder = builder.AddNamedSystem(f"encode_{channel}", SignalEncoder(names))
    builder.Connect(port, encoder.get_input_port())
    publisher = builder.AddNamedSystem(
        f"publish_{channel}",
        LcmPublisherSystem.Make(
            channel,
            lcmt_drake_signal,
            lcm,
            publish_period=period,
            publish_offset=PUBLISH_OFFSET,
        ),
    )
    builder.Connect(encoder.get_output_port(), publisher.get_input_port())
    return publisher


@dc.dataclass
class ServeDiagram:
    diagram: object
    hold: ZeroOrderHold
    inference: methods.IntentHandles
    sizes: dict
    period: float


def MakeServeDiagram(scenario: Scenario, lcm) -> ServeDiagram:
    """The service's Diagram (module doc); input ``sensor_frame``: the streams in
    :data:`~systems.lcm_sensors.STREAMS` order, then their stale flags."""
    n = cube_count(scenario)
    period = 1.0 / scenario.estimator.observation_rate_hz
    sizes = stream_sizes(n)
    total = sum(sizes.values()) + len(STREAMS)
    builder = DiagramBuilder()
    hold = builder.AddNamedSystem("sensor_hold", ZeroOrderHold(period, total))
    builder.ExportInput(hold.get_input_port(), "sensor_frame")
    split = builder.AddNamedSystem("sensor_split", Demultiplexer([3, 6, 3, 3 * n, n, len(STREAMS)]))
    builder.Connect(hold.get_output_port(), split.get_input_port())
    sensors = human_side.PerceptionPorts(*(split.get_output_port(i) for i in range(5)))
    stale = split.get_output_port(5)
    segmenter = human_side.add_segmenter(builder, scenario, sensors.hand_position)
    inference = methods.add_intent_chain(
        builder, scenario, n, sensors, segmenter.GetOutputPort("reach_gate")
    )
    estimator = inference.estimator
    intent = builder.AddNamedSystem("intent_mux", Multiplexer([n + 1, len(STREAMS)]))
    builder.Connect(estimator.GetOutputPort("object_probabilities"), intent.get_input_port(0))
    builder.Connect(stale, intent.get_input_port(1))
    _publish(builder, lcm, intent.get_output_port(), intent_names(n), CHANNELS["intent"], period)
    cells = estimator.abc.n_cells
    _publish(
        builder,
        lcm,
        estimator.GetOutputPort("posterior"),
        [f"cell{i}" for i in range(cells)],
        CHANNELS["posterior"],
        period,
    )
    status = builder.AddNamedSystem("status_mux", Multiplexer([len(STATUS_NAMES), 1]))
    builder.Connect(estimator.GetOutputPort("estimator_status"), status.get_input_port(0))
    builder.Connect(segmenter.GetOutputPort("phase"), status.get_input_port(1))
    _publish(
        builder,
        lcm,
        status.get_output_port(),
        [*STATUS_NAMES, "human_phase"],
        CHANNELS["status"],
        period,
    )
    diagram = builder.Build()
    diagram.set_name("serve")
    return ServeDiagram(diagram, hold, inference, sizes, period)


class Service:
    """``hrc serve``'s loop (module doc) on ``scenario.lcm``'s URL with its thresholds.
    ``log``: where its lines go (counts, sessions)."""

    def __init__(self, scenario: Scenario, log: Callable[[str], None] = print):
        self.lcm = DrakeLcm(scenario.lcm.url)
        self.built = MakeServeDiagram(scenario, self.lcm)
        params = inbox_params(scenario)
        self.inbox = SensorInbox(self.built.sizes, self.built.period, params)
        self.stale_after = params.stale_after
        self.log = log
        self.simulator = Simulator(self.built.diagram)
        self.context = self.simulator.get_mutable_context()
        self._input = self.built.diagram.get_input_port(0)
        self._session: int | None = None
        self._last_message = None  # wall time of the last sensor message
        self._silent = False
        for stream in STREAMS:
            self.lcm.Subscribe(CHANNELS[stream], self._receiver(stream))

    def _receiver(self, stream):
        def receive(data: bytes):
            self._last_message = time.monotonic()
            try:
                t, values = decode_signal(data)
            except Exception:  # noqa: BLE001 - a malformed message is counted, never fatal
                self.inbox.counts.malformed += 1
                return
            if self.inbox.receive(stream, t, values) == "restart":
                self.log(f"hrc serve: timestamps jumped to {t:.3f} s: a new session")

        return receive

    def _start(self, k: int):
        """A new session: the Context re-initialised half a period before frame ``k``."""
        diagram, context = self.built.diagram, self.context
        diagram.SetDefaultContext(context)
        context.SetTime((k - 0.5) * self.built.period)
        hold = self.built.hold
        hold.SetVectorState(
            hold.GetMyMutableContextFromRoot(context), np.full(hold.get_input_port().size(), np.nan)
        )
        self.simulator.Initialize()
        self._session = self.inbox.session

    def step(self) -> int:
        """Processes every complete frame; returns how many."""
        done = 0
        while (k := self.inbox.ready()) is not None:
            if self._session != self.inbox.session:
                self._start(k)
            values, stale = self.inbox.take(k)
            self._input.FixValue(self.context, np.concatenate([values, stale]))
            self.simulator.AdvanceTo((k + 0.5) * self.built.period)
            done += 1
        return done

    def run(self, duration: float | None = None, log_every: float = 10.0) -> None:
        """Serves for ``duration`` wall seconds (None: until interrupted); logs the counts every
        ``log_every`` s and at the end."""
        start = last_log = time.monotonic()
        try:
            while duration is None or time.monotonic() - start < duration:
                self.lcm.HandleSubscriptions(10)
                self.step()
                now = time.monotonic()
                quiet = self._last_message is not None and now - self._last_message
                if quiet and quiet > self.stale_after and not self._silent:
                    self.log(f"hrc serve: no sensor message for {self.stale_after:g} s: stale")
                self._silent = bool(quiet and quiet > self.stale_after)
                if now - last_log >= log_every:
                    self.log(f"hrc serve: {self.inbox.counts.line()}")
                    last_log = now
        finally:
            self.log(f"hrc serve: {self.inbox.counts.line()}")


def lcm_inference(lcm, timeout: float):
    """A robot side for :func:`diagrams.collaboration.MakeCollaborationDiagram`'s
    ``inference_builder``: the perception streams published at every frame on their channels,
    the supervisor's ``object_probabilities`` from the service's ``HRC_INTENT`` replies (waiting
    up to ``timeout`` wall s for each)."""

    def build(builder, handles, scenario, perception, segmenter, supervisor):
        n = len(handles.cube_bodies)
        period = 1.0 / scenario.estimator.observation_rate_hz
        names = stream_names(n)
        objects = builder.AddNamedSystem("objects_mux", Multiplexer([3 * n, n]))
        builder.Connect(perception.object_positions, objects.get_input_port(0))
        builder.Connect(perception.object_confidence, objects.get_input_port(1))
        ports = {
            "hand": perception.hand_position,
            "gaze": perception.gaze_ray,
            "torso": perception.human_pose,
            "objects": objects.get_output_port(),
        }
        for stream in STREAMS:
            _publish(builder, lcm, ports[stream], names[stream], CHANNELS[stream], period)
        receiver = builder.AddNamedSystem(
            "intent_receiver", IntentReceiver(lcm, CHANNELS["intent"], n + 1, period, timeout)
        )
        builder.Connect(receiver.get_output_port(), supervisor.GetInputPort("object_probabilities"))
        return None

    return build


def sensor_frames(scenario: Scenario, reach_csv, cubes_csv, gaze_csv=None):
    """A recording in ``hrc predict``'s formats as sensor frames at the observation rate:
    (times (K,), {stream: (K, size)}). The hand and the gaze resampled as ``hrc predict`` does
    (one timeline from the first row; the gaze NaN where there is none), the objects from
    ``cubes.csv`` (confidence 1), the torso at the scenario's person pose."""
    rate = scenario.estimator.observation_rate_hz
    period = 1.0 / rate
    arr, _, _, sampled = predict.read_recording(reach_csv, ("t", "x", "y", "z"))
    t, xyz = arr[:, 0], arr[:, 1:]
    _names, cubes = predict.read_cubes(cubes_csv)
    times = predict.frame_times(t[0], t[-1], t[0], rate)
    hand = predict.resample(t, xyz, times, sampled if np.isfinite(sampled) else period)
    gaze = np.full((len(times), 6), np.nan)
    if gaze_csv is not None:
        g, _, _, sampled = predict.read_recording(
            gaze_csv, ("t", "ox", "oy", "oz", "dx", "dy", "dz")
        )
        sampled = sampled if np.isfinite(sampled) else period
        gaze[:, :3] = predict.resample(g[:, 0], g[:, 1:4], times, sampled)
        gaze[:, 3:] = predict.resample(g[:, 0], g[:, 4:], times, sampled, unit=True)
    n = cube_count(scenario)
    if len(cubes) > n:
        raise predict.InputError(f"{cubes_csv}: {len(cubes)} cubes, the scenario has {n}")
    objects = np.full((len(times), 4 * n), np.nan)
    objects[:, : 3 * len(cubes)] = cubes.reshape(-1)
    objects[:, 3 * n : 3 * n + len(cubes)] = 1.0
    torso = np.tile(np.asarray(person_pose(scenario), dtype=float), (len(times), 1))
    return times - times[0], {"hand": hand, "gaze": gaze, "torso": torso, "objects": objects}


def replay_sensors(
    lcm, times, frames: dict, rate: float = 1.0, names: dict | None = None, sleep=time.sleep
) -> int:
    """Publishes the frames (:func:`sensor_frames`) onto the sensor channels, frame ``k`` at
    wall time ``times[k] / rate`` from the start; returns the frames sent."""
    start = time.monotonic()
    for k, t in enumerate(times):
        wait = start + t / rate - time.monotonic()
        if wait > 0:
            sleep(wait)
        for stream in STREAMS:
            lcm.Publish(
                CHANNELS[stream],
                encode_signal(frames[stream][k], t, None if names is None else names[stream]),
            )
    return len(times)
