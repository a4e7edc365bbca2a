"""The collaboration Diagram: one MultibodyPlant (discrete SAP) + SceneGraph with the human, the
UR5e and its gripper, the table, the box and the cubes, the shared attachment, and Meshcat.

Built as a short list of named steps in a fixed order (Drake's hardware_sim style):
add plant and scene graph, add the models, finalize, apply the collision policy, connect the
arms' desired states and the attachment (the method's wiring), add the task logger, apply
visualisation, build. Both arms are position-controlled through the plant's PD
(``<drake:controller_gains>`` in their URDFs); under the ``Hold`` method they hold their home
postures; under ``SoloRobot`` the robot's differential-IK controller, driven by a small
supervisor, packs every cube while the human holds home. Every method's wiring returns the
agents' status ports, which the task logger reads. :func:`simulate` runs a scenario until the
logger says the task is done (or to its duration, a timeout) and returns a
:class:`SimulationResult`; it prints nothing (the CLI reports progress through a callback).
"""

from __future__ import annotations

import dataclasses as dc
import gc
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from diagrams import human_model, human_side, scene_models, ur5e_model
from diagrams.layout import cube_layout, human_base_pose, robot_base_pose
from diagrams.scenario import Intent, Scenario, Scripted, SoloHuman, SoloRobot, TurnTaking
from systems import packing_task
from systems.attachment import SpatialForceAttachment, apply_collision_policy
from systems.cube_poses import CubePoses
from systems.fluency_metrics import FluencyMetrics, fluency_metrics
from systems.solo_robot_supervisor import SoloRobotSupervisor
from systems.task_logger import TaskLog, TaskLogger
from systems.ur5e_differential_ik import MotionLimits, Ur5eDifferentialIk


def make_meshcat() -> Meshcat:
    """Drake's Meshcat, listening on localhost only."""
    return Meshcat(MeshcatParams(host="localhost"))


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


@dc.dataclass
class CollaborationDiagram:
    """The built diagram and the handful of systems and ports a caller needs."""

    diagram: object
    plant: object
    scene_graph: object
    scene: SceneHandles
    attachment: SpatialForceAttachment
    meshcat: Meshcat | None
    visualizer: MeshcatVisualizer | None
    logger: TaskLogger | None = None
    controller: Ur5eDifferentialIk | None = None  # the robot's, where the method has one
    human: human_side.HumanHandles | None = None  # the simulated person, where the method has one
    perception: human_side.PerceptionPorts | None = None
    segmenter: object | None = None  # the PhaseSegmenter on the mocap stream
    supervisor: object | None = None  # the AnticipationSupervisor (TurnTaking, Intent)
    inference: IntentHandles | None = None  # the prior and estimator (Intent)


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
        parser, "human.urdf", human_model.human_urdf(scenario.human.height)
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


def hold_home(builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment):
    """The ``Hold`` method: both arms' PDs hold home; nobody grasps.

    Returns each agent's status output port (``{"robot": port, "human": port}``), idle here.
    """
    plant = handles.plant
    for instance, q in [
        (handles.human, scenario.human.home_posture),
        (handles.ur5e, scenario.robot.home_posture),
    ]:
        _hold_posture(builder, plant, instance, q)
    for holder in attachment.holder_names():
        release = builder.AddSystem(ConstantVectorSource([-1.0]))
        builder.Connect(release.get_output_port(), attachment.get_grasp_input_port(holder))
    return {agent: _idle_status(builder) for agent in ("robot", "human")}


def _hold_posture(builder: DiagramBuilder, plant, instance, q) -> None:
    """The arm's PD holds the posture ``q``."""
    desired = np.concatenate([q, np.zeros(len(q))])
    source = builder.AddSystem(ConstantVectorSource(desired))
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(instance))


def _idle_status(builder: DiagramBuilder):
    """An agent status output that says idle at home, holding nothing, from t = 0."""
    return builder.AddSystem(ConstantVectorSource(packing_task.idle_status())).get_output_port()


def replay_script(builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment):
    """The ``Scripted`` method: joint waypoints through the PDs, timed grasp commands.

    Returns each agent's status output port: the script's ``phases`` rows (idle before the
    first), with each phase's exact start time.
    """
    method = scenario.supervisor.method
    plant = handles.plant
    for instance, home, rows in [
        (handles.human, scenario.human.home_posture, method.human_waypoints),
        (handles.ur5e, scenario.robot.home_posture, method.robot_waypoints),
    ]:
        rows = np.asarray(rows, dtype=float).reshape(-1, len(home) + 1)
        if len(rows) == 0:
            rows = np.array([[0.0, *home]])
        if len(rows) == 1:  # a single waypoint: hold it
            rows = np.vstack([rows, rows + np.r_[1.0, np.zeros(len(home))]])
        trajectory = PiecewisePolynomial.CubicShapePreserving(rows[:, 0], rows[:, 1:].T, True)
        source = builder.AddSystem(TrajectorySource(trajectory, output_derivative_order=1))
        builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(instance))
    grasps = np.asarray(method.grasps, dtype=float).reshape(-1, 3)
    for k, holder in enumerate(["robot", "human"]):
        rows = grasps[grasps[:, 1] == k]
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        last = rows[-1, 0] + 1.0 if len(rows) else 1.0
        times = np.concatenate([[0.0], rows[:, 0] + 1e-9, [last]])  # commands win ties at t=0
        values = np.concatenate([[-1.0], rows[:, 2], rows[-1:, 2] if len(rows) else [-1.0]])
        trajectory = PiecewisePolynomial.ZeroOrderHold(times, values[None, :])
        source = builder.AddSystem(TrajectorySource(trajectory))
        builder.Connect(source.get_output_port(), attachment.get_grasp_input_port(holder))
    phases = np.asarray(method.phases, dtype=float).reshape(-1, 4)
    statuses = {}
    for k, agent in enumerate(["robot", "human"]):
        rows = phases[phases[:, 1] == k]
        if len(rows) == 0:
            statuses[agent] = _idle_status(builder)
            continue
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        values = [packing_task.idle_status()]
        for t, _holder, phase, cube in rows:
            status = packing_task.idle_status(t)
            status[packing_task.STATUS_PHASE] = phase
            status[packing_task.STATUS_CUBE] = cube
            status[packing_task.STATUS_DONE] = 1.0 if phase == packing_task.IDLE else 0.0
            values.append(status)
        values.append(values[-1])
        times = np.concatenate([[0.0], rows[:, 0] + 1e-9, [rows[-1, 0] + 1.0]])
        trajectory = PiecewisePolynomial.ZeroOrderHold(times, np.array(values).T)
        statuses[agent] = builder.AddSystem(TrajectorySource(trajectory)).get_output_port()
    return statuses


def add_robot_controller(builder: DiagramBuilder, handles: SceneHandles, scenario, attachment):
    """The UR5e's differential-IK controller, connected to the plant and the attachment (its
    task command is left for the method's supervisor)."""
    plant = handles.plant
    robot = scenario.robot
    box = packing_task.BoxRegion.from_scene(scenario.scene, scene_models.BOX_WALL)
    cube_port = cube_poses_port(builder, handles)
    limits = MotionLimits(
        tcp_speed=robot.tcp_speed,
        tcp_acceleration=robot.tcp_acceleration,
        grasp_dwell=robot.grasp_dwell,
        release_dwell=robot.release_dwell,
    )
    controller = builder.AddNamedSystem(
        "ur5e_differential_ik",
        Ur5eDifferentialIk(
            robot_base_pose(scenario),
            robot.home_posture,
            box,
            len(handles.cube_bodies),
            scenario.scene.cube_size,
            limits,
            robot.control_period,
        ),
    )
    builder.Connect(cube_port, controller.GetInputPort("cube_poses"))
    builder.Connect(
        plant.get_state_output_port(handles.ur5e), controller.GetInputPort("robot_state")
    )
    builder.Connect(
        attachment.get_attached_output_port("robot"), controller.GetInputPort("robot_attached")
    )
    builder.Connect(
        controller.GetOutputPort("desired_state"), plant.get_desired_state_input_port(handles.ur5e)
    )
    builder.Connect(
        controller.GetOutputPort("grasp_command"), attachment.get_grasp_input_port("robot")
    )
    return controller


def solo_robot(builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment):
    """The ``SoloRobot`` method: the robot's controller packs every cube; the human holds home.

    Returns the agents' status output ports and the robot's controller.
    """
    plant = handles.plant
    robot = scenario.robot
    box = packing_task.BoxRegion.from_scene(scenario.scene, scene_models.BOX_WALL)
    cube_port = cube_poses_port(builder, handles)
    controller = add_robot_controller(builder, handles, scenario, attachment)
    supervisor = builder.AddNamedSystem(
        "solo_robot_supervisor",
        SoloRobotSupervisor(
            len(handles.cube_bodies),
            box,
            robot.base_xyz[:2],
            robot.control_period,
            scenario.supervisor.method.max_attempts,
        ),
    )
    builder.Connect(
        supervisor.GetOutputPort("task_command"), controller.GetInputPort("task_command")
    )
    builder.Connect(cube_port, supervisor.GetInputPort("cube_poses"))
    builder.Connect(controller.GetOutputPort("status"), supervisor.GetInputPort("robot_status"))
    perception = human_side.add_perception(builder, handles, scenario, None, cube_port)
    human_side.add_safety(builder, handles, scenario, controller, perception.hand_position)
    _hold_posture(builder, plant, handles.human, scenario.human.home_posture)
    release = builder.AddSystem(ConstantVectorSource([-1.0]))
    builder.Connect(release.get_output_port(), attachment.get_grasp_input_port("human"))
    statuses = {"robot": controller.GetOutputPort("status"), "human": _idle_status(builder)}
    return statuses, controller


def solo_human(builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment):
    """The ``SoloHuman`` method: the simulated person packs every cube; the robot holds home.

    Returns the agents' status output ports and the person's handles."""
    plant = handles.plant
    _hold_posture(builder, plant, handles.ur5e, scenario.robot.home_posture)
    release = builder.AddSystem(ConstantVectorSource([-1.0]))
    builder.Connect(release.get_output_port(), attachment.get_grasp_input_port("robot"))
    robot_status = _idle_status(builder)
    human = human_side.add_simulated_human(
        builder, handles, scenario, attachment, robot_status, cube_poses_port(builder, handles)
    )
    return {"robot": robot_status, "human": human.status}, human


@dc.dataclass
class IntentHandles:
    """The robot's inference chain (``Intent`` only)."""

    prior: object  # PriorMixture
    estimator: object  # AbcIntentEstimator


def collaborate(builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment):
    """The ``TurnTaking`` and ``Intent`` methods: both agents pack the cubes together.

    perception -> (Intent: PriorMixture -> AbcIntentEstimator) -> AnticipationSupervisor ->
    Ur5eDifferentialIk, with the phase segmenter on the mocap stream; the supervisor sees only
    the measurements, the estimated phase and the posterior, never the person's ground truth.
    Returns the agents' status ports, the controller, the person, the perception ports, the
    segmenter, the supervisor and (Intent) the inference handles.
    """
    from diagrams.adapters import grid_abc_for, prior_params
    from systems.abc_intent_estimator import AbcIntentEstimator
    from systems.anticipation_supervisor import AnticipationSupervisor, SupervisorParams
    from systems.prior_mixture import PriorMixture

    method = scenario.supervisor.method
    s = scenario.scene
    n = len(handles.cube_bodies)
    cube_port = cube_poses_port(builder, handles)
    controller = add_robot_controller(builder, handles, scenario, attachment)
    human = human_side.add_simulated_human(
        builder, handles, scenario, attachment, controller.GetOutputPort("status"), cube_port
    )
    perception = human_side.add_perception(builder, handles, scenario, human.human, cube_port)
    segmenter = human_side.add_segmenter(builder, scenario, perception.hand_position)
    human_side.add_safety(builder, handles, scenario, controller, perception.hand_position)
    box = packing_task.BoxRegion.from_scene(s, scene_models.BOX_WALL)
    supervisor = builder.AddNamedSystem(
        "anticipation_supervisor",
        AnticipationSupervisor(
            SupervisorParams.from_scenario(method, s.cube_size),
            n,
            box,
            scenario.robot.base_xyz[:2],
            scenario.robot.control_period,
        ),
    )
    inference = None
    if isinstance(method, Intent):
        period = 1.0 / scenario.estimator.observation_rate_hz
        abc = grid_abc_for(scenario)
        prior = builder.AddNamedSystem(
            "prior_mixture",
            PriorMixture(
                abc.grid,
                prior_params(scenario),
                max_objects=n,
                table_half=np.asarray(s.table_size) / 2,
                period=period,
            ),
        )
        estimator = builder.AddNamedSystem(
            "abc_intent_estimator",
            AbcIntentEstimator(
                abc,
                max_objects=n,
                object_radius=scenario.estimator.object_radius,
                period=period,
            ),
        )
        builder.Connect(perception.human_pose, prior.GetInputPort("human_pose"))
        builder.Connect(perception.gaze_ray, prior.GetInputPort("gaze_ray"))
        builder.Connect(perception.object_positions, prior.GetInputPort("object_positions"))
        builder.Connect(perception.object_confidence, prior.GetInputPort("object_confidence"))
        # Evaluated only when the posterior is (the supervisor reads it when it decides).
        builder.Connect(
            prior.GetOutputPort("prior_log_weights"), estimator.GetInputPort("prior_log_weights")
        )
        builder.Connect(perception.hand_position, estimator.GetInputPort("hand_position"))
        builder.Connect(segmenter.GetOutputPort("reach_gate"), estimator.GetInputPort("reach_gate"))
        builder.Connect(perception.object_positions, estimator.GetInputPort("object_positions"))
        builder.Connect(
            estimator.GetOutputPort("object_probabilities"),
            supervisor.GetInputPort("object_probabilities"),
        )
        inference = IntentHandles(prior, estimator)
    builder.Connect(segmenter.GetOutputPort("phase"), supervisor.GetInputPort("human_phase"))
    builder.Connect(
        segmenter.GetOutputPort("phase_start"), supervisor.GetInputPort("human_phase_start")
    )
    builder.Connect(perception.object_positions, supervisor.GetInputPort("object_positions"))
    builder.Connect(perception.object_confidence, supervisor.GetInputPort("object_confidence"))
    builder.Connect(perception.hand_position, supervisor.GetInputPort("hand_position"))
    builder.Connect(controller.GetOutputPort("status"), supervisor.GetInputPort("robot_status"))
    builder.Connect(
        supervisor.GetOutputPort("task_command"), controller.GetInputPort("task_command")
    )
    statuses = {"robot": controller.GetOutputPort("status"), "human": human.status}
    return statuses, controller, human, perception, segmenter, supervisor, inference


def add_task_logger(
    builder: DiagramBuilder,
    handles: SceneHandles,
    scenario: Scenario,
    attachment,
    statuses,
    human_committed=None,
):
    """The task logger, reading both agents' statuses, the attachment and the plant."""
    plant = handles.plant
    ur5e_links = [plant.GetFrameByName(name, handles.ur5e) for name in ur5e_model.UR5E_LINKS]
    logger = builder.AddNamedSystem(
        "task_logger",
        TaskLogger(
            len(handles.cube_bodies),
            packing_task.BoxRegion.from_scene(scenario.scene, scene_models.BOX_WALL),
            hand_frame=plant.GetFrameByName(human_model.HAND_FRAME, handles.human),
            robot_frames=[*ur5e_links, plant.GetFrameByName("tcp", handles.gripper)],
            period=scenario.robot.control_period,
            box_zone_margin=scenario.scene.box_zone_margin,
            box_zone_height=scenario.scene.box_zone_height,
        ),
    )
    for agent, port in statuses.items():
        builder.Connect(port, logger.GetInputPort(f"{agent}_status"))
        builder.Connect(
            attachment.get_attached_output_port(agent), logger.GetInputPort(f"{agent}_attached")
        )
    builder.Connect(plant.get_body_poses_output_port(), logger.GetInputPort("body_poses"))
    builder.Connect(cube_poses_port(builder, handles), logger.GetInputPort("cube_poses"))
    if human_committed is not None:
        builder.Connect(human_committed, logger.GetInputPort("human_committed"))
    return logger


def cube_poses_port(builder: DiagramBuilder, handles: SceneHandles):
    """The cubes' true ``[x, y, z, yaw]`` output: one ``cube_poses`` system per diagram, added
    on first use."""
    if not builder.HasSubsystemNamed("cube_poses"):
        system = builder.AddNamedSystem("cube_poses", CubePoses(handles.cube_bodies))
        builder.Connect(handles.plant.get_body_poses_output_port(), system.get_input_port())
    return builder.GetSubsystemByName("cube_poses").GetOutputPort("cube_poses")


def configure_view(meshcat: Meshcat, scenario: Scenario) -> None:
    """Floor grid under the person's feet, no axes triad, camera on the -y side (person left)."""
    meshcat.SetTransform("/Grid", RigidTransform([0.0, 0.0, -scenario.scene.table_height]))
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose(np.array([-0.25, -1.55, 0.95]), np.array([-0.1, 0.12, 0.05]))


def add_visualization(builder: DiagramBuilder, handles: SceneHandles, scenario, meshcat):
    configure_view(meshcat, scenario)
    params = MeshcatVisualizerParams(
        publish_period=scenario.visualization.publish_period,
        role=Role.kProximity if scenario.visualization.show_collision else Role.kIllustration,
        prefix="visual" if not scenario.visualization.show_collision else "collision",
    )
    return MeshcatVisualizer.AddToBuilder(builder, handles.scene_graph, meshcat, params)


def MakeCollaborationDiagram(scenario: Scenario, meshcat: Meshcat | None = None):
    """Builds the collaboration Diagram for ``scenario``; Meshcat is optional."""
    builder = DiagramBuilder()
    handles = add_scene(builder, scenario)
    attachment = add_attachment(builder, handles, scenario)
    controller = human = perception = segmenter = supervisor = inference = None
    method = scenario.supervisor.method
    if isinstance(method, TurnTaking | Intent):
        statuses, controller, human, perception, segmenter, supervisor, inference = collaborate(
            builder, handles, scenario, attachment
        )
    elif isinstance(method, Scripted):
        statuses = replay_script(builder, handles, scenario, attachment)
    elif isinstance(method, SoloRobot):
        statuses, controller = solo_robot(builder, handles, scenario, attachment)
    elif isinstance(method, SoloHuman):
        statuses, human = solo_human(builder, handles, scenario, attachment)
    else:
        statuses = hold_home(builder, handles, scenario, attachment)
    if human is not None and perception is None:
        perception = human_side.add_perception(
            builder, handles, scenario, human.human, cube_poses_port(builder, handles)
        )
        segmenter = human_side.add_segmenter(builder, scenario, perception.hand_position)
    logger = add_task_logger(
        builder,
        handles,
        scenario,
        attachment,
        statuses,
        None if human is None else human.committed_cube,
    )
    visualizer = None
    if meshcat is not None:
        visualizer = add_visualization(builder, handles, scenario, meshcat)
        if inference is not None:
            from systems.intent_overlay import add_intent_overlay

            add_intent_overlay(
                builder,
                meshcat,
                inference.estimator,
                gaze_ray=perception.gaze_ray,
                hand_position=perception.hand_position,
                chosen_cube=supervisor.GetOutputPort("chosen_cube"),
                object_positions=perception.object_positions,
                max_objects=len(handles.cube_bodies),
            )
    diagram = builder.Build()
    diagram.set_name("collaboration")
    return CollaborationDiagram(
        diagram,
        handles.plant,
        handles.scene_graph,
        handles,
        attachment,
        meshcat,
        visualizer,
        logger,
        controller,
        human,
        perception,
        segmenter,
        supervisor,
        inference,
    )


@dc.dataclass
class SimulationResult:
    """What a run produced; :meth:`summary` is what ``summary.json`` holds."""

    method: str
    seed: int
    sim_time: float
    wall_time: float
    cube_poses_initial: np.ndarray  # (N, 7) [qw qx qy qz x y z] per cube
    cube_poses_final: np.ndarray
    log: TaskLog | None = None  # the task logger's record

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else float("inf")

    @property
    def success(self) -> bool:
        """Every cube rests in the box and both agents are home; False on a timeout."""
        return self.log is not None and self.log.finished

    def metrics(self) -> FluencyMetrics | None:
        """The fluency figures of :mod:`systems.fluency_metrics` from the log (all None on a
        timeout); None without a log."""
        if self.log is None:
            return None
        return fluency_metrics(self.log.phases, self.log.first_motion, self.log.finish_time)

    def summary(self) -> dict:
        """The run's figures; ``T`` is None (``null``) when the run timed out (a failure); the
        fluency figures (``FD``, ``RI``, ``HI``, ``H_IDLE``, ...) None where undefined."""
        log = self.log
        metrics = self.metrics()
        fluency = {} if metrics is None else metrics.as_dict()
        fluency.pop("T", None)  # the logger's T (rounded) is the one reported
        out = {
            "method": self.method,
            "seed": self.seed,
            "success": self.success,
            "T": None if log is None else log.T,
            "cubes_in_box": None if log is None else log.cubes_in_box,
            "cubes": len(self.cube_poses_final),
            **fluency,
            "conflicts": 0 if log is None else log.conflicts,
            "box_conflicts": 0 if log is None else log.box_conflicts,
            "min_separation": None if log is None else log.min_separation,
            "sim_time": self.sim_time,
            "wall_time": self.wall_time,
            "real_time_factor": self.real_time_factor,
            "phases": {} if log is None else log.phases,
        }
        if not self.success:
            out["failure"] = (
                f"timeout: {out['cubes_in_box']} of {out['cubes']} cubes rest in the box "
                f"after {self.sim_time:.1f} s"
            )
        return out


def method_name(method) -> str:
    """The method's name in snake case (``SoloRobot`` -> ``solo_robot``)."""
    name = type(method).__name__
    return "".join("_" + c.lower() if c.isupper() else c for c in name).lstrip("_")


def cube_poses(built: CollaborationDiagram, context) -> np.ndarray:
    """(N, 7) free-body positions [qw qx qy qz x y z] of the cubes."""
    plant = built.plant
    plant_context = plant.GetMyContextFromRoot(context)
    return np.array([plant.GetPositions(plant_context, m) for m in built.scene.cubes])


def simulate(
    scenario: Scenario,
    duration: float | None = None,
    meshcat: Meshcat | None = None,
    html: str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SimulationResult:
    """Runs ``scenario`` until the task is done, or for ``duration`` (default: the scenario's)
    simulated seconds, a timeout (the result says so: ``success`` False, ``T`` None).

    ``html`` writes Meshcat's self-contained replay (a Meshcat is made if none is given);
    ``progress(t, duration)`` is called about every 0.1 s of simulated time.
    """
    duration = scenario.duration if duration is None else duration
    if html is not None and meshcat is None:
        meshcat = make_meshcat()
    built = MakeCollaborationDiagram(scenario, meshcat)
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    if built.visualizer is not None and html is not None:
        built.visualizer.StartRecording(set_transforms_while_recording=meshcat is not None)
    context = simulator.get_mutable_context()
    logger = built.logger
    logger_context = logger.GetMyContextFromRoot(context)

    def monitor(root_context):
        if logger.finished(logger_context):
            return EventStatus.ReachedTermination(logger, "every cube rests in the box")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    initial = cube_poses(built, context)
    # Python's cycle collector would otherwise rescan every long-lived object (the modules, the
    # diagram) many times a simulated second; the loop's own garbage is still collected.
    gc.collect()
    gc.freeze()
    start = time.perf_counter()
    t = context.get_time()
    chunk = 0.1
    try:
        while t < duration - 1e-12:
            t = min(duration, t + chunk)
            status = simulator.AdvanceTo(t)
            if progress is not None:
                progress(context.get_time(), duration)
            if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                break
    finally:
        gc.unfreeze()
    wall = time.perf_counter() - start
    if built.visualizer is not None and html is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
        Path(html).write_text(meshcat.StaticHtml())
    return SimulationResult(
        method=method_name(scenario.supervisor.method),
        seed=scenario.seed,
        sim_time=context.get_time(),
        wall_time=wall,
        cube_poses_initial=initial,
        cube_poses_final=cube_poses(built, context),
        log=logger.read(logger_context),
    )
