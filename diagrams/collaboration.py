"""The collaboration Diagram and its simulation.

Built as a short list of named steps in a fixed order (Drake's hardware_sim style): the scene
(:mod:`diagrams.scene`: plant and scene graph, the models, finalize, the collision policy, the
shared attachment), the method's wiring (:data:`diagrams.methods.METHODS`, by the scenario's
``supervisor.method``), the task logger reading the agents' status ports, visualisation, build.
:func:`simulate` runs a scenario until the logger says the task is done (or to its duration, a
timeout) and returns a :class:`SimulationResult`; its :class:`RunSummary` is what
``summary.json`` holds. Nothing here prints (the CLI reports progress through a callback).
"""

from __future__ import annotations

import dataclasses as dc
import gc
import hashlib
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus

from diagrams import adapters, human_side, methods
from diagrams.scenario import Scenario
from diagrams.scene import SceneHandles, add_attachment, add_scene, cube_poses_port
from models import human_model, ur5e_model
from systems.attachment import SpatialForceAttachment
from systems.fluency_metrics import FluencyMetrics, fluency_metrics
from systems.intent_overlay import add_intent_overlay, with_legend
from systems.safety_monitor import SafetyLog
from systems.task_logger import TaskLog, TaskLogger
from systems.ur5e_differential_ik import Ur5eDifferentialIk


def scenario_sha256(scenario: Scenario) -> str:
    """The sha256 (hex) of the scenario as YAML (``yaml_dump_typed``): what a run summary
    records as the scenario it was made for."""
    return hashlib.sha256(yaml_dump_typed(scenario).encode()).hexdigest()


def make_meshcat() -> Meshcat:
    """Drake's Meshcat, listening on localhost only; made without Drake's "Meshcat listening
    for connections at ..." line (a replay alone serves nobody; ``hrc simulate --meshcat``
    prints the URL itself)."""
    drake_logger = logging.getLogger("drake")  # pydrake forwards its level to Drake's spdlog
    level = drake_logger.level
    drake_logger.setLevel(max(logging.WARNING, drake_logger.getEffectiveLevel()))
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    finally:
        drake_logger.setLevel(level)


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
    supervisor: object | None = None  # the AnticipationSupervisor (turn_taking, intent)
    inference: methods.IntentHandles | None = None  # the prior and estimator (intent)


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
            adapters.box_region(scenario),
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


# The default camera: above the table's -y side (the person on the left, the robot on the
# right), looking down at about 60 degrees on the cubes the person reaches, with a narrower
# field of view than three.js's 75 degrees, so the intent overlay's tiles read in a 1280 x 800
# window.
CAMERA_POSITION = (-0.25, -0.75, 1.45)
CAMERA_TARGET = (-0.2, 0.05, 0.0)
CAMERA_FOV_DEG = 50.0


def configure_view(meshcat: Meshcat, scenario: Scenario) -> None:
    """Floor grid under the person's feet, no axes triad, the default camera above the table."""
    meshcat.SetTransform("/Grid", RigidTransform([0.0, 0.0, -scenario.scene.table_height]))
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose(np.array(CAMERA_POSITION), np.array(CAMERA_TARGET))
    meshcat.SetProperty("/Cameras/default/rotated/<object>", "fov", CAMERA_FOV_DEG)


def add_visualization(builder: DiagramBuilder, handles: SceneHandles, scenario, meshcat):
    configure_view(meshcat, scenario)
    params = MeshcatVisualizerParams(
        publish_period=scenario.visualization.publish_period,
        role=Role.kProximity if scenario.visualization.show_collision else Role.kIllustration,
        prefix="visual" if not scenario.visualization.show_collision else "collision",
    )
    return MeshcatVisualizer.AddToBuilder(builder, handles.scene_graph, meshcat, params)


def MakeCollaborationDiagram(
    scenario: Scenario, meshcat: Meshcat | None = None, inference_builder=None
):
    """Builds the collaboration Diagram for ``scenario``; Meshcat is optional;
    ``inference_builder`` (``intent`` only) replaces the in-process robot side
    (:func:`diagrams.methods.add_inference`), e.g. by LCM to ``hrc serve``."""
    builder = DiagramBuilder()
    handles = add_scene(builder, scenario)
    attachment = add_attachment(builder, handles, scenario)
    extra = {} if inference_builder is None else {"inference_builder": inference_builder}
    wiring = methods.spec_of(scenario.supervisor.method).build(
        builder, handles, scenario, attachment, **extra
    )
    logger = add_task_logger(
        builder,
        handles,
        scenario,
        attachment,
        wiring.statuses,
        None if wiring.human is None else wiring.human.committed_cube,
    )
    visualizer = None
    if meshcat is not None:
        visualizer = add_visualization(builder, handles, scenario, meshcat)
        if wiring.inference is not None:
            add_intent_overlay(
                builder,
                meshcat,
                wiring.inference.estimator,
                gaze_ray=wiring.perception.gaze_ray,
                hand_position=wiring.perception.hand_position,
                chosen_cube=wiring.supervisor.GetOutputPort("chosen_cube"),
                object_positions=wiring.perception.object_positions,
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
        wiring.controller,
        wiring.human,
        wiring.perception,
        wiring.segmenter,
        wiring.supervisor,
        wiring.inference,
    )


@dc.dataclass
class RunSummary:
    """One run's figures, as ``summary.json`` holds them (:meth:`to_dict`, :meth:`write`).

    ``T`` is None when the run failed; the fluency figures (``FD``, ``RI``, ``HI``, ``H_IDLE``,
    ...) are written flat, each None where undefined. A run that raised (``error``) has only its
    method, seed, success, ``T`` and ``failure``. ``run`` ... ``scenario_sha256``, where set,
    follow: ``scenario_sha256`` (:func:`scenario_sha256`), ``method`` and ``seed`` say which run
    the summary belongs to, so a resumed experiment reuses it only for that run.
    """

    method: str
    seed: int
    success: bool
    T: float | None
    cubes_in_box: int | None = None
    cubes: int | None = None
    fluency: FluencyMetrics | None = None  # its T is not written: the logger's (rounded) T is
    conflicts: int = 0
    box_conflicts: int = 0
    aborts: int = 0  # ABORT commands the anticipation supervisor sent (0 without one)
    # The simulated person's re-targets because the robot took its cube, and its mid-reach
    # changes of mind (systems/simulated_human.py); None without a simulated person.
    retargets: int | None = None
    mind_changes: int | None = None
    min_separation: float | None = None
    # Speed and separation monitoring (systems/safety_monitor.py), None without a monitor:
    # ticks with the robot moving nearer than S_p (and of those, the ones with no slowing down
    # under way), the smallest surface separation (m), and the shares of ticks the robot was
    # slowed and stopped.
    safety_violations: int | None = None
    unbraked_violations: int | None = None
    min_surface_separation: float | None = None
    min_moving_separation: float | None = None  # the same while the robot moves
    slowed_share: float | None = None
    stopped_share: float | None = None
    sim_time: float = 0.0
    wall_time: float = 0.0
    real_time_factor: float = 0.0
    phases: dict = dc.field(default_factory=dict)
    waiting: dict | None = None  # per agent [[start, end], ...] of waiting (the task logger's)
    failure: str | None = None  # why the run failed (a timeout, an exception); None on success
    error: bool = False  # the run raised instead of finishing or timing out
    run: int | None = None  # the experiment's run index
    layout_seed: int | None = None  # the experiment's seed of the run's layout
    traceback: str | None = None  # the path of a raised run's traceback.txt
    scenario: str | None = None  # the scenario file (``hrc simulate --out``)
    scenario_sha256: str | None = None  # the simulated scenario's hash (:func:`scenario_sha256`)

    @classmethod
    def raised(cls, method: str, seed: int, e: BaseException) -> RunSummary:
        """The summary of a run that raised ``e``."""
        first = str(e).splitlines()[0] if str(e) else ""
        failure = f"error: {type(e).__name__}: {first}"
        return cls(method, seed, success=False, T=None, failure=failure, error=True)

    def to_dict(self) -> dict:
        """The JSON object of ``summary.json`` (keys in a fixed order)."""
        out = {"method": self.method, "seed": self.seed, "success": self.success, "T": self.T}
        if self.error:
            out.update(failure=self.failure, error=True)
        else:
            fluency = {} if self.fluency is None else self.fluency.as_dict()
            fluency.pop("T", None)
            out.update(
                cubes_in_box=self.cubes_in_box,
                cubes=self.cubes,
                **fluency,
                conflicts=self.conflicts,
                box_conflicts=self.box_conflicts,
                aborts=self.aborts,
                retargets=self.retargets,
                mind_changes=self.mind_changes,
                min_separation=self.min_separation,
                safety_violations=self.safety_violations,
                unbraked_violations=self.unbraked_violations,
                min_surface_separation=self.min_surface_separation,
                min_moving_separation=self.min_moving_separation,
                slowed_share=self.slowed_share,
                stopped_share=self.stopped_share,
                sim_time=self.sim_time,
                wall_time=self.wall_time,
                real_time_factor=self.real_time_factor,
                phases=self.phases,
            )
            if self.waiting is not None:
                out["waiting"] = self.waiting
            if self.failure is not None:
                out["failure"] = self.failure
        for key in ("run", "layout_seed", "traceback", "scenario", "scenario_sha256"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def write(self, path: str | Path) -> Path:
        """Writes :meth:`to_json` to ``path`` (through a temporary file beside it, so a reader
        never sees half a summary); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(self.to_json())
        tmp.replace(path)
        return path


@dc.dataclass
class SimulationResult:
    """What a run produced; :meth:`run_summary` is what ``summary.json`` holds."""

    method: str
    seed: int
    sim_time: float
    wall_time: float
    cube_poses_initial: np.ndarray  # (N, 7) [qw qx qy qz x y z] per cube
    cube_poses_final: np.ndarray
    log: TaskLog | None = None  # the task logger's record
    safety: SafetyLog | None = None  # the safety monitor's figures
    # The simulated person's (re-targets, mind changes), None without one.
    human_counts: tuple[int, int] | None = None
    scenario_sha256: str | None = None  # the simulated scenario's (:func:`scenario_sha256`)
    aborts: int = 0  # the anticipation supervisor's ABORT commands (0 without one)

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
        return fluency_metrics(
            self.log.phases, self.log.first_motion, self.log.finish_time, self.log.waits
        )

    def run_summary(self) -> RunSummary:
        """The run's figures (a timeout: ``success`` False, ``T`` None, and why)."""
        log = self.log
        summary = RunSummary(
            method=self.method,
            seed=self.seed,
            success=self.success,
            T=None if log is None else log.T,
            cubes_in_box=None if log is None else log.cubes_in_box,
            cubes=len(self.cube_poses_final),
            fluency=self.metrics(),
            conflicts=0 if log is None else log.conflicts,
            box_conflicts=0 if log is None else log.box_conflicts,
            aborts=self.aborts,
            min_separation=None if log is None else log.min_separation,
            sim_time=self.sim_time,
            wall_time=self.wall_time,
            real_time_factor=self.real_time_factor,
            phases={} if log is None else log.phases,
            waiting=None if log is None else log.waits,
            scenario_sha256=self.scenario_sha256,
        )
        if self.human_counts is not None:
            summary.retargets, summary.mind_changes = self.human_counts
        if self.safety is not None:
            summary.safety_violations = self.safety.violations
            summary.unbraked_violations = self.safety.unbraked
            summary.min_surface_separation = self.safety.min_separation
            summary.min_moving_separation = self.safety.min_moving_separation
            summary.slowed_share = self.safety.slowed_share
            summary.stopped_share = self.safety.stopped_share
        if not self.success:
            summary.failure = (
                f"timeout: {summary.cubes_in_box} of {summary.cubes} cubes rest in the box "
                f"after {self.sim_time:.1f} s"
            )
        return summary

    def summary(self) -> dict:
        """What ``summary.json`` holds: :meth:`run_summary` as a dict."""
        return self.run_summary().to_dict()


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
    before_replay: Callable[[SimulationResult], None] | None = None,
    inference_builder=None,
) -> SimulationResult:
    """Runs ``scenario`` until the task is done, or for ``duration`` (default: the scenario's)
    simulated seconds, a timeout (the result says so: ``success`` False, ``T`` None).

    ``html`` writes Meshcat's self-contained replay (a Meshcat is made if none is given), after
    ``before_replay(result)`` (e.g. writing the summary, so a failed replay keeps it);
    ``progress(t, duration)`` is called about every 0.1 s of simulated time;
    ``inference_builder``: as :func:`MakeCollaborationDiagram`'s.
    """
    duration = scenario.duration if duration is None else duration
    if html is not None and meshcat is None:
        meshcat = make_meshcat()
    built = MakeCollaborationDiagram(scenario, meshcat, inference_builder)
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
    result = SimulationResult(
        method=methods.spec_of(scenario.supervisor.method).name,
        seed=scenario.seed,
        sim_time=context.get_time(),
        wall_time=wall,
        cube_poses_initial=initial,
        cube_poses_final=cube_poses(built, context),
        log=logger.read(logger_context),
        safety=_safety_log(built, context),
        human_counts=_human_counts(built, context),
        scenario_sha256=scenario_sha256(scenario),
        aborts=_aborts(built, context),
    )
    if before_replay is not None:
        before_replay(result)
    if built.visualizer is not None and html is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
        replay = meshcat.StaticHtml()
        # The overlay's legend goes into the replay (Meshcat draws no text).
        Path(html).write_text(replay if built.inference is None else with_legend(replay))
    return result


def _human_counts(built: CollaborationDiagram, context) -> tuple[int, int] | None:
    """The simulated person's (re-targets, mind changes), where the diagram has one."""
    if built.human is None:
        return None
    human = built.human.human
    return human.counts(human.GetMyContextFromRoot(context))


def _aborts(built: CollaborationDiagram, context) -> int:
    """The anticipation supervisor's abort count, 0 where the method has none."""
    if built.supervisor is None:
        return 0
    return built.supervisor.aborts(built.supervisor.GetMyContextFromRoot(context))


def _safety_log(built: CollaborationDiagram, context) -> SafetyLog | None:
    """The safety monitor's figures, where the diagram has one."""
    try:
        monitor = built.diagram.GetSubsystemByName("safety_monitor")
    except RuntimeError:
        return None
    return monitor.read(monitor.GetMyContextFromRoot(context))
