"""The one adapter from a :class:`diagrams.scenario.Scenario` to the systems' parameters.

The scenario dataclasses own every default. Each function here reads a scenario (or one of its
sections) and fills one system's parameter class, so that the LeafSystems and the offline tools
(``hrc predict``, ``hrc evaluate-intent``) are configured the same way. The systems' own
parameter classes carry no default that disagrees (tests/test_adapters_*.py).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from diagrams.layout import reach_grid
from diagrams.scenario import Intent, Oracle, PhaseOnly, Scenario, TurnTaking
from models.scene_models import BOX_WALL
from systems.anticipation_supervisor import INTENT, TURN_TAKING, SupervisorParams
from systems.gaze_behaviour import GazeBehaviour
from systems.gaze_tracker import TrackerParams
from systems.grid_abc import GridAbc
from systems.human_arm_generator import GeneratorParams
from systems.lcm_sensors import InboxParams
from systems.packing_task import BoxRegion
from systems.perception import MocapParams, ObjectParams
from systems.phase_segmenter import SegmenterParams
from systems.priors import PriorParams, PriorWeights
from systems.reach_onset import OnsetParams
from systems.reach_surrogate import load_surrogate
from systems.reach_tracker import ReachTracker
from systems.safety_monitor import SeparationParameters
from systems.simulated_human import HumanBehaviour
from systems.ur5e_differential_ik import MotionLimits

# ---------------------------------------------------------------------------------------------
# Estimator, priors and onset
# ---------------------------------------------------------------------------------------------


def grid_abc_for(scenario) -> GridAbc:
    """The scenario's :class:`GridAbc`: its ``estimator`` settings over its reach grid.

    Raises :class:`systems.reach_surrogate.SurrogateCoverageError` for a person or grid the
    surrogate's card does not cover (checked before the grid is computed) and ``ValueError``
    for bad settings.
    """
    cfg = scenario.estimator
    surrogate = load_surrogate(cfg.surrogate or None)
    surrogate.card.check_person(scenario.human.height)
    return GridAbc(
        surrogate,
        reach_grid(scenario),
        durations=cfg.durations or None,
        tolerance=cfg.tolerance,
        velocity_tolerance=cfg.velocity_tolerance,
        rate=cfg.observation_rate_hz,
        nuisance_draws=cfg.nuisance_draws,
        nuisance_seed=scenario.seed,
        window=cfg.window,
        kernel=cfg.kernel,
        fallback_quantile=cfg.fallback_quantile,
        threads=cfg.threads or None,
        heading_width=cfg.heading_width,
        heading_spread=cfg.heading_spread,
    )


def prior_params(scenario) -> PriorParams:
    """The scenario's prior settings (its ``estimator`` section, cube size and box; the gaze
    floor of its gaze sensor's kind)."""
    est = scenario.estimator
    head = scenario.perception.gaze_tracker == "head"
    return PriorParams(
        weights=PriorWeights(*map(float, est.prior_weights)),
        proximity_cov=float(est.proximity_cov),
        gaze_window=float(est.gaze_window),
        gaze_floor_angle=math.radians(
            float(est.gaze_floor_head_deg if head else est.gaze_floor_deg)
        ),
        gaze_recency=float(est.gaze_recency),
        gaze_tail_weight=float(est.gaze_tail_weight),
        gaze_tail_scale=float(est.gaze_tail_scale),
        gaze_break_angle=math.radians(float(est.gaze_break_deg)),
        gaze_exclude=(box_rectangle(scenario),),
        object_size=float(scenario.scene.cube_size),
    )


def box_rectangle(scenario) -> tuple[float, float, float, float]:
    """The box's outer footprint as an axis-aligned rectangle (cx, cy, half x, half y), m (yaw
    included), where a fixation is on the box (no cube lies there: ``scene.box_clearance``)."""
    s = scenario.scene
    hx, hy = s.box_inner_size[0] / 2 + BOX_WALL, s.box_inner_size[1] / 2 + BOX_WALL
    c, w = abs(math.cos(s.box_yaw)), abs(math.sin(s.box_yaw))
    box = (s.box_xy[0], s.box_xy[1], c * hx + w * hy, w * hx + c * hy)
    return tuple(round(float(v), 9) for v in box)


def onset_params(scenario) -> OnsetParams:
    """The onset detector as the estimator runs it: at the observation rate, default thresholds."""
    return OnsetParams(rate=float(scenario.estimator.observation_rate_hz))


def reach_tracker_for(scenario, abc: GridAbc | None = None) -> ReachTracker:
    """The estimator's per-frame loop for the scenario (``abc``: its grid ABC, if made already)."""
    return ReachTracker(abc if abc is not None else grid_abc_for(scenario), onset_params(scenario))


def person_pose(scenario) -> np.ndarray:
    """(x, y, yaw) of the person's base in the world: the proximity prior's ``human_pose``."""
    h = scenario.human
    return np.array([h.base_xy[0], h.base_xy[1], h.base_yaw], dtype=float)


def table_half(scenario) -> np.ndarray:
    """(2,) half extents of the table top, m: gaze hits beyond them are ignored."""
    return np.asarray(scenario.scene.table_size, dtype=float) / 2


# ---------------------------------------------------------------------------------------------
# Robot controller and supervisors
# ---------------------------------------------------------------------------------------------


def box_region(scenario: Scenario) -> BoxRegion:
    """The box of the scenario's scene (inner footprint, floor and rim heights)."""
    scene = scenario.scene
    ix, iy, depth = scene.box_inner_size
    return BoxRegion(
        center=(float(scene.box_xy[0]), float(scene.box_xy[1])),
        yaw=float(scene.box_yaw),
        inner_size=(float(ix), float(iy)),
        floor_z=float(BOX_WALL),
        rim_z=float(depth + BOX_WALL),
    )


def motion_limits(scenario: Scenario) -> MotionLimits:
    """How the robot moves: the ``robot`` section's speeds and the gripper's dwells, and the
    ``safety`` section's braking model."""
    robot = scenario.robot
    return MotionLimits(
        tcp_speed=robot.tcp_speed,
        tcp_acceleration=robot.tcp_acceleration,
        grasp_dwell=robot.grasp_dwell,
        release_dwell=robot.release_dwell,
        braking_deceleration=robot.tcp_speed / scenario.safety.braking_time,
        braking_delay=scenario.safety.braking_delay,
    )


# The anticipation supervisor's rule for each scenario method it runs (phase_only and oracle:
# the intent rules on another posterior).
_SUPERVISOR_RULES = {TurnTaking: TURN_TAKING, Intent: INTENT, PhaseOnly: INTENT, Oracle: INTENT}


def supervisor_params(scenario: Scenario) -> SupervisorParams:
    """The anticipation supervisor's parameters from the scenario's ``TurnTaking``, ``Intent``,
    ``PhaseOnly`` or ``Oracle`` method (each of its fields is the parameter of that name); a
    cube rests with its centre at half its edge length."""
    method = scenario.supervisor.method
    rule = _SUPERVISOR_RULES.get(type(method))
    if rule is None:
        raise ValueError(
            f"not a TurnTaking, Intent, PhaseOnly or Oracle method: {type(method).__name__}"
        )
    return SupervisorParams(method=rule, rest_z=scenario.scene.cube_size / 2, **dc.asdict(method))


# ---------------------------------------------------------------------------------------------
# Person, perception, segmenter and safety
# ---------------------------------------------------------------------------------------------


def human_behaviour(scenario) -> HumanBehaviour:
    """The simulated person's task behaviour: the ``human`` section and the scene's box zone."""
    h, s = scenario.human, scenario.scene
    base = HumanBehaviour()  # its reach families, slowed by movement_time_scale
    return HumanBehaviour(
        gaze=gaze_behaviour(scenario),
        next_lead=float(h.gaze_next_lead),
        robot_near=float(h.gaze_robot_near),
        grasp_dwell=h.grasp_dwell,
        release_dwell=h.release_dwell,
        robot_clearance=h.robot_clearance,
        withdraw_after=float(h.withdraw_after),
        choice_scale=h.choice_scale,
        mind_change_rate=float(h.mind_change_rate),
        mind_change_fraction=(float(h.mind_change_fraction[0]), float(h.mind_change_fraction[1])),
        reach=base.reach.scaled(float(h.movement_time_scale)),
        carry=base.carry.scaled(float(h.movement_time_scale)),
        box_zone_margin=s.box_zone_margin,
        box_zone_height=s.box_zone_height,
    )


def generator_params(scenario) -> GeneratorParams:
    """The human-arm generator's gains: the paper's (the scenario sets none of them)."""
    del scenario  # the same generator for every scenario: the surrogate was trained on it
    return GeneratorParams()


def mocap_params(scenario) -> MocapParams:
    """Hand motion capture at the observation rate (``perception`` section)."""
    p = scenario.perception
    return MocapParams(
        rate=scenario.estimator.observation_rate_hz,
        noise=p.mocap_noise,
        dropout_rate=p.dropout_rate,
        dropout_mean_frames=p.dropout_mean_frames,
    )


def pair(v) -> tuple[float, float]:
    """A [low, high] list as a pair of floats."""
    return float(v[0]), float(v[1])


def rad(v) -> tuple[float, float]:
    """A [low, high] list in degrees as a pair in radians."""
    return math.radians(v[0]), math.radians(v[1])


def gaze_behaviour(scenario) -> GazeBehaviour:
    """Where the person looks around a reach (``human`` section)."""
    h = scenario.human
    return GazeBehaviour(
        lead=pair(h.gaze_lead),
        look_ahead_rate=float(h.gaze_look_ahead_rate),
        look_ahead_time=pair(h.gaze_look_ahead_time),
        decision_rate=float(h.gaze_decision_rate),
        decision_glances=(int(h.gaze_decision_glances[0]), int(h.gaze_decision_glances[1])),
        glance_duration=pair(h.gaze_glance_duration),
        robot_glance_rate=float(h.gaze_robot_glance_rate),
        no_fixation_rate=float(h.gaze_no_fixation_rate),
    )


def gaze_params(scenario) -> TrackerParams:
    """The gaze sensor (``perception`` section, degrees to radians)."""
    p = scenario.perception
    return TrackerParams(
        kind=p.gaze_tracker,
        calibration=rad(p.gaze_calibration_deg),
        slippage=rad(p.gaze_slippage_deg),
        slippage_time=float(p.gaze_slippage_time),
        fixation_bias=rad(p.gaze_bias_deg),
        noise=math.radians(p.gaze_noise_deg),
        noise_dof=float(p.gaze_noise_dof),
        dropout_rate=float(p.gaze_dropout_rate),
        dropout_mean_frames=float(p.gaze_dropout_mean_frames),
        head_offset=rad(p.gaze_head_offset_deg),
    )


def object_params(scenario) -> ObjectParams:
    """The object detector's noise, clip and confidence range (``perception`` section)."""
    p = scenario.perception
    return ObjectParams(
        noise=p.object_noise,
        clip=p.object_clip,
        confidence_range=(float(p.object_confidence[0]), float(p.object_confidence[1])),
    )


def torso_noise(scenario) -> tuple[float, float]:
    """The torso tracker's (position noise, m; yaw noise, rad)."""
    p = scenario.perception
    return p.torso_noise, math.radians(p.torso_yaw_noise_deg)


def segmenter_params(scenario) -> SegmenterParams:
    """The phase segmenter's thresholds, at the observation rate."""
    return SegmenterParams(rate=scenario.estimator.observation_rate_hz)


def separation_parameters(scenario) -> SeparationParameters:
    """Speed and separation monitoring from the ``safety`` section and the robot's top speed."""
    safety = scenario.safety
    return SeparationParameters(
        reaction_time=safety.reaction_time,
        braking_delay=safety.braking_delay,
        braking_time=safety.braking_time,
        top_speed=scenario.robot.tcp_speed,
        intrusion=safety.intrusion,
        tracking_uncertainty=safety.tracking_uncertainty,
        robot_uncertainty=safety.robot_uncertainty,
        slowdown_band=safety.slowdown_band,
        stop_category=safety.stop_category,
        assumed_approach_speed=safety.assumed_approach_speed,
        acceleration_horizon=safety.acceleration_horizon,
        presumed_acceleration=safety.presumed_acceleration,
    )


def inbox_params(scenario) -> InboxParams:
    """The live service's inbox thresholds (``lcm`` section)."""
    c = scenario.lcm
    return InboxParams(stale_after=c.stale_after, max_lag=c.max_lag, restart_after=c.restart_after)
