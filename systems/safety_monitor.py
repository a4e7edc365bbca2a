"""Speed and separation monitoring in the spirit of ISO/TS 15066, with the measured hand speed.

The protective separation distance (ISO/TS 15066)

    S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z,    S_s = v_r T_s / 2,

where ``v_h`` is the hand's approach speed towards the robot: the component of its measured
velocity along the direction from the hand to the nearest point of the robot (0 when it moves
away); ``v_r`` the robot's TCP speed (a configured value, its top speed by default: no feedback
from the robot's own slowing down); ``S_s`` its braking distance at a constant deceleration over
``T_s``; ``C`` intrusion (the fingers beyond the tracked hand point) and ``Z`` the position
uncertainty. The separation is the distance from the hand point to the robot's link-axis
polyline (the link origins from the shoulder out, then the tcp, as the task logger's). The
speed scale is 1 at a separation of at least ``S_p + slowdown_band``, 0 at ``S_p`` or less, and
linear between; it drives the controller's ``speed_scale`` input. The same rule serves every
method.

The hand is the mocap measurement (30 Hz, zero-order hold, NaN during a dropout). The monitor
keeps the last ``speed_frames`` distinct measurements with the time it first saw each; the hand
velocity is their end-to-end difference quotient (4 frames: 0.1 s, over which the 30 Hz / 100 Hz
sampling phase repeats, so the sampling jitter cancels). A value that did not change for 1.5
measurement periods counts as a new frame (a still hand without noise). During a dropout the
last valid position and velocity are held. Before the first measurement nobody is there: the
scale is 1, the separation infinite and ``S_p`` its value for a still hand.

Outputs are read from the state the last periodic update wrote (one period of delay, part of the
reaction time). The numerical core is :func:`protective_distance`, :func:`speed_scale`,
:func:`approach_speed` and :func:`hand_velocity`; the LeafSystem only wraps them.

.. pydrake_system::
    name: SpeedSeparationMonitor
    input_ports:
    - hand_position             (3: the mocap measurement, NaN during a dropout)
    - body_poses                (the plant's body poses, for the robot's frames)
    output_ports:
    - speed_scale               (1: in [0, 1], for the controller)
    - separation                (1: hand to the robot's link polyline, m; inf before any hand)
    - protective_distance       (1: S_p, m)
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.frame_positions import frame_origin, origin_in_world
from systems.rates import OBSERVATION_PERIOD
from systems.task_logger import nearest_point_on_polyline


@dc.dataclass(frozen=True)
class SeparationParameters:
    """The protective distance's terms, SI units (filled from a scenario's ``safety`` section by
    ``diagrams/adapters.py``; these defaults are the scenario's)."""

    reaction_time: float = 0.05  # T_r, s
    stopping_time: float = 0.06  # T_s, s
    intrusion: float = 0.0  # C, m
    uncertainty: float = 0.02  # Z, m
    slowdown_band: float = 0.05  # m
    robot_speed: float = 1.0  # v_r, m/s (the robot's default top TCP speed)

    def __post_init__(self):
        for field in dc.fields(self):
            value = getattr(self, field.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SeparationParameters.{field.name} must be >= 0, got {value}")


def protective_distance(hand_speed: float, p: SeparationParameters) -> float:
    """S_p for a hand approaching at ``hand_speed`` (m/s, >= 0), m."""
    v_h, v_r = max(float(hand_speed), 0.0), p.robot_speed
    stopping = v_r * p.stopping_time / 2.0
    return (
        v_h * (p.reaction_time + p.stopping_time)
        + v_r * p.reaction_time
        + stopping
        + p.intrusion
        + p.uncertainty
    )


def speed_scale(separation: float, protective: float, band: float) -> float:
    """1 at ``protective + band`` or farther, 0 at ``protective`` or nearer, linear between."""
    if separation <= protective:
        return 0.0
    if band <= 0.0:
        return 1.0
    return min((separation - protective) / band, 1.0)


def approach_speed(hand: np.ndarray, velocity: np.ndarray, chain) -> tuple:
    """(separation, approach speed): the hand's distance to the polyline ``chain`` (M, 3) and its
    velocity's component towards the nearest point of it (>= 0; the full speed when touching)."""
    d = nearest_point_on_polyline(hand, chain) - hand
    separation = math.sqrt(d.dot(d))  # np.linalg.norm's arithmetic, without its overhead
    if separation < 1e-9:
        return separation, float(np.linalg.norm(velocity))
    return separation, max(float(np.dot(velocity, d)) / separation, 0.0)


def hand_velocity(times: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """End-to-end difference quotient of the samples (oldest first); zero for fewer than two."""
    if len(times) < 2 or times[-1] - times[0] <= 1e-9:
        return np.zeros(3)
    return (positions[-1] - positions[0]) / (times[-1] - times[0])


# State layout: the sample buffer (K rows of [t, x, y, z], newest last), the number of samples,
# the held hand position and velocity, the outputs.
_COUNT, _HAND, _VEL, _SCALE, _SEPARATION, _PROTECTIVE = 0, slice(1, 4), slice(4, 7), 7, 8, 9
_HEADER = 10


class SpeedSeparationMonitor(LeafSystem):
    """The speed scale from the measured hand and the robot's links (module docstring).

    Args:
        robot_frames: frames whose origins, in order, trace the robot's links out to the tcp
            (at least two).
        params: :class:`SeparationParameters`.
        period: update period, s (the controller's).
        measurement_period: the mocap's frame period, s.
        speed_frames: how many distinct measurements the hand velocity spans (>= 2).
    """

    def __init__(
        self,
        robot_frames: Sequence,
        params: SeparationParameters = SeparationParameters(),  # noqa: B008 (frozen dataclass)
        period: float = 0.01,
        measurement_period: float = OBSERVATION_PERIOD,
        speed_frames: int = 4,
    ):
        super().__init__()
        if len(robot_frames) < 2:
            raise ValueError(
                f"SpeedSeparationMonitor: needs at least 2 robot frames, got {len(robot_frames)}"
            )
        if speed_frames < 2:
            raise ValueError(
                f"SpeedSeparationMonitor: speed_frames must be >= 2, got {speed_frames}"
            )
        if not (period > 0 and measurement_period > 0):
            raise ValueError("SpeedSeparationMonitor: periods must be positive")
        self._params = params
        self._robot = [frame_origin(f) for f in robot_frames]
        self._k = speed_frames
        self._stale = 1.5 * measurement_period
        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        initial = np.zeros(_HEADER + 4 * speed_frames)
        initial[_HAND] = np.nan
        initial[_SCALE] = 1.0
        initial[_SEPARATION] = np.inf
        initial[_PROTECTIVE] = protective_distance(0.0, params)
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        xd = {self.discrete_state_ticket(self._state)}
        for name, index in [
            ("speed_scale", _SCALE),
            ("separation", _SEPARATION),
            ("protective_distance", _PROTECTIVE),
        ]:
            self.DeclareVectorOutputPort(
                name,
                BasicVector(1),
                lambda context, out, i=index: out.SetAtIndex(0, self._x(context)[i]),
                xd,
            )

    @property
    def params(self) -> SeparationParameters:
        return self._params

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def hand_estimate(self, context) -> tuple[np.ndarray, np.ndarray]:
        """The held hand position (NaN before any measurement) and velocity."""
        x = self._x(context)
        return x[_HAND].copy(), x[_VEL].copy()

    def _update(self, context, discrete_state):
        x = self._x(context).copy()
        t = context.get_time()
        measured = self._hand.Eval(context).tolist()
        k = self._k
        count = int(x[_COUNT])
        if all(map(math.isfinite, measured)):
            last = x[_HEADER + 4 * (k - 1) : _HEADER + 4 * k].tolist()  # the newest sample
            new = not count or measured != last[1:] or t - last[0] >= self._stale - 1e-9
            if new:
                buffer = x[_HEADER:].reshape(k, 4)
                buffer[:-1] = buffer[1:].copy()
                buffer[-1] = [t, *measured]
                count = min(count + 1, k)
                x[_COUNT] = count
                recent = buffer[k - count :]
                x[_HAND] = measured
                x[_VEL] = hand_velocity(recent[:, 0], recent[:, 1:])
        if count:
            poses = self._poses.Eval(context)
            chain = [origin_in_world(poses, origin) for origin in self._robot]
            separation, v_h = approach_speed(x[_HAND], x[_VEL], chain)
            x[_SEPARATION] = separation
            x[_PROTECTIVE] = protective_distance(v_h, self._params)
            x[_SCALE] = speed_scale(separation, x[_PROTECTIVE], self._params.slowdown_band)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
