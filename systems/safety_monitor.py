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
the signed distance and witness points of (person geometry, robot geometry) pairs: the person's
hand, forearm, upper arm, torso and head against the robot's links and gripper. Each pair gets
its own ``v_h``: the velocity of the person's witness point (from its body's spatial velocity)
along the direction between the pair's witness points, 0 when it moves away; checked pair by
pair, so the nearest robot geometry changing does not make a body part's speed jump. Pairs
whose bounding spheres are too far apart to matter even at the fastest approach the body part
allows are skipped. The robot's ``v_r`` is its commanded TCP speed (the ``robot_speed`` input,
from the controller), or, where that is not connected, the TCP's measured speed (the gripper
body's spatial velocity at the tcp). The commanded speed is the robot's own motion: a stopped
robot that a hand pushes aside is not moving in the sense of the rule.

Violations (ISO/TS 15066, 5.5.4: S_p(t0) is the separation at which a protective stop must be
*initiated*) are judged on the robot's current state: with no braking asked, the full S_p at
the measured speeds; with braking asked ``e`` s ago (the speed the monitor told the robot below
its speed since then), only what is left of that stop, :func:`protective_distance` with
``elapsed = e``: the rest of T_r + t_b at the robot's present speed, then its braking from it.
A violation is a tick where the robot moves (TCP faster than ``MOVING_SPEED``) and some pair is
nearer than that (``v_h`` at least ``assumed_approach_speed``).

The speed scale output is ``allowed / top_speed`` where the allowed speed is the largest TCP
speed whose full S_p, for every pair, fits in its separation one period ahead (less the
closing speed times the period: the robot acts on the decision a period later) less a slow-down
band (``slowdown_band`` at the top speed, shrinking with the speed; :func:`allowed_speed`), for
an approach speed extrapolated with its measured acceleration (:func:`speed_bound`; the rise
of its signed approach speed, :func:`closing_speed`, so a part slowing down as it moves away
counts as turning back), so a body part speeding up while the stop is under way is covered
(for the arm, ``limbs``, at least ``presumed_acceleration``). Near the robot a body part's speed towards it can rise to its
whole speed within the stop (the part turns, or the witness points move over the surfaces as
it moves past): for a pair nearer than the S_p of a body part at ISO 13855's hand speed
(:data:`HAND_APPROACH_SPEED`, at the robot's speed), the stop is sized for at least the person's
witness point's whole speed, extrapolated with its measured acceleration. A slow robot needs less separation, so the robot slows down as the person comes near and stops (scale 0) only when even a still
robot's S_p does not fit. With ``stop_category`` 1 the drives are switched off after such a stop
and the robot resumes only once the full speed is allowed again; with 2 it resumes as soon as
some speed is.

The monitor also keeps the run's safety figures in its state (:meth:`read`): the violations, and
of those the unbraked ones (no braking asked), the minimum surface separation (over all ticks,
and over the ticks the robot moves), and the shares of ticks slowed (0 < scale < 1) and stopped
(scale 0).

Outputs are read from the state the last periodic update wrote (one period of delay, part of the
reaction time). The numerical core is :func:`protective_distance`, :func:`allowed_speed`,
:func:`speed_bound`, :func:`stopping_distance`, :func:`stopping_time` and
:func:`closing_speed`; the LeafSystem only wraps them.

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

#: ISO 13855:2010's approach speed of a hand or arm (K = 2000 mm/s, for separations up to
#: 500 mm), m/s: the extrapolated approach speed is not raised beyond it.
HAND_APPROACH_SPEED = 2.0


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
    acceleration_horizon: float = 0.15  # a stop's v_h: the measured one extrapolated this long, s
    presumed_acceleration: float = 3.0  # the extrapolation's acceleration is at least this, m/s^2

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


def protective_distance(
    hand_speed: float, robot_speed: float, p: SeparationParameters, elapsed: float = 0.0
) -> float:
    """S_p for a body part approaching at ``hand_speed`` and the robot at ``robot_speed``, m.

    ``elapsed`` is the time since the robot was asked to brake (0: no stop under way, the full
    S_p at which a stop must be initiated). A stop under way has only the rest of its reaction
    and braking delay ``max(T_r + t_b - elapsed, 0)`` left, during which the robot is taken to
    keep ``robot_speed``, and then the braking from ``robot_speed`` (ISO/TS 15066 eq. 1 from the
    robot's current state):

        S_p = v_h (D + v_r / a) + v_r D + v_r^2 / (2 a) + C + Z_d + Z_r,  D = max(T_r + t_b - e, 0)

    which at ``elapsed`` 0 is S_h + S_r + S_s + C + Z_d + Z_r of the module docstring."""
    v_h, v_r = max(float(hand_speed), 0.0), max(float(robot_speed), 0.0)
    delay = max(p.reaction_time + p.braking_delay - max(float(elapsed), 0.0), 0.0)
    braking = v_r / p.deceleration
    return v_h * (delay + braking) + v_r * delay + 0.5 * v_r * braking + p.margins


def speed_bound(
    hand_speed: float, acceleration: float, p: SeparationParameters, limb: bool = True
) -> float:
    """The approach speed a stop is sized for, m/s: the measured ``hand_speed`` extrapolated
    with its measured ``acceleration`` (its positive part; for a ``limb``, at least
    ``presumed_acceleration``, so a still hand counts as starting a reach) over
    ``acceleration_horizon``, so a body part speeding up towards the robot is covered while the
    stop is under way; not raised past :data:`HAND_APPROACH_SPEED` (a faster measured speed is
    kept), and at least ``assumed_approach_speed``."""
    v = max(float(hand_speed), 0.0)
    floor = p.presumed_acceleration if limb else 0.0
    rise = max(float(acceleration), floor, 0.0) * p.acceleration_horizon
    return max(min(v + rise, max(v, HAND_APPROACH_SPEED)), p.assumed_approach_speed)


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


def _speed_bound_array(v, rate, limb, p: SeparationParameters) -> np.ndarray:
    """:func:`speed_bound` over arrays (``limb`` boolean), for the pruning bounds."""
    v = np.maximum(v, 0.0)
    rise = np.maximum(np.maximum(rate, np.where(limb, p.presumed_acceleration, 0.0)), 0.0)
    bound = np.minimum(v + rise * p.acceleration_horizon, np.maximum(v, HAND_APPROACH_SPEED))
    return np.maximum(bound, p.assumed_approach_speed)


def _allowed_speed_array(separation, hand_speed, p: SeparationParameters) -> np.ndarray:
    """:func:`allowed_speed` (no lag) over arrays, for the pruning bounds."""
    v_h = np.maximum(hand_speed, 0.0)
    room = separation - v_h * (p.reaction_time + p.braking_delay) - p.margins
    a = p.deceleration
    b = v_h / a + p.reaction_time + p.braking_delay + p.slowdown_band / p.top_speed
    v = a * (np.sqrt(b * b + 2.0 * np.maximum(room, 0.0) / a) - b)
    return np.where(room > 0.0, np.minimum(v, p.top_speed), 0.0)


def closing_speed(velocity: np.ndarray, direction: np.ndarray) -> float:
    """The component of ``velocity`` along the unit ``direction`` towards the robot (< 0:
    moving away)."""
    return float(np.dot(velocity, direction))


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


# State layout; then each (person, robot) geometry pair's approach speed at the last tick (NaN:
# not evaluated), person-major; then the same pairs' whole speed of the person's witness point
# (NaN: not evaluated).
(_SCALE, _SEPARATION, _PROTECTIVE, _LATCHED, _TICKS, _VIOLATIONS, _MIN_SEPARATION, _SLOWED,
 _STOPPED, _UNBRAKED, _MIN_MOVING, _BRAKE_SINCE) = range(12)  # fmt: skip
_SIZE = 12


class SpeedSeparationMonitor(LeafSystem):
    """The speed scale from the person's and the robot's surfaces (module docstring).

    Args:
        person: (geometry id, body index) of each monitored person geometry.
        robot: (geometry id, body index) of each robot geometry.
        inspector: the SceneGraph's model inspector, for the geometries' shapes (their
            bounding spheres prune the pairs).
        tcp: (body index, the tcp's position in that body) for the robot's speed.
        params: :class:`SeparationParameters`.
        period: update period, s (the controller's).
        limbs: per person geometry, whether it is part of an arm (the hand, forearm, upper
            arm), whose approach gets ``presumed_acceleration`` (default: all).
    """

    def __init__(
        self,
        person: Sequence,
        robot: Sequence,
        inspector,
        tcp: tuple,
        params: SeparationParameters = SeparationParameters(),  # noqa: B008 (frozen dataclass)
        period: float = 0.01,
        limbs: Sequence[bool] | None = None,
    ):
        super().__init__()
        if not person or not robot:
            raise ValueError("SpeedSeparationMonitor: needs person and robot geometries")
        if not period > 0:
            raise ValueError("SpeedSeparationMonitor: the period must be positive")
        self._params = params
        self._period = period
        self._person = [(g, int(b)) for g, b in person]
        self._limbs = [True] * len(person) if limbs is None else [bool(v) for v in limbs]
        if len(self._limbs) != len(person):
            raise ValueError("SpeedSeparationMonitor: one limb flag per person geometry")
        self._limbs_array = np.array(self._limbs, dtype=bool)
        self._robot = [(g, int(b)) for g, b in robot]
        # Bounding-sphere radii about each geometry's frame origin (the shapes never change).
        self._person_r = np.array([bounding_radius(inspector.GetShape(g)) for g, _ in self._person])
        self._robot_r = np.array([bounding_radius(inspector.GetShape(g)) for g, _ in self._robot])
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
        initial = np.zeros(_SIZE + 2 * len(self._person) * len(self._robot))
        initial[_SIZE:] = np.nan
        initial[_BRAKE_SINCE] = -1.0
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

    def _pair_bounds(self, query) -> tuple[list, np.ndarray, np.ndarray]:
        """The person geometries' world poses and centres, and per (person, robot) pair a lower
        bound on its signed distance: the bounding spheres' centre distance less their radii."""
        poses_p = [query.GetPoseInWorld(g) for g, _ in self._person]
        centres_p = np.array([X.translation() for X in poses_p])
        centres_r = np.array([query.GetPoseInWorld(g).translation() for g, _ in self._robot])
        gaps = np.linalg.norm(centres_p[:, None, :] - centres_r[None, :, :], axis=2)
        return poses_p, centres_p, gaps - self._person_r[:, None] - self._robot_r[None, :]

    def nearest(self, query) -> list[tuple]:
        """Per person geometry: (separation, witness on the person, unit direction to the
        robot), from SceneGraph's signed distances to the robot's geometries. Bounding spheres
        order the pairs and skip those that cannot be nearer than the nearest found (their
        centre distance less the radii is a lower bound on the signed distance)."""
        poses_p, _, lower = self._pair_bounds(query)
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
        t = context.get_time()
        poses = self._poses.Eval(context)
        velocities = self._velocities.Eval(context)
        if self._commanded.HasValue(context):
            v_r = max(float(self._commanded.Eval(context)[0]), 0.0)
        else:
            v_r = self.robot_speed(poses, velocities)
        # A robot faster than the cap the last decision told it is braking since that decision
        # (it acts on it this period).
        if x[_BRAKE_SINCE] < 0.0 and x[_SCALE] * p.top_speed < v_r - MOVING_SPEED:
            x[_BRAKE_SINCE] = t - self._period
        # The robot's current state for the violation check: a braking request under way since
        # x[_BRAKE_SINCE] has used up that much of its reaction time and braking delay.
        elapsed = t - x[_BRAKE_SINCE] if x[_BRAKE_SINCE] >= 0.0 else 0.0
        query = self._query.Eval(context)
        allowed = p.top_speed
        separation, protective, worst = math.inf, x[_PROTECTIVE], math.inf
        violation = False
        n_robot = len(self._robot)
        n_pairs = len(self._person) * n_robot
        previous = x[_SIZE : _SIZE + n_pairs].reshape(len(self._person), n_robot)
        previous_whole = x[_SIZE + n_pairs :].reshape(previous.shape)
        current = np.full_like(previous, np.nan)
        current_whole = np.full_like(previous, np.nan)
        # Nearer than a hand at ISO 13855's speed needs, an arm may turn its whole speed towards
        # the robot within the stop.
        near = protective_distance(HAND_APPROACH_SPEED, v_r, p)
        poses_p, centres_p, lower = self._pair_bounds(query)
        # Bounds per pair from the fastest approach each person geometry allows (no point of
        # it moves faster than its centre plus |w| r): its S_p and its allowed speed at the
        # pair's bounding-sphere gap, a lower bound on the pair's distance.
        v_top = np.array(
            [
                np.linalg.norm(_point_velocity(poses, velocities, b, c))
                + np.linalg.norm(velocities[b].rotational()) * r
                for (_, b), c, r in zip(self._person, centres_p, self._person_r, strict=True)
            ]
        )
        s_0 = protective_distance(0.0, v_r, p, elapsed)
        per_speed = protective_distance(1.0, v_r, p, elapsed) - s_0  # S_p is linear in v_h
        top_sp = (s_0 + per_speed * np.maximum(v_top, p.assumed_approach_speed)).tolist()
        rate = np.where(np.isnan(previous), 0.0, (v_top[:, None] - previous) / self._period)
        v_fast = _speed_bound_array(v_top[:, None], rate, self._limbs_array[:, None], p)
        top_allowed = _allowed_speed_array(lower - (v_fast + v_r) * self._period, v_fast, p)
        top_allowed = top_allowed.ravel().tolist()
        gap_list = lower.ravel().tolist()
        for k in np.argsort(lower, axis=None).tolist():
            i, j = divmod(k, n_robot)
            gap = gap_list[k]
            if gap >= separation and gap >= top_sp[i] and top_allowed[k] >= allowed:
                continue  # can neither be the nearest, nor violate, nor lower the speed
            g_person, body = self._person[i]
            pair = query.ComputeSignedDistancePairClosestPoints(g_person, self._robot[j][0])
            # nhat_BA_W points out of B towards A; the person's geometry is A or B.
            if pair.id_A == g_person:
                p_P, n = poses_p[i].multiply(pair.p_ACa), -np.asarray(pair.nhat_BA_W)
            else:
                p_P, n = poses_p[i].multiply(pair.p_BCb), np.asarray(pair.nhat_BA_W)
            d = pair.distance
            separation = min(separation, d)
            # The body part's speed towards this robot geometry, each pair on its own, so the
            # nearest robot geometry changing does not make the speed jump.
            v_P = _point_velocity(poses, velocities, body, p_P)
            closing = closing_speed(v_P, n)
            v_h = max(closing, 0.0)
            s_p = protective_distance(max(v_h, p.assumed_approach_speed), v_r, p, elapsed)
            if d - s_p < worst:
                worst, protective = d - s_p, s_p
            violation |= d < s_p
            # The decision, for the robot's next period: S_p (full, as a new stop's) sized for
            # the extrapolated approach speed must fit the separation one period ahead.
            # The rise of the signed approach speed: a part slowing down as it moves away may
            # be about to turn back.
            last = previous[i, j]
            a_h = 0.0 if math.isnan(last) else (closing - last) / self._period
            v_b = speed_bound(v_h, a_h, p, self._limbs[i])
            whole = math.sqrt(float(v_P.dot(v_P)))
            current_whole[i, j] = whole
            if d < near:
                last = previous_whole[i, j]
                a_w = 0.0 if math.isnan(last) else (whole - last) / self._period
                # A still arm's presumed start is in v_b already: here the measured rise.
                v_b = max(v_b, speed_bound(whole, a_w, p, limb=False))
            allowed = min(allowed, allowed_speed(d - (v_b + v_r) * self._period, v_b, p))
            current[i, j] = closing
        x[_SIZE : _SIZE + n_pairs] = current.ravel()
        x[_SIZE + n_pairs :] = current_whole.ravel()
        scale = allowed / p.top_speed
        if p.stop_category == 1:  # drives off after a stop: resume only at full clearance
            if scale <= 0.0:
                x[_LATCHED] = 1.0
            elif scale >= 1.0:
                x[_LATCHED] = 0.0
            if x[_LATCHED] > 0.5:
                scale = 0.0
        violation = violation and v_r > MOVING_SPEED
        # Unbraked: no braking request was under way.
        unbraked = violation and x[_BRAKE_SINCE] < 0.0
        # A braking request starts when the speed told to the robot falls below its speed and
        # lasts while it stays below.
        if scale * p.top_speed < v_r - MOVING_SPEED:
            if x[_BRAKE_SINCE] < 0.0:
                x[_BRAKE_SINCE] = t
        else:
            x[_BRAKE_SINCE] = -1.0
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
