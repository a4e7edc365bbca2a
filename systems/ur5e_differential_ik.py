"""The robot's pick-and-place controller: task commands become tool-down Cartesian segments,
tracked by Drake's differential inverse kinematics, sent to the plant's joint PD.

A cycle for one cube is a fixed sequence of straight TCP segments, each started and ended at rest:

==============  =========  =================================================================
 mode           phase      what the TCP does
==============  =========  =================================================================
 to pre-grasp   reach      from home to ``pre_grasp_height`` above the cube, turning the
                           tool's yaw to the cube's (modulo 90 degrees)
 descend        reach      down to the cube's centre
 close          grasp      holds still: grasp command, wait until the attachment holds the
                           cube, and ``grasp_dwell`` (the soft fingers closing)
 lift           transport  straight up to the transit height (the held cube clears the rim)
 hold           transport  waits there, holding, after ``PICK`` until ``PICK_AND_PLACE``
 to box         transport  at the transit height to above a free slot in the box, turning
                           the cube square to the box
 lower          transport  down into the slot, the cube ``drop_height`` above its resting place
 open           release    release command, wait until the attachment lets go, ``release_dwell``
 rise           retreat    straight up to the transit height
 home           retreat    back to the home TCP pose; then idle
==============  =========  =================================================================

The box holds one layer of box-aligned cubes on a square grid (4 x 4 for 4.5 cm cubes in the
default 26 cm box, see :meth:`~systems.packing_task.BoxRegion.slots`); the robot fills the free
slot nearest its base first (a slot is free when no cube lies in it, see
:func:`~systems.packing_task.free_slot`).

Along a segment the progress follows an online trapezoidal profile: it accelerates at
``tcp_acceleration`` up to ``tcp_speed`` and brakes so it stops exactly at the end. The
``speed_scale`` input (the safety rule of :mod:`systems.safety_monitor`) caps the path speed at
``scale * tcp_speed``. When the cap falls below the current speed the robot stops or slows the
way its braking model says: it keeps its speed for ``braking_delay`` s, then decelerates at
``braking_deceleration`` along its path (a category 1 or 2 stop keeps the path, IEC 60204-1)
down to the cap, so a stop from speed v covers ``v t_b + v^2 / (2 a)``. When the cap rises the
same segment continues, re-accelerating at ``tcp_acceleration``. The top speed is also lowered, every
period, to what the joints can follow within ``joint_speed_margin`` of their speed limits (from
the arm's Jacobian along the segment), so near the base, where the pan joint limits the TCP,
the profile slows down smoothly instead of the IK clipping the motion. A yaw turn of 1 rad counts as
``yaw_path_length`` m of path, so a short segment with a large turn still takes its time. The tool
points straight down throughout.

Every control period Drake's ``DoDifferentialInverseKinematics`` (pose form, on an arm-only
plant: the UR5e and its gripper welded at the scene's base pose) turns the next TCP target pose
into joint velocities under the joint position and velocity limits; the commanded joints integrate
them. The desired state output is ``[q, v]`` with ``q`` interpolated linearly in time between
control updates, so the plant's stiff PD sees a continuous reference. The commanded TCP's
catch-up step is capped at the scaled ``tcp_speed`` too, so the TCP never exceeds it.

The numerical core is :class:`ArmKinematics` (FK and one differential-IK step) and
:class:`PickPlaceController` (the state machine on a plain numpy state vector); the LeafSystem
:class:`Ur5eDifferentialIk` only wraps them. Codes are in :mod:`systems.packing_task`.

.. pydrake_system::
    name: Ur5eDifferentialIk
    input_ports:
    - task_command      (2: [action, cube], codes in systems.packing_task)
    - cube_poses        (4 N: per cube [x, y, z, yaw] in world, the true poses)
    - robot_state       (12: measured [q, v]; read at initialisation)
    - robot_attached    (1: the cube the attachment holds for the robot, or -1)
    - speed_scale       (1: in [0, 1]; 1 when not connected)
    output_ports:
    - desired_state     (12: [q_d, v_d] for the plant's PD)
    - grasp_command     (1: cube index to hold, or -1; to the attachment's robot_grasp)
    - status            (6: the agent status of systems.packing_task)
    - tcp_speed         (1: the commanded path speed, m/s; 0 at rest)
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from models import ur5e_model
from systems import packing_task as task
from systems.rates import CONTROL_PERIOD

# Controller modes (finer than the task phases).
(
    M_IDLE,
    M_TO_PREGRASP,
    M_DESCEND,
    M_CLOSE,
    M_LIFT,
    M_HOLD,
    M_TO_BOX,
    M_LOWER,
    M_OPEN,
    M_RISE,
    M_HOME,
) = range(11)
MODE_NAMES = (
    "idle",
    "to_pregrasp",
    "descend",
    "close",
    "lift",
    "hold",
    "to_box",
    "lower",
    "open",
    "rise",
    "home",
)
MODE_PHASE = (
    task.IDLE,
    task.REACH,
    task.REACH,
    task.GRASP,
    task.TRANSPORT,
    task.TRANSPORT,
    task.TRANSPORT,
    task.TRANSPORT,
    task.RELEASE,
    task.RETREAT,
    task.RETREAT,
)
_SEGMENT_MODES = frozenset({M_TO_PREGRASP, M_DESCEND, M_LIFT, M_TO_BOX, M_LOWER, M_RISE, M_HOME})
_BEFORE_GRASP = frozenset({M_TO_PREGRASP, M_DESCEND, M_CLOSE})
_CARRYING = frozenset({M_LIFT, M_HOLD, M_TO_BOX, M_LOWER})
_QUARTER = math.pi / 2
# The profile plans at this share of tcp_speed; the rest is headroom for the IK to correct its
# linearisation error each step without the TCP ever exceeding tcp_speed.
_PLAN_SHARE = 0.98
# A TCP step (m) and turn (rad) below which the arm is on its target: zero joint velocities,
# without solving the IK's QP (what it would return, to rounding).
_STILL = 1e-6

# Layout of the controller's state vector.
_Q = slice(0, 6)  # commanded joints at the last update
_V = slice(6, 12)  # commanded joint velocities since the last update
_P0 = slice(12, 15)  # segment start (TCP position)
_P1 = slice(15, 18)  # segment end
(
    _T_UPDATE,  # time of the last update
    _MODE,
    _CUBE,  # the cycle's cube, -1 when idle
    _SLOT,  # the box slot chosen for it, -1 none
    _S,  # progress along the segment (effective length units)
    _SDOT,
    _YAW0,  # tool yaw at the segment's start
    _YAW1,  # tool yaw at its end
    _MODE_START,
    _PHASE_START,
    _GRASP,  # the grasp command sent to the attachment
    _PLACE_ALLOWED,  # 1 once PICK_AND_PLACE was received for this cycle
    _LAST_ACTION,  # the last accepted command
    _LAST_CUBE,
    _ARRIVE_T,  # when the progress reached the segment's end, -1 before
    _SCALE,  # the speed scale of the last update
    _BRAKE_T,  # when the cap fell below the path speed (the stop's start), -1 none
) = range(18, 35)
STATE_SIZE = 35


@dc.dataclass(frozen=True)
class MotionLimits:
    """How the robot moves. A run fills the speeds and dwells from its scenario's robot section,
    whose defaults (these) are calibrated to the paper's 4.03 s per cube; the rest are the
    controller's own."""

    tcp_speed: float = 1.0  # top TCP speed along a segment, m/s
    tcp_acceleration: float = 4.5  # TCP acceleration and braking, m/s^2
    grasp_dwell: float = 0.2  # the soft gripper closing, s
    release_dwell: float = 0.15  # the soft gripper opening, s
    grasp_timeout: float = 1.0  # give the cube up when no grasp closes within this, s
    pre_grasp_height: float = 0.10  # TCP above the cube centre before descending, m
    rim_clearance: float = 0.03  # held cube's bottom above the box rim in transit, m
    drop_height: float = 0.01  # held cube's bottom above its resting place at release, m
    yaw_path_length: float = 0.15  # path length one radian of tool yaw counts as, m/rad
    arrive_tolerance: float = 0.002  # commanded TCP this close to a segment's end to finish, m
    arrive_yaw_tolerance: float = 0.02  # and its yaw this close, rad
    settle_timeout: float = 0.5  # leave a segment's end anyway after this long, s
    joint_speed_margin: float = 0.8  # plan within this share of the joint speed limits
    braking_deceleration: float = 5.0  # a protective stop's deceleration along the path, m/s^2
    braking_delay: float = 0.024  # from the stop asked to braking, s


def wrap_angle(a: float) -> float:
    """``a`` wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def nearest_equivalent(angle: float, reference: float, period: float = _QUARTER) -> float:
    """The angle ``angle + k * period`` nearest to ``reference`` (a cube's yaw repeats every
    90 degrees)."""
    return reference + ((angle - reference + period / 2) % period - period / 2)


_TOOL_DOWN = RotationMatrix.MakeXRotation(math.pi)  # tool z along world -z, tool x along world x


def tool_down_rotation(yaw: float) -> RotationMatrix:
    """Tool z along world -z, tool x at heading ``yaw`` about world z."""
    return RotationMatrix.MakeZRotation(yaw).multiply(_TOOL_DOWN)


def tool_yaw(R: RotationMatrix) -> float:
    """The heading of the tool's x axis about world z."""
    m = R.matrix()
    return math.atan2(m[1, 0], m[0, 0])


class ArmKinematics:
    """The arm-only plant (UR5e + gripper, base welded at ``X_W_base``) and one diff-IK step.

    Its plant context is scratch space: every call sets the positions it uses first (unless they
    are already those, which keeps Drake's cached kinematics), so one instance serves any number
    of simulation contexts.
    """

    def __init__(self, X_W_base: RigidTransform, home: np.ndarray, time_step: float):
        self.plant = MultibodyPlant(0.0)
        _, gripper = ur5e_model.add_ur5e_with_gripper(self.plant, X_W_base)
        self.plant.Finalize()
        self._context = self.plant.CreateDefaultContext()
        self._q = np.full(self.plant.num_positions(), np.nan)  # the scratch context's joints
        self.tcp = self.plant.GetFrameByName("tcp", gripper)
        self.lower = np.asarray(ur5e_model.UR5E_POSITION_LOWER)
        self.upper = np.asarray(ur5e_model.UR5E_POSITION_UPPER)
        self.velocity_limit = np.asarray(ur5e_model.UR5E_VELOCITY_LIMITS)
        self.time_step = time_step
        p = DifferentialInverseKinematicsParameters(6, 6)
        p.set_time_step(time_step)
        p.set_joint_position_limits((self.lower, self.upper))
        p.set_joint_velocity_limits((-self.velocity_limit, self.velocity_limit))
        p.set_nominal_joint_position(np.asarray(home, dtype=float))
        self.parameters = p

    def _set_positions(self, q: np.ndarray) -> None:
        if not np.array_equal(q, self._q):
            self.plant.SetPositions(self._context, q)
            self._q = np.array(q, dtype=float)

    def tcp_pose(self, q: np.ndarray) -> RigidTransform:
        self._set_positions(q)
        return self.tcp.CalcPoseInWorld(self._context)

    def joint_rates(self, q: np.ndarray, twist_W: np.ndarray) -> np.ndarray:
        """Joint velocities that give the TCP the spatial velocity ``twist_W`` = [w; v]
        (world frame) at ``q``; large near a singularity."""
        self._set_positions(q)
        world = self.plant.world_frame()
        J = self.plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self.tcp, np.zeros(3), world, world
        )
        return np.linalg.lstsq(J, twist_W, rcond=1e-6)[0]

    def step(self, q: np.ndarray, p_target: np.ndarray, yaw_target: float) -> np.ndarray:
        """Joint velocities that take the TCP from its pose at ``q`` to ``p_target`` with the
        tool down at heading ``yaw_target`` in one time step (Drake's QP enforces the joint
        limits and keeps the twist's direction, slowing down if it must); zeros if it fails."""
        self._set_positions(q)
        X_des = RigidTransform(tool_down_rotation(yaw_target), p_target)
        result = DoDifferentialInverseKinematics(
            self.plant, self._context, X_des, self.tcp, self.parameters
        )
        if result.status == DifferentialInverseKinematicsStatus.kNoSolutionFound:
            return np.zeros(6)
        return np.asarray(result.joint_velocities).reshape(6)


def trapezoid_step(
    s: float,
    sdot: float,
    length: float,
    vmax: float,
    amax: float,
    dt: float,
    cap: float = math.inf,
    brake: float = math.inf,
) -> tuple[float, float]:
    """One step of an online trapezoidal profile along a path of ``length``.

    Accelerates towards ``vmax`` at ``amax`` and brakes at ``amax`` so that it stops at the end
    (the braking speed is the exact one for steps of ``dt``); after a drop of ``vmax`` the speed
    falls at ``amax``. Above the safety ``cap`` the speed falls towards it at ``brake`` (0: it
    keeps its speed, the braking delay). Returns the new progress and the speed over this step
    (0 once stopped).
    """
    remaining = max(length - s, 0.0)
    end_brake = amax * dt * (math.sqrt(0.25 + 2.0 * remaining / (amax * dt * dt)) - 0.5)
    target = min(max(vmax, 0.0), end_brake)
    sdot_new = max(min(max(target, sdot - amax * dt), sdot + amax * dt), 0.0)
    if sdot_new > cap:
        sdot_new = min(sdot_new, max(cap, sdot - brake * dt, 0.0))
    s_new = s + sdot_new * dt
    if s_new >= length - 1e-9:
        return length, min(sdot_new, remaining / dt)  # the speed of this last, short step
    return s_new, sdot_new


def segment_duration(length: float, vmax: float, amax: float) -> float:
    """Time a rest-to-rest trapezoidal move of ``length`` takes (continuous-time)."""
    if length * amax <= vmax * vmax:
        return 2.0 * math.sqrt(length / amax)
    return length / vmax + vmax / amax


class PickPlaceController:
    """The pick-and-place state machine on a plain state vector (no Drake framework needed).

    Args:
        kinematics: the arm's :class:`ArmKinematics`.
        home: the home posture (6 joint angles); the cycle ends at its TCP pose.
        box: the :class:`~systems.packing_task.BoxRegion`.
        cube_count: how many cubes there are (sizes the box's slots).
        cube_size: edge length of the cubes, m.
        limits: the :class:`MotionLimits`.
    """

    def __init__(
        self,
        kinematics: ArmKinematics,
        home: np.ndarray,
        box: task.BoxRegion,
        cube_count: int,
        cube_size: float,
        limits: MotionLimits,
    ):
        self.kin = kinematics
        self.home = np.asarray(home, dtype=float)
        X_home = kinematics.tcp_pose(self.home)
        self.p_home = X_home.translation().copy()
        self.yaw_home = tool_yaw(X_home.rotation())
        self.box = box
        self.cube_size = cube_size
        self.limits = limits
        self.dt = kinematics.time_step
        slots = box.slots(cube_size, cube_count)
        self.slots_per_layer = box.slots_per_side(cube_size) ** 2
        base_xy = (
            kinematics.plant.GetFrameByName("base_link")
            .CalcPoseInWorld(kinematics.plant.CreateDefaultContext())
            .translation()[:2]
        )
        # Within each layer, the slots nearest the robot's base come first.
        order = []
        for layer in range(len(slots) // self.slots_per_layer):
            idx = np.arange(layer * self.slots_per_layer, (layer + 1) * self.slots_per_layer)
            distance = np.linalg.norm(slots[idx, :2] - base_xy, axis=1)
            order.extend(idx[np.argsort(distance, kind="stable")])
        self.slots = slots[order]
        self.transit_z = box.rim_z + limits.rim_clearance + cube_size / 2

    # ------------------------------------------------------------------------------ state
    def initial_state(self, q: np.ndarray, t: float = 0.0) -> np.ndarray:
        """Idle at the commanded posture ``q`` at time ``t``."""
        x = np.zeros(STATE_SIZE)
        x[_Q] = q
        X = self.kin.tcp_pose(np.asarray(q, dtype=float))
        x[_P0] = x[_P1] = X.translation()
        x[_YAW0] = x[_YAW1] = tool_yaw(X.rotation())
        x[_T_UPDATE] = x[_MODE_START] = x[_PHASE_START] = t
        x[_MODE] = M_IDLE
        x[_CUBE] = x[_SLOT] = x[_GRASP] = x[_LAST_CUBE] = x[_ARRIVE_T] = -1
        x[_LAST_ACTION] = task.NONE
        x[_SCALE] = 1.0
        x[_BRAKE_T] = -1.0
        return x

    def desired_state(self, x: np.ndarray, t: float) -> np.ndarray:
        """``[q, v]`` at time ``t``: the commanded joints interpolated since the last update."""
        elapsed = min(max(t - x[_T_UPDATE], 0.0), self.dt)
        q = np.minimum(np.maximum(x[_Q] + x[_V] * elapsed, self.kin.lower), self.kin.upper)
        return np.concatenate([q, x[_V]])

    def status(self, x: np.ndarray, held: int) -> np.ndarray:
        """The agent status vector of :mod:`systems.packing_task`."""
        mode = int(x[_MODE])
        return task.agent_status(
            MODE_PHASE[mode], x[_CUBE], x[_PHASE_START], mode == M_IDLE, held, mode == M_HOLD
        )

    def mode(self, x: np.ndarray) -> str:
        return MODE_NAMES[int(x[_MODE])]

    def grasp_command(self, x: np.ndarray) -> int:
        return int(x[_GRASP])

    def tcp_speed(self, x: np.ndarray) -> float:
        """The commanded speed along the path (0 outside a segment), m/s."""
        return float(x[_SDOT]) if int(x[_MODE]) in _SEGMENT_MODES else 0.0

    # ----------------------------------------------------------------------------- update
    def update(
        self,
        x_old: np.ndarray,
        t: float,
        command: np.ndarray,
        cube_poses: np.ndarray,
        attached: int,
        scale: float,
    ) -> np.ndarray:
        """The state at time ``t`` (one control period after ``x_old``'s update time)."""
        x = x_old.copy()
        # The commanded joints at t: where the last update's velocity has taken them.
        elapsed = min(max(t - x[_T_UPDATE], 0.0), self.dt)
        x[_Q] = np.minimum(np.maximum(x[_Q] + x[_V] * elapsed, self.kin.lower), self.kin.upper)
        x[_T_UPDATE] = t
        poses = np.asarray(cube_poses, dtype=float).reshape(-1, 4)
        X_now = self.kin.tcp_pose(x[_Q])
        now = (X_now.translation().copy(), tool_yaw(X_now.rotation()))
        self._handle_command(x, t, command, poses, now, attached)
        self._advance_mode(x, t, poses, now, attached)
        scale = min(max(float(scale), 0.0), 1.0)
        x[_SCALE] = scale
        cap = scale * self.limits.tcp_speed
        if int(x[_MODE]) in _SEGMENT_MODES and cap < x[_SDOT] - 1e-12:
            if x[_BRAKE_T] < 0:
                x[_BRAKE_T] = t
        else:
            x[_BRAKE_T] = -1.0
        braking = x[_BRAKE_T] >= 0 and t - x[_BRAKE_T] >= self.limits.braking_delay - 1e-9
        x[_V] = self._motion(x, now, cap, self.limits.braking_deceleration if braking else 0.0)
        return x

    def _set_mode(self, x, t, mode, now=None, p_end=None, yaw_end=None):
        """Enters ``mode``; with ``p_end``, starts a segment from ``now`` (position, yaw)."""
        if MODE_PHASE[mode] != MODE_PHASE[int(x[_MODE])]:
            x[_PHASE_START] = t
        x[_MODE] = mode
        x[_MODE_START] = t
        if p_end is not None:
            x[_P0], x[_YAW0] = now
            x[_P1] = p_end
            x[_YAW1] = now[1] if yaw_end is None else yaw_end
            x[_S] = x[_SDOT] = 0.0
            x[_ARRIVE_T] = -1.0

    def _handle_command(self, x, t, command, poses, now, attached):
        action, cube = int(round(command[0])), int(round(command[1]))
        if action == x[_LAST_ACTION] and cube == x[_LAST_CUBE]:
            return
        mode = int(x[_MODE])
        if action == task.NONE:
            x[_LAST_ACTION], x[_LAST_CUBE] = task.NONE, -1
        elif mode == M_IDLE and action in (task.PICK, task.PICK_AND_PLACE):
            if not 0 <= cube < len(poses):
                return
            x[_LAST_ACTION], x[_LAST_CUBE] = action, cube
            x[_CUBE] = cube
            x[_SLOT] = -1
            x[_PLACE_ALLOWED] = 1.0 if action == task.PICK_AND_PLACE else 0.0
            pre = poses[cube, :3] + [0.0, 0.0, self.limits.pre_grasp_height]
            yaw = nearest_equivalent(poses[cube, 3], now[1])
            self._set_mode(x, t, M_TO_PREGRASP, now, pre, yaw)
        elif action == task.PICK_AND_PLACE and mode != M_IDLE and cube in (x[_CUBE], -1):
            x[_LAST_ACTION], x[_LAST_CUBE] = action, cube
            x[_PLACE_ALLOWED] = 1.0
        elif action == task.ABORT and mode in _BEFORE_GRASP and attached != x[_CUBE]:
            x[_LAST_ACTION], x[_LAST_CUBE] = action, cube
            self._retreat(x, t, now)

    def _retreat(self, x, t, now):
        """Gives the cycle up: let go, rise to the transit height, then home."""
        x[_GRASP] = -1
        p = now[0]
        self._set_mode(x, t, M_RISE, now, np.array([p[0], p[1], max(p[2], self.transit_z)]))

    def _arrived(self, x, t, now) -> bool:
        """The progress reached the segment's end and the commanded TCP is on it (or has
        tried for ``settle_timeout``)."""
        if x[_S] < self._effective_length(x) - 1e-9:
            return False
        if x[_ARRIVE_T] < 0:
            x[_ARRIVE_T] = t
        lim = self.limits
        close = (
            np.linalg.norm(now[0] - x[_P1]) <= lim.arrive_tolerance
            and abs(wrap_angle(now[1] - x[_YAW1])) <= lim.arrive_yaw_tolerance
        )
        return close or t - x[_ARRIVE_T] > lim.settle_timeout

    def _effective_length(self, x) -> float:
        return max(
            float(np.linalg.norm(x[_P1] - x[_P0])),
            abs(x[_YAW1] - x[_YAW0]) * self.limits.yaw_path_length,
        )

    def _advance_mode(self, x, t, poses, now, attached):
        mode = int(x[_MODE])
        cube = int(x[_CUBE])
        lim = self.limits
        p_now = now[0]
        if mode in _CARRYING and attached != cube:  # the cube was lost: give the cycle up
            self._retreat(x, t, now)
            return
        if mode in _SEGMENT_MODES and not self._arrived(x, t, now):
            return
        if mode == M_TO_PREGRASP:
            self._set_mode(x, t, M_DESCEND, now, poses[cube, :3].copy())
        elif mode == M_DESCEND:
            x[_GRASP] = cube
            self._set_mode(x, t, M_CLOSE)
        elif mode == M_CLOSE:
            if attached == cube and t - x[_MODE_START] >= lim.grasp_dwell - 1e-9:
                lift = np.array([p_now[0], p_now[1], self.transit_z])
                self._set_mode(x, t, M_LIFT, now, lift)
            elif t - x[_MODE_START] > lim.grasp_timeout:
                self._retreat(x, t, now)
        elif mode == M_LIFT or (mode == M_HOLD and x[_PLACE_ALLOWED] > 0.5):
            if x[_PLACE_ALLOWED] > 0.5:
                self._to_box(x, t, poses, now, cube)
            else:
                self._set_mode(x, t, M_HOLD)
        elif mode == M_TO_BOX:
            target = self._slot_position(int(x[_SLOT]))
            target[2] += lim.drop_height
            self._set_mode(x, t, M_LOWER, now, target)
        elif mode == M_LOWER:
            x[_GRASP] = -1
            self._set_mode(x, t, M_OPEN)
        elif mode == M_OPEN:
            if attached < 0 and t - x[_MODE_START] >= lim.release_dwell - 1e-9:
                rise = np.array([p_now[0], p_now[1], self.transit_z])
                self._set_mode(x, t, M_RISE, now, rise)
        elif mode == M_RISE:
            yaw = now[1] + wrap_angle(self.yaw_home - now[1])
            self._set_mode(x, t, M_HOME, now, self.p_home.copy(), yaw)
        elif mode == M_HOME:
            self._set_mode(x, t, M_IDLE)
            x[_CUBE] = x[_SLOT] = -1

    def _slot_position(self, slot: int) -> np.ndarray:
        if slot < 0:  # the box is full: let go over its centre, clear of the rim
            return np.array([*self.box.center, self.transit_z - self.limits.drop_height])
        return self.slots[slot].copy()

    def _to_box(self, x, t, poses, now, cube):
        """Starts the move over a free slot, turning the held cube square to the box."""
        others = np.delete(poses[:, :3], cube, axis=0)
        slot = task.free_slot(self.slots, others, self.cube_size, self.slots_per_layer)
        x[_SLOT] = -1 if slot is None else slot
        target = self._slot_position(int(x[_SLOT]))
        cube_yaw = poses[cube, 3]
        turn = nearest_equivalent(self.box.yaw, cube_yaw) - cube_yaw
        p_end = np.array([target[0], target[1], self.transit_z])
        self._set_mode(x, t, M_TO_BOX, now, p_end, now[1] + turn)

    def _feasible_speed(self, x, length: float) -> float:
        """The path speed at which the joints need ``joint_speed_margin`` of their limits here,
        so the profile slows down smoothly (at ``tcp_acceleration``) where the arm cannot
        follow, instead of the QP clipping the motion abruptly."""
        if length <= 1e-12:
            return math.inf
        twist = np.zeros(6)
        twist[2] = (x[_YAW1] - x[_YAW0]) / length
        twist[3:] = (x[_P1] - x[_P0]) / length
        rates = np.abs(self.kin.joint_rates(x[_Q], twist))
        ratio = float(np.max(rates / self.kin.velocity_limit))
        return self.limits.joint_speed_margin / ratio if ratio > 1e-12 else math.inf

    def _motion(self, x, now, cap, brake) -> np.ndarray:
        """Advances the path progress under the speed ``cap`` (braking at ``brake`` above it)
        and returns the joint velocities for this period."""
        lim = self.limits
        if int(x[_MODE]) in _SEGMENT_MODES:
            length = self._effective_length(x)
            vmax = _PLAN_SHARE * lim.tcp_speed
            if x[_S] < length:  # at the end the profile only stops: no speed limit needed
                vmax = min(vmax, self._feasible_speed(x, length))
            x[_S], x[_SDOT] = trapezoid_step(
                x[_S], x[_SDOT], length, vmax, lim.tcp_acceleration, self.dt, cap, brake
            )
            fraction = x[_S] / length if length > 1e-12 else 1.0
        else:
            x[_S] = x[_SDOT] = 0.0
            fraction = 1.0
        p_des = x[_P0] + (x[_P1] - x[_P0]) * fraction
        yaw_des = x[_YAW0] + (x[_YAW1] - x[_YAW0]) * fraction
        # Catch up no faster than the path itself may move (its speed, or the cap).
        reach = min(max(x[_SDOT], cap), lim.tcp_speed) * self.dt
        step = p_des - now[0]
        n = np.linalg.norm(step)
        if n > reach:
            step *= reach / n
        turn = wrap_angle(yaw_des - now[1])
        max_turn = reach / lim.yaw_path_length
        turn = min(max(turn, -max_turn), max_turn)
        if min(n, reach) < _STILL and abs(turn) < _STILL:  # on target, or stopped by safety:
            return np.zeros(6)  # no QP for a step of under a micrometre
        return self.kin.step(x[_Q], now[0] + step, now[1] + turn)


class Ur5eDifferentialIk(LeafSystem):
    """The UR5e's pick-and-place controller (see the module docstring for ports and segments).

    Args:
        X_W_base: the robot's base pose in the scene.
        home: the home posture, 6 joint angles (rad).
        box: the box as a :class:`~systems.packing_task.BoxRegion`.
        cube_count: how many cubes ``cube_poses`` holds.
        cube_size: the cubes' edge length, m.
        limits: :class:`MotionLimits`.
        control_period: the update period, s.
    """

    def __init__(
        self,
        X_W_base: RigidTransform,
        home,
        box: task.BoxRegion,
        cube_count: int,
        cube_size: float,
        limits: MotionLimits = MotionLimits(),  # noqa: B008 (frozen dataclass)
        control_period: float = CONTROL_PERIOD,
    ):
        super().__init__()
        home = np.asarray(home, dtype=float)
        kinematics = ArmKinematics(X_W_base, home, control_period)
        self.core = PickPlaceController(kinematics, home, box, cube_count, cube_size, limits)
        self._command = self.DeclareVectorInputPort("task_command", task.COMMAND_SIZE)
        self._poses = self.DeclareVectorInputPort("cube_poses", 4 * cube_count)
        self._robot_state = self.DeclareVectorInputPort("robot_state", 12)
        self._attached = self.DeclareVectorInputPort("robot_attached", 1)
        self._scale = self.DeclareVectorInputPort("speed_scale", 1)
        self._state = self.DeclareDiscreteState(self.core.initial_state(home))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update)
        xd = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "desired_state", BasicVector(12), self._calc_desired, xd | {self.time_ticket()}
        )
        self.DeclareVectorOutputPort(
            "grasp_command",
            BasicVector(1),
            lambda context, out: out.SetAtIndex(0, self._x(context)[_GRASP]),
            xd,
        )
        self.DeclareVectorOutputPort(
            "status",
            BasicVector(task.STATUS_SIZE),
            self._calc_status,
            xd | {self._attached.ticket()},
        )
        self.DeclareVectorOutputPort(
            "tcp_speed",
            BasicVector(1),
            lambda context, out: out.SetAtIndex(0, self.core.tcp_speed(self._x(context))),
            xd,
        )

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def _initialize(self, context, discrete_state):
        q = self._robot_state.Eval(context)[:6]
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self.core.initial_state(q, context.get_time())
        )

    def _update(self, context, discrete_state):
        scale = self._scale.Eval(context)[0] if self._scale.HasValue(context) else 1.0
        x = self.core.update(
            self._x(context),
            context.get_time(),
            self._command.Eval(context),
            self._poses.Eval(context),
            int(round(self._attached.Eval(context)[0])),
            scale,
        )
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_desired(self, context, output):
        output.SetFromVector(self.core.desired_state(self._x(context), context.get_time()))

    def _calc_status(self, context, output):
        held = int(round(self._attached.Eval(context)[0]))
        output.SetFromVector(self.core.status(self._x(context), held))
