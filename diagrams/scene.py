"""The scene of the collaboration Diagram: one MultibodyPlant (discrete SAP) + SceneGraph with the
human, the UR5e and its gripper, the table, the box and the cubes, the collision policy, the
shared grasp attachment, and the cubes' true poses.

These are the first steps of :func:`diagrams.collaboration.MakeCollaborationDiagram`; the
methods of :mod:`diagrams.methods` wire their agents onto the :class:`SceneHandles`.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from diagrams.layout import cube_layout, human_base_pose, robot_base_pose
from diagrams.scenario import Scenario
from models import human_model, scene_models, ur5e_model
from systems.attachment import SpatialForceAttachment, apply_collision_policy
from systems.cube_poses import CubePoses


@dc.dataclass
class SceneHandles:
    """What the scene-building steps return: the plant and its model instances and bodies."""

    plant: object
    scene_graph: object
    human: object
    ur5e: object
    gripper: object
    table: object
    box: object
    cubes: list
    cube_bodies: list
    cube_poses: np.ndarray  # (N, 3) initial [x, y, yaw]


def add_scene(builder: DiagramBuilder, scenario: Scenario) -> SceneHandles:
    """Adds the plant with every model, finalizes it, and applies the collision policy."""
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parser = scene_models.make_parser(plant)
    s = scenario.scene

    table = scene_models.add_model(
        parser, "table.urdf", scene_models.table_urdf(s.table_size, s.table_height)
    )
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table))

    box = scene_models.add_model(parser, "box.urdf", scene_models.box_urdf(s.box_inner_size))
    X_WBox = RigidTransform(RotationMatrix.MakeZRotation(s.box_yaw), [*s.box_xy, 0.0])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("box", box), X_WBox)

    poses = cube_layout(scenario)
    cubes, cube_bodies = [], []
    for i, (x, y, yaw) in enumerate(poses):
        text = scene_models.cube_urdf(i, s.cube_size, s.cube_mass)
        instance = scene_models.add_model(parser, f"cubes/cube_{i:02d}.urdf", text)
        body = plant.GetBodyByName(f"cube_{i:02d}", instance)
        X_WC = RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, s.cube_size / 2])
        plant.SetDefaultFloatingBaseBodyPose(body, X_WC)
        cubes.append(instance)
        cube_bodies.append(body)

    human = scene_models.add_model(
        parser, "human.urdf", human_model.human_urdf(scenario.human.height, scenario.human.hand)
    )
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName(human_model.BASE_LINK, human),
        human_base_pose(scenario),
    )
    ur5e = scene_models.add_model(parser, "ur5e.urdf", ur5e_model.ur5e_urdf())
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("base_link", ur5e), robot_base_pose(scenario)
    )
    gripper = scene_models.add_model(parser, "soft_gripper.urdf", ur5e_model.gripper_urdf())
    plant.WeldFrames(
        plant.GetFrameByName("tool0", ur5e), plant.GetFrameByName("gripper_base", gripper)
    )
    plant.Finalize()

    plant.SetDefaultPositions(human, np.asarray(scenario.human.home_posture))
    plant.SetDefaultPositions(ur5e, np.asarray(scenario.robot.home_posture))

    agent_bodies = [
        plant.get_body(b) for m in (human, ur5e, gripper) for b in plant.GetBodyIndices(m)
    ]
    passive_bodies = cube_bodies + [
        plant.get_body(b) for m in (table, box) for b in plant.GetBodyIndices(m)
    ]
    apply_collision_policy(plant, scene_graph, agent_bodies, passive_bodies)
    return SceneHandles(
        plant, scene_graph, human, ur5e, gripper, table, box, cubes, cube_bodies, poses
    )


def add_attachment(builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario):
    """The shared grasp mechanism for the gripper's tcp and the human's hand."""
    plant = handles.plant
    attachment = builder.AddNamedSystem(
        "attachment",
        SpatialForceAttachment(
            plant,
            {
                "robot": plant.GetFrameByName("tcp", handles.gripper),
                "human": plant.GetFrameByName(human_model.HAND_FRAME, handles.human),
            },
            handles.cube_bodies,
            time_step=scenario.plant_config.time_step,
            square_yaw={"human": scenario.scene.box_yaw},
        ),
    )
    builder.Connect(plant.get_body_poses_output_port(), attachment.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(),
        attachment.GetInputPort("body_spatial_velocities"),
    )
    builder.Connect(
        attachment.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port()
    )
    return attachment


def cube_poses_port(builder: DiagramBuilder, handles: SceneHandles):
    """The cubes' true ``[x, y, z, yaw]`` output: one ``cube_poses`` system per diagram, added
    on first use."""
    if not builder.HasSubsystemNamed("cube_poses"):
        system = builder.AddNamedSystem("cube_poses", CubePoses(handles.cube_bodies))
        builder.Connect(handles.plant.get_body_poses_output_port(), system.get_input_port())
    return builder.GetSubsystemByName("cube_poses").GetOutputPort("cube_poses")
