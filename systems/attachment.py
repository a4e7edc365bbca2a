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

The numerical core is :func:`attachment_wrench`, a plain function.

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
    p_err = p_des - X_WC.translation()
    v_des = V_WH.translational() + np.cross(V_WH.rotational(), p_des - X_WH.translation())
    v_err = v_des - V_WC.translational()
    force = mass * (omega * omega * p_err + 2.0 * zeta * omega * v_err - GRAVITY)
    R_err = X_WCdes.rotation() @ X_WC.rotation().inverse()
    angle_axis = R_err.ToAngleAxis()
    theta = angle_axis.angle() * angle_axis.axis()
    w_err = V_WH.rotational() - V_WC.rotational()
    torque = inertia * (omega * omega * theta + 2.0 * zeta * omega * w_err)
    return force, torque


def square_rotation(R_WC: RotationMatrix, yaw: float) -> RotationMatrix:
    """The upright orientation nearest ``R_WC`` whose heading is ``yaw`` plus a quarter turn."""
    x = R_WC.matrix()[:, 0]
    heading = np.arctan2(x[1], x[0])
    quarter = np.pi / 2
    return RotationMatrix.MakeZRotation(yaw + quarter * np.round((heading - yaw) / quarter))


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
        time_step: float = 0.005,
        max_frequency: float = 60.0,
        square_yaw: dict | None = None,
    ):
        super().__init__()
        self._holder_names = list(holders)
        self._holder_bodies = [holders[n].body().index() for n in self._holder_names]
        self._X_BH = [holders[n].GetFixedPoseInBodyFrame() for n in self._holder_names]
        self._cube_indices = [b.index() for b in cube_bodies]
        self._masses = [b.default_mass() for b in cube_bodies]
        self._inertias = [
            float(np.max(np.linalg.eigvalsh(b.default_rotational_inertia().CopyToFullMatrix3())))
            for b in cube_bodies
        ]
        self._capture_distance = capture_distance
        square = square_yaw or {}
        self._square = [square.get(n) for n in self._holder_names]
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
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce_[float]()]),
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
        return poses[int(self._holder_bodies[k])] @ self._X_BH[k]

    def _holder_velocity(self, poses, velocities, k: int) -> SpatialVelocity:
        X_WB = poses[int(self._holder_bodies[k])]
        V_WB = velocities[int(self._holder_bodies[k])]
        p_BoHo_W = X_WB.rotation() @ self._X_BH[k].translation()
        return V_WB.Shift(p_BoHo_W)

    # ------------------------------------------------------------------------------ events
    def _latch(self, context, discrete_state):
        poses = self._poses.Eval(context)
        state = context.get_discrete_state(self._state).value().copy()
        held = {int(round(state[k * _STATE_SIZE])) for k in range(len(self._holder_names))}
        for k, port in enumerate(self._grasp_ports):
            command = int(round(port.Eval(context)[0]))
            row = state[k * _STATE_SIZE : (k + 1) * _STATE_SIZE]
            current = int(round(row[0]))
            if command == current:
                continue
            if current >= 0:  # release (or switch): let the current cube go first
                held.discard(current)
                row[:] = [-1.0, 0, 0, 0, 1, 0, 0, 0]
            if command < 0 or command >= len(self._cube_indices) or command in held:
                continue
            X_WH = self._holder_pose(poses, k)
            X_WC = poses[int(self._cube_indices[command])]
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
            quat = Quaternion(row[4:8] / np.linalg.norm(row[4:8]))
            X_HC = RigidTransform(RotationMatrix(quat), row[1:4])
            body = self._cube_indices[cube]
            X_WC, V_WC = poses[int(body)], velocities[int(body)]
            X_WH = self._holder_pose(poses, k)
            V_WH = self._holder_velocity(poses, velocities, k)
            if self._square[k] is not None:
                X_HC = RigidTransform(
                    X_WH.rotation().inverse() @ square_rotation(X_WC.rotation(), self._square[k]),
                    X_HC.translation(),
                )
            f, tau = attachment_wrench(
                X_WH, V_WH, X_WC, V_WC, X_HC, self._masses[cube], self._inertias[cube], self._omega
            )
            on_cube = ExternallyAppliedSpatialForce_[float]()
            on_cube.body_index = body
            on_cube.p_BoBq_B = np.zeros(3)
            on_cube.F_Bq_W = SpatialForce(tau, f)
            forces.append(on_cube)
            # Reaction on the holder's body, applied at the cube's position.
            holder_body = self._holder_bodies[k]
            X_WB = poses[int(holder_body)]
            reaction = ExternallyAppliedSpatialForce_[float]()
            reaction.body_index = holder_body
            reaction.p_BoBq_B = X_WB.inverse() @ X_WC.translation()
            reaction.F_Bq_W = SpatialForce(-tau, -f)
            forces.append(reaction)
        output.set_value(forces)
