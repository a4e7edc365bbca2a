"""One grasp mechanism for the robot's gripper and the human's hand: a compliant attachment.

A holder (the gripper's ``tcp`` or the human's ``hand`` frame) grasps a cube by latching the cube's
pose relative to the holder at the instant of the grasp; from then on a critically damped
spatial spring, with gravity compensation, pulls the cube towards that relative pose, and the
equal and opposite wrench acts on the holder's body. Nothing teleports: the cube is held where
it was when the grasp closed, whatever its yaw, and falls freely when released. The spring's
natural frequency is kept well inside the explicit stability limit of the plant's time step
(the applied force is evaluated once per plant step).

The collision-filter policy (:func:`apply_collision_policy`) lets no holder geometry (gripper,
hand, arm) touch cubes, the table or the box: agents are position-controlled and plan around
them, so a hand or gripper among cubes never knocks its neighbours away. Cubes collide with the
table, the box and each other, held or not.

The numerical core is :func:`spring_wrench`, a plain function (:func:`attachment_wrench` is its
form for a holder pose and a latched relative pose).

.. pydrake_system::
    name: SpatialForceAttachment
    input_ports:
    - body_poses
    - body_spatial_velocities
    - <holder>_grasp  (one per holder: cube index to grasp, or -1 to release)
    output_ports:
    - spatial_forces
    - <holder>_attached  (one per holder: the held cube's index, or -1)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce_
from pydrake.systems.framework import BasicVector, LeafSystem

GRAVITY = np.array([0.0, 0.0, -9.81])
_STATE_SIZE = 8  # attached index, p_HC (3), quaternion R_HC (w, x, y, z)
_Force = ExternallyAppliedSpatialForce_[float]  # the template lookup is slow; done once


def attachment_wrench(
    X_WH: RigidTransform,
    V_WH: SpatialVelocity,
    X_WC: RigidTransform,
    V_WC: SpatialVelocity,
    X_HC: RigidTransform,
    mass: float,
    inertia: float,
    omega: float,
    zeta: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque (world frame, at the cube's origin) that hold cube C at X_HC in holder H.

    A spring-damper of natural frequency ``omega`` (rad/s) and damping ratio ``zeta`` per unit of
    the cube's ``mass`` (translation) and scalar ``inertia`` (rotation), plus gravity compensation.
    """
    X_WCdes = X_WH @ X_HC
    p_des = X_WCdes.translation()
    V_des = V_WH.Shift(p_des - X_WH.translation())  # the holder's motion at the cube's goal
    return spring_wrench(p_des, X_WCdes.rotation(), V_des, X_WC, V_WC, mass, inertia, omega, zeta)


def spring_wrench(
    p_des: np.ndarray,
    R_des: RotationMatrix,
    V_des: SpatialVelocity,
    X_WC: RigidTransform,
    V_WC: SpatialVelocity,
    mass: float,
    inertia: float,
    omega: float,
    zeta: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The spring-damper wrench of :func:`attachment_wrench` towards a goal pose (``p_des``,
    ``R_des``) moving at ``V_des``, all in the world frame (the system's per-step form)."""
    k, c = omega * omega, 2.0 * zeta * omega
    p_err = p_des - X_WC.translation()
    v_err = V_des.translational() - V_WC.translational()
    force = mass * (k * p_err + c * v_err - GRAVITY)
    angle_axis = (R_des @ X_WC.rotation().inverse()).ToAngleAxis()
    w_err = V_des.rotational() - V_WC.rotational()
    torque = inertia * (k * (angle_axis.angle() * angle_axis.axis()) + c * w_err)
    return force, torque


def square_rotation(R_WC: RotationMatrix, yaw: float) -> RotationMatrix:
    """The upright orientation nearest ``R_WC`` whose heading is ``yaw`` plus a quarter turn."""
    x = R_WC.matrix()[:, 0]
    heading = np.arctan2(x[1], x[0])
    quarter = np.pi / 2
    return RotationMatrix.MakeZRotation(yaw + quarter * round((heading - yaw) / quarter))


def apply_collision_policy(plant, scene_graph, agent_bodies: Sequence, passive_bodies: Sequence):
    """Filters contact between every agent body and every passive body (cubes, table, box)."""
    agent_set = GeometrySet(
        [g for b in agent_bodies for g in plant.GetCollisionGeometriesForBody(b)]
    )
    passive_set = GeometrySet(
        [g for b in passive_bodies for g in plant.GetCollisionGeometriesForBody(b)]
    )
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(agent_set, passive_set)
    )


class SpatialForceAttachment(LeafSystem):
    """Grasps and releases cubes for any number of holders by applied spatial forces.

    Args:
        plant: the finalized scene MultibodyPlant.
        holders: holder name -> frame (e.g. ``{"robot": tcp_frame, "human": hand_frame}``).
        cube_bodies: the graspable bodies, indexed as the grasp inputs index them.
        capture_distance: a grasp closes only when the cube's centre is this close to the holder
            frame's origin, m; otherwise the command is ignored (and retried each update).
        time_step: the plant's step; sets the spring's natural frequency (0.3 / time_step, at
            most ``max_frequency``) and the grasp-latch update period.
        square_yaw: holder name -> a yaw (rad): that holder keeps its cube upright and turned
            square to that yaw (the nearest quarter turn), as fingers turn a cube to fit a box,
            instead of holding the orientation it had when the grasp closed (the gripper turns
            its cube with its wrist and needs no such help).
    """

    def __init__(
        self,
        plant,
        holders: dict,
        cube_bodies: Sequence,
        capture_distance: float = 0.03,
        time_step: float | None = None,
        max_frequency: float = 60.0,
        square_yaw: dict | None = None,
    ):
        super().__init__()
        self._holder_names = list(holders)
        self._holder_bodies = [holders[n].body().index() for n in self._holder_names]
        self._X_BH = [holders[n].GetFixedPoseInBodyFrame() for n in self._holder_names]
        self._cube_indices = [b.index() for b in cube_bodies]
        # The same indices as plain ints, to index the plant's per-body pose and velocity lists.
        self._holder_rows = [int(i) for i in self._holder_bodies]
        self._cube_rows = [int(i) for i in self._cube_indices]
        self._masses = [b.default_mass() for b in cube_bodies]
        self._inertias = [
            float(np.max(np.linalg.eigvalsh(b.default_rotational_inertia().CopyToFullMatrix3())))
            for b in cube_bodies
        ]
        self._capture_distance = capture_distance
        square = square_yaw or {}
        self._square = [square.get(n) for n in self._holder_names]
        if time_step is None:
            time_step = plant.time_step()
        if not time_step > 0:
            raise ValueError(f"the attachment needs a discrete plant step, got {time_step}")
        self._omega = min(max_frequency, 0.3 / time_step)

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        initial = []
        self._grasp_ports = []
        for name in self._holder_names:
            self._grasp_ports.append(self.DeclareVectorInputPort(f"{name}_grasp", 1))
            initial += [-1.0, 0, 0, 0, 1, 0, 0, 0]
        self._state = self.DeclareDiscreteState(np.array(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._latch)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([_Force()]),
            self._calc_forces,
        )
        for k, name in enumerate(self._holder_names):
            self.DeclareVectorOutputPort(
                f"{name}_attached",
                BasicVector(1),
                lambda context, output, k=k: output.SetAtIndex(0, self._attached(context, k)),
                {self.discrete_state_ticket(self._state)},
            )

    # ----------------------------------------------------------------------------- helpers
    def holder_names(self) -> list[str]:
        return list(self._holder_names)

    def get_grasp_input_port(self, holder: str):
        return self._grasp_ports[self._holder_names.index(holder)]

    def get_attached_output_port(self, holder: str):
        return self.GetOutputPort(f"{holder}_attached")

    def _attached(self, context, k: int) -> int:
        return int(round(context.get_discrete_state(self._state).GetAtIndex(k * _STATE_SIZE)))

    def _holder_pose(self, poses, k: int) -> RigidTransform:
        return poses[self._holder_rows[k]] @ self._X_BH[k]

    # ------------------------------------------------------------------------------ events
    def _latch(self, context, discrete_state):
        state = context.get_discrete_state(self._state).value()
        commands = [int(round(port.Eval(context)[0])) for port in self._grasp_ports]
        current = [int(round(state[k * _STATE_SIZE])) for k in range(len(commands))]
        if commands == current:  # nothing to grasp or release (almost every step)
            return
        state = state.copy()
        held = set(current)
        poses = None
        for k, command in enumerate(commands):
            row = state[k * _STATE_SIZE : (k + 1) * _STATE_SIZE]
            if command == current[k]:
                continue
            if current[k] >= 0:  # release (or switch): let the current cube go first
                held.discard(current[k])
                row[:] = [-1.0, 0, 0, 0, 1, 0, 0, 0]
            if command < 0 or command >= len(self._cube_indices) or command in held:
                continue
            if poses is None:
                poses = self._poses.Eval(context)
            X_WH = self._holder_pose(poses, k)
            X_WC = poses[self._cube_rows[command]]
            distance = np.linalg.norm(X_WC.translation() - X_WH.translation())
            if distance > self._capture_distance:
                continue
            X_HC = X_WH.inverse() @ X_WC
            q = X_HC.rotation().ToQuaternion()
            row[:] = [command, *X_HC.translation(), q.w(), q.x(), q.y(), q.z()]
            held.add(command)
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)

    # ------------------------------------------------------------------------------ output
    def _calc_forces(self, context, output):
        state = context.get_discrete_state(self._state).value()
        forces = []
        poses = velocities = None
        for k in range(len(self._holder_names)):
            row = state[k * _STATE_SIZE : (k + 1) * _STATE_SIZE]
            cube = int(round(row[0]))
            if cube < 0:
                continue
            if poses is None:
                poses = self._poses.Eval(context)
                velocities = self._velocities.Eval(context)
            body, holder = self._cube_rows[cube], self._holder_rows[k]
            X_WC, V_WC = poses[body], velocities[body]
            X_WB, V_WB = poses[holder], velocities[holder]
            X_WH = X_WB @ self._X_BH[k]
            if self._square[k] is None:
                quat = Quaternion(row[4:8] / np.linalg.norm(row[4:8]))
                X_WCdes = X_WH @ RigidTransform(RotationMatrix(quat), row[1:4])
                p_des, R_des = X_WCdes.translation(), X_WCdes.rotation()
            else:
                p_des = X_WH @ row[1:4]
                R_des = square_rotation(X_WC.rotation(), self._square[k])
            # The holder body's motion at the cube's goal point.
            V_des = V_WB.Shift(p_des - X_WB.translation())
            f, tau = spring_wrench(
                p_des,
                R_des,
                V_des,
                X_WC,
                V_WC,
                self._masses[cube],
                self._inertias[cube],
                self._omega,
            )
            on_cube = _Force()
            on_cube.body_index = self._cube_indices[cube]
            on_cube.p_BoBq_B = np.zeros(3)
            on_cube.F_Bq_W = SpatialForce(tau, f)
            forces.append(on_cube)
            # Reaction on the holder's body, applied at the cube's position.
            reaction = _Force()
            reaction.body_index = self._holder_bodies[k]
            reaction.p_BoBq_B = X_WB.rotation().inverse() @ (
                X_WC.translation() - X_WB.translation()
            )
            reaction.F_Bq_W = SpatialForce(-tau, -f)
            forces.append(reaction)
        output.set_value(forces)
