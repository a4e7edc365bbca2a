"""Perception as LeafSystems: the models of :mod:`systems.perception` sampled at a fixed rate.

Each system samples its input every ``1 / rate`` s (first sample at t = 0) and holds the
measurement in its discrete state, so its output is a zero-order hold of the last frame, and
before the first update NaN (nothing measured yet). The draws of frame ``k`` come from
``numpy.random.default_rng([seed, stream, k])``, so a run is reproducible, two Contexts agree
and re-initialising repeats it; the only changing state (frame counter, a dropout in progress,
the held measurement) lives in the Context.

* :class:`MocapHand`: ``hand_position`` (3) in, ``hand_position_measured`` (3, NaN during a
  dropout) out; 1 mm per-axis noise; a dropout starts at a frame with probability
  ``dropout_rate`` and lasts a geometric number of frames, as :func:`perception.observe_hand`.
* :class:`GazeTracker`: ``eye`` (3), ``fixation_point`` (3), ``fixation_id`` (1) in,
  ``gaze_ray`` (6: origin, unit direction; NaN while a dropout lasts) out: the tracker of
  :mod:`systems.gaze_tracker` (eye tracker or head pose), one recording per run: its
  calibration bias and slippage drawn once from the seed, the per-fixation bias (or head
  offset) from ``[seed, stream, fixation_id]``, so it is constant over a fixation, heavy-tailed
  frame noise and dropouts from ``[seed, stream, frame]``.
* :class:`ObjectDetector`: ``object_positions`` (3 m) in, ``object_positions_measured`` (3 m)
  and ``confidence`` (m) out.
* :class:`TorsoTracker`: ``torso_pose`` (3: x, y, yaw of the person's pelvis) in, ``human_pose``
  (3) out, the proximity prior's "human pose": Gaussian noise of 5 mm per axis and 1 degree
  (a body tracker's skeleton root).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.gaze_tracker import GazeTrackerCore, TrackerParams
from systems.perception import (
    GazeParams,
    MocapParams,
    ObjectParams,
    detect_objects,
    observe_hand,
    single_gaze_ray,
)
from systems.rates import OBSERVATION_RATE

_MOCAP, _GAZE, _GAZE_BIAS, _OBJECTS, _TORSO = 11, 12, 13, 14, 15  # rng streams


class MocapCore:
    """One mocap frame: ``step(state, frame, hand) -> (state, measurement)``; state =
    [frames of dropout still to come]."""

    def __init__(self, seed: int = 0, params: MocapParams | None = None):
        self.seed, self.params = int(seed), params or MocapParams()
        self._noise = MocapParams(rate=self.params.rate, noise=self.params.noise, dropout_rate=0.0)

    def step(self, state, frame: int, hand) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        rng = np.random.default_rng([self.seed, _MOCAP, int(frame)])
        obs = observe_hand(rng, hand, self._noise)[0]
        remaining = float(state[0])
        if rng.random() < p.dropout_rate:
            remaining = max(remaining, float(rng.geometric(1.0 / max(p.dropout_mean_frames, 1.0))))
        if remaining > 0:
            return np.array([remaining - 1.0]), np.full(3, np.nan)
        return np.array([0.0]), obs


class _Sampled(LeafSystem):
    """A periodic sampler: state [frame, core state..., measurement...]."""

    def __init__(self, rate: float, core_size: int, measurement_size: int):
        super().__init__()
        self._rate, self._core_size = rate, core_size
        x0 = np.concatenate([[0.0], np.zeros(core_size), np.full(measurement_size, np.nan)])
        self._xd = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)

    def _measurement(self, context) -> np.ndarray:
        return context.get_discrete_state(self._xd).get_value()[1 + self._core_size :]

    def _output(self, lo: int, hi: int):
        def calc(context, output: BasicVector):
            output.SetFromVector(self._measurement(context)[lo:hi])

        return calc

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._xd).get_value()
        frame = int(x[0])
        core_state, measurement = self._sample(context, frame, x[1 : 1 + self._core_size])
        new = discrete_state.get_mutable_vector(self._xd).get_mutable_value()  # written in place
        new[0] = frame + 1.0
        new[1 : 1 + self._core_size] = core_state
        new[1 + self._core_size :] = measurement


class MocapHand(_Sampled):
    """Mocap of the hand (see module doc)."""

    def __init__(self, seed: int = 0, params: MocapParams | None = None):
        core = MocapCore(seed, params)
        super().__init__(core.params.rate, 1, 3)
        self._core = core
        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self.DeclareVectorOutputPort(
            "hand_position_measured", 3, self._output(0, 3), {self.xd_ticket()}
        )

    def _sample(self, context, frame, core_state):
        return self._core.step(core_state, frame, self._hand.Eval(context))


def gaze_ray(seed: int, frame: int, eye, point, fixation_id: int, params: GazeParams | None = None):
    """The gaze ray (6,) of one frame: the fixation's bias (drawn from its id), then frame noise."""
    p = params or GazeParams()
    bias_rng = np.random.default_rng([int(seed), _GAZE_BIAS, int(fixation_id)])
    biased = single_gaze_ray(bias_rng, eye, point, GazeParams(bias=p.bias, noise=0.0))
    noise_rng = np.random.default_rng([int(seed), _GAZE, int(frame)])
    eye, aim = biased[:3], [biased[i] + biased[3 + i] for i in range(3)]
    return np.array(
        single_gaze_ray(noise_rng, eye, aim, GazeParams(bias=(0.0, 0.0), noise=p.noise))
    )


class GazeTracker(_Sampled):
    """The gaze sensor (see module doc)."""

    def __init__(
        self, seed: int = 0, rate: float = OBSERVATION_RATE, params: TrackerParams | None = None
    ):
        super().__init__(rate, 1, 6)
        self._core = GazeTrackerCore(int(seed), params)
        self._eye = self.DeclareVectorInputPort("eye", 3)
        self._point = self.DeclareVectorInputPort("fixation_point", 3)
        self._id = self.DeclareVectorInputPort("fixation_id", 1)
        self.DeclareVectorOutputPort("gaze_ray", 6, self._output(0, 6), {self.xd_ticket()})

    @property
    def core(self) -> GazeTrackerCore:
        return self._core

    def _sample(self, context, frame, core_state):
        return self._core.step(
            core_state,
            frame,
            context.get_time(),
            self._eye.Eval(context),
            self._point.Eval(context),
            int(round(self._id.Eval(context)[0])),
        )


def detect_frame(seed: int, frame: int, positions, params: ObjectParams | None = None):
    """(measured positions (m, 3), confidences (m,)) of one frame of true centres (m, 3)."""
    return detect_objects(
        np.random.default_rng([int(seed), _OBJECTS, int(frame)]), positions, params
    )


class ObjectDetector(_Sampled):
    """Object pose estimation of ``count`` cubes (see module doc)."""

    def __init__(
        self,
        count: int,
        seed: int = 0,
        rate: float = OBSERVATION_RATE,
        params: ObjectParams | None = None,
    ):
        super().__init__(rate, 0, 4 * int(count))
        self._seed, self._count, self._params = int(seed), int(count), params or ObjectParams()
        m = self._count
        self._positions = self.DeclareVectorInputPort("object_positions", 3 * m)
        self.DeclareVectorOutputPort(
            "object_positions_measured", 3 * m, self._output(0, 3 * m), {self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "confidence", m, self._output(3 * m, 4 * m), {self.xd_ticket()}
        )

    def _sample(self, context, frame, core_state):
        pos, conf = detect_frame(self._seed, frame, self._positions.Eval(context), self._params)
        return core_state, np.concatenate([pos.ravel(), conf])


class TorsoTracker(_Sampled):
    """The person's pose as a body tracker reports it (see module doc)."""

    def __init__(
        self,
        seed: int = 0,
        rate: float = OBSERVATION_RATE,
        noise: float = 0.005,
        yaw_noise: float = math.radians(1.0),
    ):
        super().__init__(rate, 0, 3)
        self._seed, self._sigma = int(seed), np.array([noise, noise, yaw_noise])
        self._pose = self.DeclareVectorInputPort("torso_pose", 3)
        self.DeclareVectorOutputPort("human_pose", 3, self._output(0, 3), {self.xd_ticket()})

    def _sample(self, context, frame, core_state):
        rng = np.random.default_rng([self._seed, _TORSO, int(frame)])
        pose = np.asarray(self._pose.Eval(context), dtype=float)
        return core_state, pose + self._sigma * rng.standard_normal(3)
