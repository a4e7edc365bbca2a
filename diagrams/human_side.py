"""Wiring of the person's side of the collaboration Diagram: the simulated human, its arm, and
what the robot's sensors see of it.

* :func:`add_simulated_human`: :class:`~systems.simulated_human.SimulatedHuman` (the task
  behaviour) -> :class:`~systems.human_arm_generator.HumanArmGenerator` (eqs. 1-3 with the
  reference's velocity as feed-forward) -> the plant's PD on the human; its grasp command goes to
  the shared attachment.
* :func:`add_perception`: mocap of the hand, the eye tracker's gaze ray, the torso tracker's
  "human pose" and the object detector's cube positions with confidences, each sampled at the
  observation rate with its seeded noise (:mod:`systems.perception_systems`). The robot's side
  uses only these, never the simulated person's ground truth.
* :func:`segmenter_for`: the phase segmenter for a scenario (home, box and grasp height).

The functions take the builder and the scene handles of :mod:`diagrams.collaboration` and
return the ports the rest of the wiring needs.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.primitives import MatrixGain, Multiplexer

from diagrams import adapters, layout
from models import human_model, scene_models
from systems import packing_task
from systems.frame_positions import FramePositions
from systems.human_arm_generator import HumanArmCore, HumanArmGenerator
from systems.perception_systems import GazeTracker, MocapHand, ObjectDetector, TorsoTracker
from systems.phase_segmenter import PhaseSegmenter, PhaseSegmenterCore, SegmenterParams
from systems.safety_monitor import SpeedSeparationMonitor
from systems.simulated_human import HumanBehaviour, SimulatedHuman, SimulatedHumanCore

#: Robot links (besides the tcp) whose origins repel the simulated person's hand.
ROBOT_REPELLING_LINKS = ("wrist_1_link", "wrist_2_link", "wrist_3_link")
#: The arm generator updates this long (s) before each of its periods ends, i.e. just before the
#: plant step (at the same 120 Hz) that applies its command.
GENERATOR_LEAD = 1e-6


def home_hand_position(scenario) -> np.ndarray:
    """The hand's home point in world (forward kinematics of the home posture)."""
    core = HumanArmCore(scenario.human.height, hand=scenario.human.hand)
    p_B = core.hand_position(np.asarray(scenario.human.home_posture, dtype=float))
    return layout.human_base_pose(scenario).multiply(p_B)


def withdraw_point(scenario) -> np.ndarray:
    """Where the idle person draws its hand back to, world: home plus ``withdraw_offset`` in the
    person's frame."""
    X = layout.human_base_pose(scenario)
    offset = X.rotation().multiply(np.asarray(scenario.human.withdraw_offset, dtype=float))
    return home_hand_position(scenario) + offset


def release_heights(scenario, box: packing_task.BoxRegion, behaviour: HumanBehaviour):
    """Per box slot, the lowest hand height (at most 12 cm above the drop height) the person's
    arm reaches over it, by Drake IK: a far slot is let go from higher up."""
    s = scenario.scene
    X = layout.human_base_pose(scenario)
    home = np.asarray(scenario.human.home_posture, dtype=float)
    heights = []
    for slot in box.slots(s.cube_size, max(s.cube_count, 1)):
        z = slot[2] + behaviour.drop_height
        for dz in np.arange(0.0, 0.121, 0.01):
            ok, _, _ = human_model.human_hand_ik(
                [slot[0], slot[1], z + dz], X, scenario.human.height, home, 0.003,
                hand=scenario.human.hand,
            )  # fmt: skip
            if ok:
                break
        heights.append(z + dz)
    return np.asarray(heights)


def simulated_human_core(scenario) -> SimulatedHumanCore:
    """The person's decision core for ``scenario`` (seeded by the scenario's seed)."""
    box = adapters.box_region(scenario)
    behaviour = adapters.human_behaviour(scenario)
    return SimulatedHumanCore(
        home_hand_position(scenario),
        box,
        scenario.scene.cube_size,
        scenario.scene.cube_count,
        seed=scenario.seed,
        behaviour=behaviour,
        release_heights=release_heights(scenario, box, behaviour),
        withdraw_point=withdraw_point(scenario),
    )


@dc.dataclass
class HumanHandles:
    """The person's systems and the ports other wiring reads."""

    human: SimulatedHuman
    generator: HumanArmGenerator
    status: object  # output port: the agent status (ground truth, for the logger only)
    committed_cube: object  # output port (ground truth, for the logger only)


def frame_positions(builder, plant, frames, name: str) -> FramePositions:
    """A :class:`FramePositions` of ``frames`` fed by the plant's body poses."""
    system = builder.AddNamedSystem(name, FramePositions(frames))
    builder.Connect(plant.get_body_poses_output_port(), system.GetInputPort("body_poses"))
    return system


def add_simulated_human(builder, handles, scenario, attachment, robot_status, cube_poses):
    """The person, its arm generator and their connections; returns :class:`HumanHandles`.

    ``robot_status`` and ``cube_poses`` are output ports (the robot's agent status, the cubes'
    true poses: the person sees the scene as it is)."""
    plant = handles.plant
    tool = frame_positions(
        builder, plant, [plant.GetFrameByName("tcp", handles.gripper)], "robot_tool_position"
    )
    human = builder.AddNamedSystem(
        "simulated_human",
        SimulatedHuman(simulated_human_core(scenario), scenario.robot.control_period),
    )
    params = adapters.generator_params(scenario)
    generator = builder.AddNamedSystem(
        "human_arm_generator",
        HumanArmGenerator(
            scenario.human.height,
            params,
            X_W_base=layout.human_base_pose(scenario),
            offset=params.time_step - GENERATOR_LEAD,
            hand=scenario.human.hand,
        ),
    )
    builder.Connect(robot_status, human.GetInputPort("robot_status"))
    builder.Connect(cube_poses, human.GetInputPort("cube_poses"))
    builder.Connect(
        attachment.get_attached_output_port("human"), human.GetInputPort("human_attached")
    )
    builder.Connect(tool.GetOutputPort("positions"), human.GetInputPort("robot_tool_position"))
    builder.Connect(human.GetOutputPort("hand_reference"), generator.GetInputPort("hand_reference"))
    builder.Connect(
        human.GetOutputPort("hand_reference_velocity"),
        generator.GetInputPort("hand_reference_velocity"),
    )
    builder.Connect(plant.get_state_output_port(handles.human), generator.GetInputPort("arm_state"))
    # A person keeps the hand off the robot: its tool and wrist repel the hand (the generator's
    # obstacle term, Khatib's potential within 15 cm), as they would repel the estimator's model.
    robot_points = frame_positions(
        builder,
        plant,
        [
            plant.GetFrameByName("tcp", handles.gripper),
            *[plant.GetFrameByName(n, handles.ur5e) for n in ROBOT_REPELLING_LINKS],
        ],
        "robot_obstacle_points",
    )
    builder.Connect(
        robot_points.GetOutputPort("positions"), generator.GetInputPort("obstacle_points")
    )
    builder.Connect(
        generator.GetOutputPort("desired_state"), plant.get_desired_state_input_port(handles.human)
    )
    builder.Connect(human.GetOutputPort("grasp_command"), attachment.get_grasp_input_port("human"))
    return HumanHandles(
        human, generator, human.GetOutputPort("status"), human.GetOutputPort("committed_cube")
    )


@dc.dataclass
class PerceptionPorts:
    """The robot's measurements of the person and the cubes (output ports)."""

    hand_position: object  # (3) mocap, NaN during a dropout
    gaze_ray: object  # (6) origin, unit direction
    human_pose: object  # (3) x, y, yaw of the person's torso
    object_positions: object  # (3 N) measured cube centres
    object_confidence: object  # (N)


def add_perception(builder, handles, scenario, human: SimulatedHuman | None, cube_poses):
    """The sensors (seeded by the scenario's seed) on the plant and the person's gaze (none
    without a simulated person: ``gaze_ray`` is None then)."""
    plant, rate, seed = handles.plant, scenario.estimator.observation_rate_hz, scenario.seed
    person = handles.human
    points = frame_positions(
        builder,
        plant,
        [
            plant.GetFrameByName(human_model.HAND_FRAME, person),
            plant.GetFrameByName(human_model.GAZE_FRAME, person),
            plant.GetFrameByName("pelvis", person),
        ],
        "human_frames",
    )
    mux = builder.AddNamedSystem("human_frames_mux", Multiplexer([9, 3]))
    builder.Connect(points.GetOutputPort("positions"), mux.get_input_port(0))
    builder.Connect(points.GetOutputPort("headings"), mux.get_input_port(1))

    def select(rows, name):
        gain = np.zeros((len(rows), 12))
        gain[np.arange(len(rows)), rows] = 1.0
        system = builder.AddNamedSystem(name, MatrixGain(gain))
        builder.Connect(mux.get_output_port(), system.get_input_port())
        return system.get_output_port()

    mocap = builder.AddNamedSystem("mocap", MocapHand(seed, adapters.mocap_params(scenario)))
    builder.Connect(select([0, 1, 2], "hand_point"), mocap.GetInputPort("hand_position"))
    gaze = None
    if human is not None:
        gaze = builder.AddNamedSystem(
            "gaze_tracker", GazeTracker(seed, rate, adapters.gaze_params(scenario))
        )
        builder.Connect(select([3, 4, 5], "eye_point"), gaze.GetInputPort("eye"))
        builder.Connect(human.GetOutputPort("fixation_point"), gaze.GetInputPort("fixation_point"))
        builder.Connect(human.GetOutputPort("fixation_id"), gaze.GetInputPort("fixation_id"))
    torso = builder.AddNamedSystem(
        "torso_tracker", TorsoTracker(seed, rate, *adapters.torso_noise(scenario))
    )
    builder.Connect(select([6, 7, 11], "torso_pose"), torso.GetInputPort("torso_pose"))
    n = len(handles.cube_bodies)
    cube_xyz = np.zeros((3 * n, 4 * n))
    for i in range(n):
        cube_xyz[3 * i : 3 * i + 3, 4 * i : 4 * i + 3] = np.eye(3)
    positions = builder.AddNamedSystem("cube_positions", MatrixGain(cube_xyz))
    builder.Connect(cube_poses, positions.get_input_port())
    detector = builder.AddNamedSystem(
        "object_detector", ObjectDetector(n, seed, rate, adapters.object_params(scenario))
    )
    builder.Connect(positions.get_output_port(), detector.GetInputPort("object_positions"))
    return PerceptionPorts(
        mocap.GetOutputPort("hand_position_measured"),
        None if gaze is None else gaze.GetOutputPort("gaze_ray"),
        torso.GetOutputPort("human_pose"),
        detector.GetOutputPort("object_positions_measured"),
        detector.GetOutputPort("confidence"),
    )


def release_point(scenario) -> np.ndarray:
    """Where transports end, for the segmenter: the box's centre at the height a cube is let go
    in the bottom layer (its slots lie within the segmenter's ``release_radius`` of it)."""
    s = scenario.scene
    z = scene_models.BOX_WALL + s.cube_size / 2 + adapters.human_behaviour(scenario).drop_height
    return np.array([s.box_xy[0], s.box_xy[1], z])


def segmenter_for(scenario, params: SegmenterParams | None = None) -> PhaseSegmenterCore:
    """The phase segmenter of ``scenario``'s person: home hand point, the box's release point,
    grasp height (the cube centre's)."""
    p = params or adapters.segmenter_params(scenario)
    return PhaseSegmenterCore(
        home_hand_position(scenario), release_point(scenario), scenario.scene.cube_size / 2, p
    )


def add_segmenter(builder, scenario, hand_position) -> PhaseSegmenter:
    """The phase segmenter on the mocap stream ``hand_position``."""
    system = builder.AddNamedSystem("phase_segmenter", PhaseSegmenter(segmenter_for(scenario)))
    builder.Connect(hand_position, system.GetInputPort("hand_position"))
    return system


def add_safety(builder, handles, scenario, controller=None):
    """Speed and separation monitoring between the person's body (hand, forearm, upper arm,
    torso, head: every proximity geometry of the person's model) and the robot's links and
    gripper, from SceneGraph's signed distances; its speed scale drives the robot's
    ``controller``, whose commanded TCP speed it reads back (the same rule in every method with
    a robot; without one, the figures only, with the robot's measured speed)."""
    plant = handles.plant

    def geometries(*instances):
        return [
            (g, b)
            for m in instances
            for b in plant.GetBodyIndices(m)
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))
        ]

    tcp = plant.GetFrameByName("tcp", handles.gripper)
    person = geometries(handles.human)
    arm = {plant.GetBodyByName(name, handles.human).index() for name in human_model.ARM_BODIES}
    monitor = builder.AddNamedSystem(
        "safety_monitor",
        SpeedSeparationMonitor(
            person,
            geometries(handles.ur5e, handles.gripper),
            handles.scene_graph.model_inspector(),
            (tcp.body().index(), tcp.GetFixedPoseInBodyFrame().translation()),
            adapters.separation_parameters(scenario),
            period=scenario.robot.control_period,
            limbs=[b in arm for _, b in person],
        ),
    )
    builder.Connect(
        handles.scene_graph.get_query_output_port(), monitor.GetInputPort("query_object")
    )
    builder.Connect(plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(),
        monitor.GetInputPort("body_spatial_velocities"),
    )
    if controller is not None:
        builder.Connect(
            monitor.GetOutputPort("speed_scale"), controller.GetInputPort("speed_scale")
        )
        builder.Connect(controller.GetOutputPort("tcp_speed"), monitor.GetInputPort("robot_speed"))
    return monitor
