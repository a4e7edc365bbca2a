"""Speed and separation monitoring (ISO/TS 15066:2016, 5.5.4) between the person's body and the
robot's surfaces.

The protective separation distance for a robot moving at TCP speed ``v_r`` and a body part
approaching at ``v_h`` (ISO/TS 15066 eq. 1 with constant speeds over each interval):

    S_p = S_h + S_r + S_s + C + Z_d + Z_r
    S_h = v_h (T_r + T_s)          the person during the reaction and the stop
    S_r = v_r T_r                  the robot during the reaction time
    S_s = v_r t_b + v_r^2 / (2 a)  the robot's stopping distance (braking model)
    T_s = t_b + v_r / a            its stopping time

The braking model is the robot's: braking starts ``braking_delay`` (t_b) after the stop is asked
and then decelerates at ``a = top_speed / braking_time`` along the path (a category 1 or 2 stop
keeps the path). ``C`` is the intrusion distance, ``Z_d`` the person tracking's error, ``Z_r``
the robot's position error. The scenario's ``safety`` section gives the values and their
sources; :func:`protective_distance` is the formula.

Separation is between surfaces: every tick the monitor asks SceneGraph (``query_object``) for
the signed distance and witness points of each chosen (person geometry, robot geometry) pair:
the person's hand, forearm, upper arm, torso and head against the robot's links and gripper.
Each person geometry gets its own ``v_h``: the velocity of its witness point (from its body's
spatial velocity) along the direction to the nearest robot point, 0 when it moves away, and at
least ``assumed_approach_speed`` (ISO 13855's 1.6 m/s where the speed is not measured; 0 by
default: the measured speed). The
robot's ``v_r`` is its commanded TCP speed (the ``robot_speed`` input, from the controller), or,
where that is not connected, the TCP's measured speed (the gripper body's spatial velocity at
the tcp). The commanded speed is the robot's own motion: a stopped robot that a hand pushes
aside is not moving in the sense of the rule.

The speed scale output is ``allowed / top_speed`` where the allowed speed is the largest TCP
speed whose S_p, for every person geometry, fits in its separation less a slow-down band
(``slowdown_band`` at the top speed, shrinking with the speed; :func:`allowed_speed`): a slow
robot needs less separation, so the robot slows down as the person comes near and stops
(scale 0) only when even a still robot's S_p does not fit. With
``stop_category`` 1 the drives are switched off after such a stop and the robot resumes only
once the full speed is allowed again; with 2 it resumes as soon as some speed is.

The monitor also keeps the run's safety figures in its state (:meth:`read`): protective
separation violations (ticks where the robot moves, TCP faster than ``MOVING_SPEED``, and some
person geometry is nearer than its S_p at the robot's measured speed), and of those the unbraked
ones (the previous tick had allowed the robot's speed: no slowing down was under way; the others
are a body part speeding up towards the robot faster than the robot can brake, so its S_p grows
past the separation while the robot decelerates), the minimum surface separation (over all
ticks, and over the ticks the robot moves), and the shares of ticks slowed (0 < scale < 1) and
stopped (scale 0).

Outputs are read from the state the last periodic update wrote (one period of delay, part of the
reaction time). The numerical core is :func:`protective_distance`, :func:`allowed_speed`,
:func:`stopping_distance`, :func:`stopping_time` and :func:`approach_speed`; the LeafSystem
only wraps them.

.. pydrake_system::
    name: SpeedSeparationMonitor
    input_ports:
    - query_object              (SceneGraph's QueryObject, for the signed distances)
    - body_poses                (the plant's body poses)
    - body_spatial_velocities   (the plant's body spatial velocities)
    - robot_speed               (1: the controller's commanded TCP speed; optional)
    output_ports:
    - speed_scale               (1: in [0, 1], for the controller)
    - separation                (1: the smallest surface separation, m)
    - protective_distance       (1: S_p of the geometry nearest to violating, m)
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, QueryObject, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import BasicVector, LeafSystem

#: A TCP speed above this (m/s) counts as the robot moving.
MOVING_SPEED = 1e-3


@dc.dataclass(frozen=True)
class SeparationParameters:
    """The protective distance's terms and the braking model, SI units (filled from a scenario's
    ``safety`` section by ``diagrams/adapters.py``; these defaults are the scenario's)."""

    reaction_time: float = 0.15  # T_r, s
    braking_delay: float = 0.024  # t_b, s
    braking_time: float = 0.2  # from top_speed to rest once braking, s
    top_speed: float = 1.0  # the robot's top TCP speed, m/s
    intrusion: float = 0.0  # C, m
    tracking_uncertainty: float = 0.01  # Z_d, m
    robot_uncertainty: float = 0.01  # Z_r, m
    slowdown_band: float = 0.05  # m
    stop_category: int = 2  # 1 or 2 (IEC 60204-1)
    assumed_approach_speed: float = 0.0  # v_h is at least this, m/s (0: the measured speed)

    def __post_init__(self):
        for field in dc.fields(self):
            value = getattr(self, field.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SeparationParameters.{field.name} must be >= 0, got {value}")
        if self.braking_time <= 0 or self.top_speed <= 0:
            raise ValueError("SeparationParameters: braking_time and top_speed must be > 0")
        if self.stop_category not in (1, 2):
            raise ValueError(
                f"SeparationParameters.stop_category must be 1 or 2, got {self.stop_category}"
            )

    @property
    def deceleration(self) -> float:
        """The braking deceleration a, m/s^2."""
        return self.top_speed / self.braking_time

    @property
    def margins(self) -> float:
        """C + Z_d + Z_r, m."""
        return self.intrusion + self.tracking_uncertainty + self.robot_uncertainty


def stopping_time(robot_speed: float, p: SeparationParameters) -> float:
    """T_s from ``robot_speed`` (m/s), s."""
    return p.braking_delay + max(robot_speed, 0.0) / p.deceleration


def stopping_distance(robot_speed: float, p: SeparationParameters) -> float:
    """S_s from ``robot_speed`` (m/s), m."""
    v = max(robot_speed, 0.0)
    return v * p.braking_delay + v * v / (2.0 * p.deceleration)


def protective_distance(hand_speed: float, robot_speed: float, p: SeparationParameters) -> float:
    """S_p for a body part approaching at ``hand_speed`` and the robot at ``robot_speed``, m."""
    v_h, v_r = max(float(hand_speed), 0.0), max(float(robot_speed), 0.0)
    return (
        v_h * (p.reaction_time + stopping_time(v_r, p))
        + v_r * p.reaction_time
        + stopping_distance(v_r, p)
        + p.margins
    )


def allowed_speed(
    separation: float, hand_speed: float, p: SeparationParameters, lag: float = 0.0
) -> float:
    """The largest robot speed v in [0, top_speed] with

        S_p(v) + (v + v_h) lag + band v / top_speed <= separation

    (0 when not even a still robot's S_p fits), m/s. ``lag`` is the time from this decision to
    the robot's braking (the monitor's period and the braking delay), over which both keep
    moving; the slow-down band is the full ``slowdown_band`` at the top speed and shrinks with
    the speed, so a robot slowing down near a still person creeps up to S_p itself rather than
    stopping a band short of it.

    The left side is A + B v + v^2 / (2 a) in v; this solves it."""
    v_h = max(float(hand_speed), 0.0)
    room = separation - v_h * (p.reaction_time + p.braking_delay + lag) - p.margins
    if room <= 0.0:
        return 0.0
    a = p.deceleration
    b = v_h / a + p.reaction_time + p.braking_delay + lag + p.slowdown_band / p.top_speed
    v = a * (math.sqrt(b * b + 2.0 * room / a) - b)
    return min(v, p.top_speed)


def approach_speed(velocity: np.ndarray, direction: np.ndarray) -> float:
    """The component of ``velocity`` along the unit ``direction`` towards the robot, >= 0."""
    return max(float(np.dot(velocity, direction)), 0.0)


def _point_velocity(poses, velocities, body: int, p_W: np.ndarray) -> np.ndarray:
    """World velocity of the point ``p_W`` fixed on body ``body``."""
    V = velocities[body]
    rx, ry, rz = p_W - poses[body].translation()
    wx, wy, wz = V.rotational()
    return V.translational() + np.array([wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx])


def bounding_radius(shape) -> float:
    """Radius of a sphere about the shape's frame origin that contains it (inf if unknown)."""
    if isinstance(shape, Sphere):
        return shape.radius()
    if isinstance(shape, Box):
        return 0.5 * float(np.linalg.norm(shape.size()))
    if isinstance(shape, Capsule):
        return 0.5 * shape.length() + shape.radius()
    if isinstance(shape, Cylinder):
        return math.hypot(0.5 * shape.length(), shape.radius())
    if isinstance(shape, Ellipsoid):
        return max(shape.a(), shape.b(), shape.c())
    return math.inf


@dc.dataclass
class SafetyLog:
    """The run's safety figures, read from a Context by :meth:`SpeedSeparationMonitor.read`."""

    violations: int  # ticks with the robot moving nearer than S_p
    unbraked: int  # of those, ticks where the monitor had allowed the robot's speed
    min_separation: float | None  # smallest surface separation, m (None: no tick)
    min_moving_separation: float | None  # the same while the robot moves (None: it never did)
    slowed_share: float  # share of ticks with 0 < scale < 1
    stopped_share: float  # share of ticks with scale 0
    ticks: int


# State layout.
(_SCALE, _SEPARATION, _PROTECTIVE, _LATCHED, _TICKS, _VIOLATIONS, _MIN_SEPARATION, _SLOWED,
 _STOPPED, _UNBRAKED, _MIN_MOVING) = range(11)  # fmt: skip
_SIZE = 11


class SpeedSeparationMonitor(LeafSystem):
    """The speed scale from the person's and the robot's surfaces (module docstring).

    Args:
        person: (geometry id, body index) of each monitored person geometry.
        robot: (geometry id, body index) of each robot geometry.
        tcp: (body index, the tcp's position in that body) for the robot's speed.
        params: :class:`SeparationParameters`.
        period: update period, s (the controller's).
    """

    def __init__(
        self,
        person: Sequence,
        robot: Sequence,
        tcp: tuple,
        params: SeparationParameters = SeparationParameters(),  # noqa: B008 (frozen dataclass)
        period: float = 0.01,
    ):
        super().__init__()
        if not person or not robot:
            raise ValueError("SpeedSeparationMonitor: needs person and robot geometries")
        if not period > 0:
            raise ValueError("SpeedSeparationMonitor: the period must be positive")
        self._params = params
        self._lag = period + params.braking_delay
        self._radius = None  # bounding radii per geometry, from the first query (shapes are fixed)
        self._person = [(g, int(b)) for g, b in person]
        self._robot = [(g, int(b)) for g, b in robot]
        self._tcp_body, self._p_BT = int(tcp[0]), np.asarray(tcp[1], dtype=float)
        self._query = self.DeclareAbstractInputPort(
            "query_object", AbstractValue.Make(QueryObject())
        )
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        self._commanded = self.DeclareVectorInputPort("robot_speed", 1)
        initial = np.zeros(_SIZE)
        initial[_SCALE] = 1.0
        initial[_SEPARATION] = np.inf
        initial[_PROTECTIVE] = protective_distance(0.0, 0.0, params)
        initial[_MIN_SEPARATION] = initial[_MIN_MOVING] = np.inf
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

    def read(self, context) -> SafetyLog:
        x = self._x(context)
        ticks = int(x[_TICKS])
        return SafetyLog(
            violations=int(x[_VIOLATIONS]),
            unbraked=int(x[_UNBRAKED]),
            min_separation=float(x[_MIN_SEPARATION]) if ticks else None,
            min_moving_separation=(
                float(x[_MIN_MOVING]) if math.isfinite(x[_MIN_MOVING]) else None
            ),
            slowed_share=float(x[_SLOWED]) / ticks if ticks else 0.0,
            stopped_share=float(x[_STOPPED]) / ticks if ticks else 0.0,
            ticks=ticks,
        )

    def robot_speed(self, poses, velocities) -> float:
        """The TCP's measured speed, m/s."""
        X = poses[self._tcp_body]
        p = X.multiply(self._p_BT)
        v = _point_velocity(poses, velocities, self._tcp_body, p)
        return math.sqrt(v.dot(v))

    def _bounds(self, query) -> None:
        """Each geometry's bounding-sphere radius about its frame's origin, from its shape."""
        inspector = query.inspector()
        self._radius = {}
        for g, _ in self._person + self._robot:
            self._radius[g] = bounding_radius(inspector.GetShape(g))
        self._person_r = np.array([self._radius[g] for g, _ in self._person])
        self._robot_r = np.array([self._radius[g] for g, _ in self._robot])

    def nearest(self, query) -> list[tuple]:
        """Per person geometry: (separation, witness on the person, unit direction to the
        robot), from SceneGraph's signed distances to the robot's geometries. Bounding spheres
        order the pairs and skip those that cannot be nearer than the nearest found (their
        centre distance less the radii is a lower bound on the signed distance)."""
        if self._radius is None:
            self._bounds(query)
        poses_p = [query.GetPoseInWorld(g) for g, _ in self._person]
        centres_p = np.array([X.translation() for X in poses_p])
        centres_r = np.array([query.GetPoseInWorld(g).translation() for g, _ in self._robot])
        gaps = np.linalg.norm(centres_p[:, None, :] - centres_r[None, :, :], axis=2)
        lower = gaps - self._person_r[:, None] - self._robot_r[None, :]
        out = []
        for i, (g_person, _) in enumerate(self._person):
            best = None
            for j in np.argsort(lower[i]):
                if best is not None and lower[i, j] >= best.distance:
                    break
                pair = query.ComputeSignedDistancePairClosestPoints(g_person, self._robot[j][0])
                if best is None or pair.distance < best.distance:
                    best = pair
            # nhat_BA_W points out of B towards A; the person's geometry is A or B.
            if best.id_A == g_person:
                p_P = poses_p[i].multiply(best.p_ACa)
                n = -np.asarray(best.nhat_BA_W)
            else:
                p_P = poses_p[i].multiply(best.p_BCb)
                n = np.asarray(best.nhat_BA_W)
            out.append((best.distance, p_P, n))
        return out

    def _update(self, context, discrete_state):
        x = self._x(context).copy()
        p = self._params
        poses = self._poses.Eval(context)
        velocities = self._velocities.Eval(context)
        if self._commanded.HasValue(context):
            v_r = max(float(self._commanded.Eval(context)[0]), 0.0)
        else:
            v_r = self.robot_speed(poses, velocities)
        allowed = p.top_speed
        separation, protective, worst = math.inf, x[_PROTECTIVE], math.inf
        violation = False
        for (d, p_A, n), (_, body) in zip(
            self.nearest(self._query.Eval(context)), self._person, strict=True
        ):
            v_h = approach_speed(_point_velocity(poses, velocities, body, p_A), n)
            v_h = max(v_h, p.assumed_approach_speed)
            allowed = min(allowed, allowed_speed(d, v_h, p, self._lag))
            s_p = protective_distance(v_h, v_r, p)
            separation = min(separation, d)
            if d - s_p < worst:
                worst, protective = d - s_p, s_p
            violation |= d < s_p
        scale = allowed / p.top_speed
        if p.stop_category == 1:  # drives off after a stop: resume only at full clearance
            if scale <= 0.0:
                x[_LATCHED] = 1.0
            elif scale >= 1.0:
                x[_LATCHED] = 0.0
            if x[_LATCHED] > 0.5:
                scale = 0.0
        violation = violation and v_r > MOVING_SPEED
        # Unbraked: the speed the last tick allowed (what the robot was told) was not below the
        # robot's, so no slowing down was under way.
        unbraked = violation and x[_SCALE] * p.top_speed >= v_r - MOVING_SPEED
        x[_SCALE], x[_SEPARATION], x[_PROTECTIVE] = scale, separation, protective
        x[_TICKS] += 1
        x[_VIOLATIONS] += violation
        x[_UNBRAKED] += unbraked
        x[_MIN_SEPARATION] = min(x[_MIN_SEPARATION], separation)
        if v_r > MOVING_SPEED:
            x[_MIN_MOVING] = min(x[_MIN_MOVING], separation)
        x[_SLOWED] += 0.0 < scale < 1.0
        x[_STOPPED] += scale <= 0.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
