"""The supervisor's methods: one registry from a method's scenario tag to its builder.

A method is a member of :data:`diagrams.scenario.SupervisorMethod` (its YAML tag, e.g.
``!Intent``); :data:`METHODS` maps each member's class to a :class:`MethodSpec` holding its name
(the snake case of the tag: ``TurnTaking`` -> ``turn_taking``) and its builder. A builder wires
both agents onto the scene (:mod:`diagrams.scene`) and returns a :class:`MethodWiring`, whose
``statuses`` the task logger reads:

* ``hold``: both arms' PDs hold their home postures; nobody grasps (a scene check);
* ``scripted``: joint waypoints through the PDs and timed grasp commands;
* ``solo_robot``: the robot's differential-IK controller, driven by a small supervisor, packs
  every cube while the human holds home;
* ``solo_human``: the simulated person packs every cube while the robot holds home;
* ``turn_taking`` and ``intent``: both pack together, the robot's anticipation supervisor
  deciding from what a real robot would measure (``intent`` with the prior and the ABC
  estimator);
* ``phase_only``: the intent supervisor on a uniform posterior over the cubes on the table (its
  rules without prediction; no estimator);
* ``oracle``: the intent supervisor on the simulated person's committed cube (ground truth, as a
  one-hot posterior): an upper bound, not a method a real robot can run.

Both arms are position-controlled through the plant's PD (``<drake:controller_gains>`` in their
URDFs).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from diagrams import adapters, human_side
from diagrams.adapters import grid_abc_for, prior_params
from diagrams.layout import robot_base_pose
from diagrams.scenario import (
    Hold,
    Intent,
    Oracle,
    PhaseOnly,
    Scenario,
    Scripted,
    SoloHuman,
    SoloRobot,
    TurnTaking,
)
from diagrams.scene import SceneHandles, cube_poses_port
from systems import packing_task
from systems.abc_intent_estimator import AbcIntentEstimator
from systems.anticipation_supervisor import AnticipationSupervisor
from systems.baseline_posteriors import OraclePosterior, UniformPosterior
from systems.prior_mixture import PriorMixture
from systems.solo_robot_supervisor import SoloRobotSupervisor
from systems.ur5e_differential_ik import Ur5eDifferentialIk


@dc.dataclass
class IntentHandles:
    """The robot's inference chain (``intent`` only)."""

    prior: PriorMixture
    estimator: AbcIntentEstimator


@dc.dataclass
class MethodWiring:
    """What a method's builder returns: each agent's status output port
    (``{"robot": port, "human": port}``) and the systems a caller may need."""

    statuses: dict
    controller: Ur5eDifferentialIk | None = None  # the robot's, where the method has one
    human: human_side.HumanHandles | None = None  # the simulated person, where there is one
    perception: human_side.PerceptionPorts | None = None
    segmenter: object | None = None  # the PhaseSegmenter on the mocap stream
    supervisor: AnticipationSupervisor | None = None  # turn_taking, intent, phase_only, oracle
    inference: IntentHandles | None = None  # intent


# A builder: (builder, scene handles, scenario, attachment) -> MethodWiring.
Builder = Callable[[DiagramBuilder, SceneHandles, Scenario, object], MethodWiring]


def hold_home(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``Hold`` method: both arms' PDs hold home; nobody grasps.

    Both agents' statuses say idle.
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
    return MethodWiring({agent: _idle_status(builder) for agent in ("robot", "human")})


def _hold_posture(builder: DiagramBuilder, plant, instance, q) -> None:
    """The arm's PD holds the posture ``q``."""
    desired = np.concatenate([q, np.zeros(len(q))])
    source = builder.AddSystem(ConstantVectorSource(desired))
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(instance))


def _idle_status(builder: DiagramBuilder):
    """An agent status output that says idle at home, holding nothing, from t = 0."""
    return builder.AddSystem(ConstantVectorSource(packing_task.idle_status())).get_output_port()


def replay_script(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``Scripted`` method: joint waypoints through the PDs, timed grasp commands.

    Each agent's status follows the script's ``phases`` rows (idle before the first), with each
    phase's exact start time.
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
    return MethodWiring(statuses)


def add_robot_controller(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> Ur5eDifferentialIk:
    """The UR5e's differential-IK controller, connected to the plant and the attachment (its
    task command is left for the method's supervisor)."""
    plant = handles.plant
    robot = scenario.robot
    cube_port = cube_poses_port(builder, handles)
    controller = builder.AddNamedSystem(
        "ur5e_differential_ik",
        Ur5eDifferentialIk(
            robot_base_pose(scenario),
            robot.home_posture,
            adapters.box_region(scenario),
            len(handles.cube_bodies),
            scenario.scene.cube_size,
            adapters.motion_limits(scenario),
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


def solo_robot(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``SoloRobot`` method: the robot's controller packs every cube; the human stands by in
    its rest posture."""
    plant = handles.plant
    robot = scenario.robot
    cube_port = cube_poses_port(builder, handles)
    controller = add_robot_controller(builder, handles, scenario, attachment)
    supervisor = builder.AddNamedSystem(
        "solo_robot_supervisor",
        SoloRobotSupervisor(
            len(handles.cube_bodies),
            adapters.box_region(scenario),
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
    human_side.add_safety(builder, handles, scenario, controller)
    # The person stands by with its arm at its side, clear of the table.
    _hold_posture(builder, plant, handles.human, scenario.human.rest_posture)
    release = builder.AddSystem(ConstantVectorSource([-1.0]))
    builder.Connect(release.get_output_port(), attachment.get_grasp_input_port("human"))
    statuses = {"robot": controller.GetOutputPort("status"), "human": _idle_status(builder)}
    return MethodWiring(statuses, controller=controller, perception=perception)


def solo_human(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``SoloHuman`` method: the simulated person packs every cube; the robot holds home.

    The person's hand and gaze are measured and the phase segmenter runs on the mocap stream, as
    in the collaborative methods (the robot uses neither)."""
    plant = handles.plant
    _hold_posture(builder, plant, handles.ur5e, scenario.robot.home_posture)
    release = builder.AddSystem(ConstantVectorSource([-1.0]))
    builder.Connect(release.get_output_port(), attachment.get_grasp_input_port("robot"))
    robot_status = _idle_status(builder)
    cube_port = cube_poses_port(builder, handles)
    human = human_side.add_simulated_human(
        builder, handles, scenario, attachment, robot_status, cube_port
    )
    perception = human_side.add_perception(builder, handles, scenario, human.human, cube_port)
    segmenter = human_side.add_segmenter(builder, scenario, perception.hand_position)
    human_side.add_safety(builder, handles, scenario)  # the figures only: the robot holds
    statuses = {"robot": robot_status, "human": human.status}
    return MethodWiring(statuses, human=human, perception=perception, segmenter=segmenter)


def collaborate(
    builder: DiagramBuilder,
    handles: SceneHandles,
    scenario: Scenario,
    attachment,
    posterior: str | None,
    inference_builder=None,
) -> MethodWiring:
    """The collaborative methods: both agents pack the cubes together.

    perception -> (the posterior) -> AnticipationSupervisor -> Ur5eDifferentialIk, with the
    phase segmenter on the mocap stream. ``posterior``: None (``turn_taking``: none), ``"abc"``
    (``intent``: PriorMixture -> AbcIntentEstimator), ``"uniform"`` (``phase_only``:
    :class:`~systems.baseline_posteriors.UniformPosterior` on the measured cubes) or
    ``"oracle"`` (:class:`~systems.baseline_posteriors.OraclePosterior` on the person's
    committed cube). The supervisor sees only the measurements, the estimated phase and the
    posterior; only the oracle's posterior is the person's ground truth.
    """
    n = len(handles.cube_bodies)
    cube_port = cube_poses_port(builder, handles)
    controller = add_robot_controller(builder, handles, scenario, attachment)
    human = human_side.add_simulated_human(
        builder, handles, scenario, attachment, controller.GetOutputPort("status"), cube_port
    )
    perception = human_side.add_perception(builder, handles, scenario, human.human, cube_port)
    segmenter = human_side.add_segmenter(builder, scenario, perception.hand_position)
    monitor = human_side.add_safety(builder, handles, scenario, controller)
    supervisor = builder.AddNamedSystem(
        "anticipation_supervisor",
        AnticipationSupervisor(
            adapters.supervisor_params(scenario),
            n,
            adapters.box_region(scenario),
            scenario.robot.base_xyz[:2],
            scenario.robot.control_period,
        ),
    )
    inference = None
    if posterior == "abc":
        add = add_inference if inference_builder is None else inference_builder
        inference = add(builder, handles, scenario, perception, segmenter, supervisor)
    elif posterior == "uniform":
        prm = supervisor.params
        uniform = builder.AddNamedSystem(
            "uniform_posterior",
            UniformPosterior(
                n, adapters.box_region(scenario), prm.rest_z, prm.lift_tolerance, prm.min_confidence
            ),
        )
        builder.Connect(perception.object_positions, uniform.GetInputPort("object_positions"))
        builder.Connect(perception.object_confidence, uniform.GetInputPort("object_confidence"))
        builder.Connect(
            uniform.GetOutputPort("object_probabilities"),
            supervisor.GetInputPort("object_probabilities"),
        )
    elif posterior == "oracle":
        oracle = builder.AddNamedSystem("oracle_posterior", OraclePosterior(n))
        builder.Connect(human.committed_cube, oracle.GetInputPort("committed_cube"))
        builder.Connect(
            oracle.GetOutputPort("object_probabilities"),
            supervisor.GetInputPort("object_probabilities"),
        )
    elif posterior is not None:
        raise ValueError(f"unknown posterior {posterior!r}")
    builder.Connect(segmenter.GetOutputPort("phase"), supervisor.GetInputPort("human_phase"))
    builder.Connect(
        segmenter.GetOutputPort("phase_start"), supervisor.GetInputPort("human_phase_start")
    )
    builder.Connect(perception.object_positions, supervisor.GetInputPort("object_positions"))
    builder.Connect(perception.object_confidence, supervisor.GetInputPort("object_confidence"))
    builder.Connect(perception.hand_position, supervisor.GetInputPort("hand_position"))
    builder.Connect(controller.GetOutputPort("status"), supervisor.GetInputPort("robot_status"))
    # A robot held at the safety stop by a resting hand gives its cube up (the yield).
    builder.Connect(monitor.GetOutputPort("speed_scale"), supervisor.GetInputPort("speed_scale"))
    builder.Connect(
        supervisor.GetOutputPort("task_command"), controller.GetInputPort("task_command")
    )
    statuses = {"robot": controller.GetOutputPort("status"), "human": human.status}
    return MethodWiring(statuses, controller, human, perception, segmenter, supervisor, inference)


def add_intent_chain(
    builder: DiagramBuilder, scenario: Scenario, n: int, sensors, reach_gate
) -> IntentHandles:
    """The prior mixture and the ABC estimator on the perception streams ``sensors`` (a
    :class:`~diagrams.human_side.PerceptionPorts`) and the segmenter's ``reach_gate``: the
    robot's inference chain, the same in the simulation and in ``hrc serve``."""
    s = scenario.scene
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
    builder.Connect(sensors.human_pose, prior.GetInputPort("human_pose"))
    builder.Connect(sensors.gaze_ray, prior.GetInputPort("gaze_ray"))
    builder.Connect(sensors.object_positions, prior.GetInputPort("object_positions"))
    builder.Connect(sensors.object_confidence, prior.GetInputPort("object_confidence"))
    # Evaluated only when the posterior is (the supervisor reads it when it decides).
    builder.Connect(
        prior.GetOutputPort("prior_log_weights"), estimator.GetInputPort("prior_log_weights")
    )
    builder.Connect(sensors.hand_position, estimator.GetInputPort("hand_position"))
    builder.Connect(reach_gate, estimator.GetInputPort("reach_gate"))
    builder.Connect(sensors.object_positions, estimator.GetInputPort("object_positions"))
    return IntentHandles(prior, estimator)


def add_inference(
    builder: DiagramBuilder,
    handles: SceneHandles,
    scenario: Scenario,
    perception,
    segmenter,
    supervisor,
) -> IntentHandles | None:
    """The in-process robot side: :func:`add_intent_chain` on the perception streams, the
    posterior to the supervisor. (``hrc simulate --lcm`` swaps it for LCM publishers and a
    receiver of ``hrc serve``'s replies, :func:`diagrams.serve.lcm_inference`.)"""
    inference = add_intent_chain(
        builder,
        scenario,
        len(handles.cube_bodies),
        perception,
        segmenter.GetOutputPort("reach_gate"),
    )
    builder.Connect(
        inference.estimator.GetOutputPort("object_probabilities"),
        supervisor.GetInputPort("object_probabilities"),
    )
    return inference


def turn_taking(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``TurnTaking`` method: :func:`collaborate` without the inference."""
    return collaborate(builder, handles, scenario, attachment, None)


def phase_only(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``PhaseOnly`` method: :func:`collaborate` with a uniform posterior (no estimator)."""
    return collaborate(builder, handles, scenario, attachment, "uniform")


def oracle(
    builder: DiagramBuilder, handles: SceneHandles, scenario: Scenario, attachment
) -> MethodWiring:
    """The ``Oracle`` method: :func:`collaborate` with the person's committed cube as the
    posterior (ground truth: an upper bound)."""
    return collaborate(builder, handles, scenario, attachment, "oracle")


def intent(
    builder: DiagramBuilder,
    handles: SceneHandles,
    scenario: Scenario,
    attachment,
    inference_builder=None,
) -> MethodWiring:
    """The ``Intent`` method: :func:`collaborate` with the prior and the ABC estimator
    (``inference_builder``: in process by default, see :func:`add_inference`)."""
    return collaborate(builder, handles, scenario, attachment, "abc", inference_builder)


def method_name(method) -> str:
    """The snake case of a method's class name (``SoloRobot`` -> ``solo_robot``); ``method``
    a method or its class."""
    name = (method if isinstance(method, type) else type(method)).__name__
    return "".join("_" + c.lower() if c.isupper() else c for c in name).lstrip("_")


@dc.dataclass(frozen=True)
class MethodSpec:
    """One method: its scenario class (the YAML tag) and its builder."""

    tag: type
    build: Builder

    @property
    def name(self) -> str:
        return method_name(self.tag)


# Every member of diagrams.scenario.SupervisorMethod, by class.
METHODS: dict[type, MethodSpec] = {
    spec.tag: spec
    for spec in [
        MethodSpec(Hold, hold_home),
        MethodSpec(Scripted, replay_script),
        MethodSpec(SoloRobot, solo_robot),
        MethodSpec(SoloHuman, solo_human),
        MethodSpec(TurnTaking, turn_taking),
        MethodSpec(Intent, intent),
        MethodSpec(PhaseOnly, phase_only),
        MethodSpec(Oracle, oracle),
    ]
}


def spec_of(method) -> MethodSpec:
    """The :class:`MethodSpec` of a scenario's ``supervisor.method``."""
    try:
        return METHODS[type(method)]
    except KeyError:
        raise ValueError(f"no builder for the method {type(method).__name__}") from None


def by_name() -> dict[str, MethodSpec]:
    """Snake-case name -> :class:`MethodSpec`, in the registry's order."""
    return {spec.name: spec for spec in METHODS.values()}
