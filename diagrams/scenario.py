"""The scenario schema: one dataclass tree, loaded from YAML with Drake's ``yaml_load_typed``.

Every field has a default and a one-line comment. Drake's own ``MultibodyPlantConfig`` and
``SimulatorConfig`` are embedded as they are; the supervisor's method is a tagged union
(``method: !Hold {}``). Loading goes through :func:`load_scenario`, which checks the raw YAML
against the schema first, so every error names the file, the dotted field and the problem
(``default.yaml: human.heigth: unknown field (did you mean 'height'?)``), then checks values
(shapes, ranges, cube overlaps, reachability) with :func:`validate_scenario`.

Frames: world origin at the centre of the table top, z up, +x from the human's
end towards the robot's end, +y to the human's left. Metres, seconds, radians.
"""

import dataclasses as dc
import difflib
import math
import re
import reprlib
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder

from diagrams import layout
from diagrams.errors import ScenarioError
from models import SURROGATE_DIR, human_model, ur5e_model
from models.scene_models import BOX_WALL, DEFAULT_CUBE_MASS, DEFAULT_CUBE_SIZE, MAX_CUBES
from systems import surrogate_card
from systems.rates import OBSERVATION_RATE

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"
# The longest run, simulated s (the whole task takes about a minute; a longer limit only lets a
# stuck run go on for hours).
MAX_DURATION = 3600.0


def _shape(*dims):
    """Field metadata: the array shape a list field must have (None: any length)."""
    return {"shape": dims}


# ----------------------------------------------------------------------------- sections


HANDS = ("left", "right")  # human.hand


@dc.dataclass
class SceneConfig:
    """The table, the box and the cubes."""

    # Table top extent along x (human to robot) and y, m.
    table_size: list[float] = dc.field(default_factory=lambda: [0.9, 1.2], metadata=_shape(2))
    # Height of the table top above the floor the human stands on, m.
    table_height: float = 0.90
    # Box centre on the table (x, y), m, and its yaw about z, rad.
    box_xy: list[float] = dc.field(default_factory=lambda: [-0.05, 0.48], metadata=_shape(2))
    box_yaw: float = 0.0
    # Inner x, y size and depth of the open-top box, m.
    box_inner_size: list[float] = dc.field(
        default_factory=lambda: [0.26, 0.26, 0.10], metadata=_shape(3)
    )
    # How many cubes lie on the table (at most 16).
    cube_count: int = 16
    # Cube edge length, m, and mass, kg.
    cube_size: float = DEFAULT_CUBE_SIZE
    cube_mass: float = DEFAULT_CUBE_MASS
    # Smallest edge-to-edge gap between two cubes, m ("5 cm apart").
    min_edge_gap: float = 0.05
    # Smallest gap between a cube and the box's outer wall, m.
    box_clearance: float = 0.04
    # The region both arms reach, as a convex polygon of world (x, y) vertices, counter-clockwise.
    cube_region: list[list[float]] = dc.field(
        default_factory=lambda: [
            [-0.36, -0.22],
            [-0.10, -0.22],
            [0.03, -0.05],
            [0.03, 0.32],
            [-0.20, 0.52],
            [-0.36, 0.52],
        ],
        metadata=_shape(None, 2),
    )
    # Explicit cubes as rows [x, y, yaw]; empty: a seeded random layout in cube_region.
    cubes: list[list[float]] = dc.field(default_factory=list, metadata=_shape(None, 3))
    # The box zone (box conflicts): the inner footprint grown by this margin on every side, m.
    box_zone_margin: float = 0.08
    # and up to this height above the table top, m.
    box_zone_height: float = 0.30


@dc.dataclass
class HumanConfig:
    """The person: a 9-DoF torso and one arm, standing at the table's -x end."""

    # Body height, m; every segment scales with it.
    height: float = human_model.DEFAULT_HEIGHT
    # The reaching hand, "left" or "right": the person's arm model is the left arm or its
    # mirror image across the sagittal plane, and the estimator reads a right hand as the
    # mirror image of its (left-arm) model (the reach grid and the surrogate's reaches are
    # reflected).
    hand: str = "left"
    # Floor point between the feet, world (x, y), m.
    base_xy: list[float] = dc.field(default_factory=lambda: [-0.60, 0.0], metadata=_shape(2))
    # Heading about z, rad (0 faces +x, towards the robot).
    base_yaw: float = 0.0
    # Home posture, 9 joint angles in human_model.HUMAN_JOINTS order, rad.
    home_posture: list[float] = dc.field(
        default_factory=lambda: list(human_model.HOME_POSTURE), metadata=_shape(9)
    )
    # The posture the person holds when it takes no part (solo_robot), 9 joint angles, rad.
    rest_posture: list[float] = dc.field(
        default_factory=lambda: list(human_model.REST_POSTURE), metadata=_shape(9)
    )
    # The simulated person's task behaviour (systems/simulated_human.py); alone it packs 16
    # cubes in about 51 s against the paper's 57 s (benchmarks/bench_solo_human.py; about 59 s
    # with gaze_next_lead 0, a still pause for the whole look before every reach).
    # Gaze around a reach (systems/gaze_behaviour.py). The first fixation on the target leads the
    # hand by this long, s, uniform (about 0.5 s: Land, Mennie & Rusted 1999; Johansson et al.
    # 2001); gaze leaves it for the box as the grasp closes.
    gaze_lead: list[float] = dc.field(default_factory=lambda: [0.4, 0.7], metadata=_shape(2))
    # Gaze leaves for the next cube this long, s, before the retreat from the box ends (about
    # 0.6 s before the current action ends: Land, Mennie & Rusted 1999): the person chooses and
    # starts looking while its hand is still moving, so the next reach follows without the whole
    # look as a still pause. 0: it chooses only once the hand is home and stands still for its
    # whole look.
    gaze_next_lead: float = 0.6
    # Share of reaches after a look-ahead fixation on a cube used later, and how long before the
    # hand moves, s (about 20 %, seconds early: Mennie, Hayhoe & Sullivan 2007).
    gaze_look_ahead_rate: float = 0.2
    gaze_look_ahead_time: list[float] = dc.field(
        default_factory=lambda: [1.0, 3.0], metadata=_shape(2)
    )
    # Share of reaches that start with decision glances, and how many (one to three candidates:
    # Huang et al. 2015), at cubes drawn by the person's choice weights (the share has no
    # published figure: a parameter to sweep).
    gaze_decision_rate: float = 0.5
    gaze_decision_glances: list[int] = dc.field(default_factory=lambda: [1, 3])
    # Duration of every glance (decision, look-ahead, robot), s, uniform.
    gaze_glance_duration: list[float] = dc.field(
        default_factory=lambda: [0.15, 0.35], metadata=_shape(2)
    )
    # Share of reaches with a monitoring glance at the robot's tool when it moves within
    # gaze_robot_near m of the target (no published figure: swept).
    gaze_robot_glance_rate: float = 0.3
    gaze_robot_near: float = 0.3
    # Share of reaches with no target fixation at all (swept over 0-15 %).
    gaze_no_fixation_rate: float = 0.05
    # The hand closing on a cube and opening above the box, s.
    grasp_dwell: float = 0.15
    release_dwell: float = 0.10
    # Never commit to a cube the robot's tool is this close to, m (it waits instead).
    robot_clearance: float = 0.20
    # Idle this long, s, with nothing it may take, the person draws its hand back by
    # withdraw_offset (m, in its own frame: x forward, z up) from home, out of the way of a
    # robot that the safety stop would otherwise hold beside the resting hand.
    withdraw_after: float = 1.0
    withdraw_offset: list[float] = dc.field(
        default_factory=lambda: [-0.12, 0.0, 0.10], metadata=_shape(3)
    )
    # Preference for near cubes: choice weight exp(-distance / choice_scale), m.
    choice_scale: float = 0.10
    # Share of reaches in which the person changes its mind part-way (to another cube, by its
    # choice weights), and when: a fraction of the reach's duration, uniform in [low, high] (no
    # published figure: a parameter to sweep; 0 never).
    mind_change_rate: float = 0.0
    mind_change_fraction: list[float] = dc.field(
        default_factory=lambda: [0.2, 0.8], metadata=_shape(2)
    )
    # The person's reach, transport and retreat durations times this (1: the human-like family
    # of systems/human_reach.py; above 1 a slower person).
    movement_time_scale: float = 1.0


@dc.dataclass
class RobotConfig:
    """The UR5e on the table's +x end, with its soft gripper."""

    # base_link position on the table, world (x, y, z), m.
    base_xyz: list[float] = dc.field(default_factory=lambda: [0.33, 0.0, 0.0], metadata=_shape(3))
    # base_link yaw about z, rad.
    base_yaw: float = ur5e_model.UR5E_BASE_YAW
    # Home posture, 6 joint angles in ur5e_model.UR5E_JOINTS order, rad.
    home_posture: list[float] = dc.field(
        default_factory=lambda: list(ur5e_model.HOME_POSTURE), metadata=_shape(6)
    )
    # Top TCP speed along a segment, m/s, and its acceleration and braking, m/s^2 (calibrated so
    # one pick-and-place takes the paper's 4.03 s on the default scene).
    tcp_speed: float = 1.0
    tcp_acceleration: float = 4.5
    # The soft gripper's closing and opening times, s.
    grasp_dwell: float = 0.2
    release_dwell: float = 0.15
    # Controller (differential IK) update period, s.
    control_period: float = 0.01


@dc.dataclass
class SafetyConfig:
    """Speed and separation monitoring (ISO/TS 15066:2016, 5.5.4) between the person's body
    and the robot's surfaces, the same rule in every method (systems/safety_monitor.py):
    S_p = S_h + S_r + S_s + C + Z_d + Z_r with the robot's measured TCP speed."""

    # T_r, s: the monitoring chain from a body moving to the robot asked to stop. The UR
    # safety system's position-based functions detect in 100 ms (UR5/CB3 user manual, 5.1,
    # worst-case detection times), plus one 30 Hz tracking frame (33 ms) and the 10 ms monitor
    # and control periods.
    reaction_time: float = 0.15
    # The stop the monitor asks for (IEC 60204-1): 2, a protective (safeguard) stop with drive
    # power kept, as UR's safeguard stop input performs; 1, the drives switched off once
    # stopped, so the robot resumes only once its full speed is allowed again. Both decelerate
    # along the path (UR5/CB3 user manual, 5.3.1).
    stop_category: int = 2
    # t_b, s: braking starts within 24 ms of a category 1 or 2 stop (UR5/CB3 user manual,
    # 5.3.1, monitoring of safety inputs).
    braking_delay: float = 0.024
    # From the top TCP speed to rest once braking, s (the braking model: a constant deceleration
    # tcp_speed / braking_time along the path). The UR5/CB3 user manual's category 0 stops at
    # full speed (joints at 183 deg/s), full extension and payload take 244, 530 and 164 ms for
    # joints 0, 1 and 2 (Appendix A); its safety system requires a category 1 or 2 stop to
    # decelerate from the maximum joint speed to rest within 500 ms (5.3.1). At the UR5e's
    # 850 mm reach the slowest, the shoulder's 530 ms from 183 deg/s (3.19 rad/s), stops the
    # 1 m/s TCP (1.18 rad/s at the shoulder) in 0.53 * 1.18 / 3.19 = 0.20 s. (The UR5e
    # hardware manual, ch. 9, gives its stops as graphs by speed, extension and payload.)
    braking_time: float = 0.2
    # C, m: intrusion per ISO 13855:2010 (protective devices of detection capability d up to
    # 40 mm): C = 8 (d - 14 mm), 0 for a device that resolves a finger (d = 14 mm), as the body
    # model's tracking does; and the separation is measured from the hand's geometry, which
    # reaches to the fingertips, so no tracked-point-to-fingertip length is left over. (With
    # d = 24 mm it would be 80 mm.)
    intrusion: float = 0.0
    # Z_d, m: the person tracking's error: the mocap's per-axis noise (perception.mocap_noise,
    # 1 mm) at 3 sigma over three axes is 5 mm; doubled for the body model's fit.
    tracking_uncertainty: float = 0.01
    # Z_r, m: the robot's position error: the monitor reads the robot's joints (encoders; the
    # UR5e's pose repeatability is 0.03 mm, ISO 9283, UR5e technical specifications) and its
    # collision geometry; the joint PD tracks its command within a few mm. (A monitor built on
    # the UR safety system's own position functions would take their 40 mm accuracy, UR
    # e-Series hardware manual, functional safety table.)
    robot_uncertainty: float = 0.01
    # m: the robot's allowed speed is the largest whose S_p fits the separation less this band
    # (at the top speed; it shrinks with the speed), so it slows down before S_p is reached and
    # stops only when even a still robot's does not.
    slowdown_band: float = 0.05
    # v_h in S_h is at least this, m/s: 0, the body part's measured approach speed (ISO/TS 15066
    # allows the monitored speed); 1.6, ISO 13855's approach speed for a person not monitored.
    assumed_approach_speed: float = 0.0
    # s: a stop is sized for each body part's approach speed extrapolated with its measured
    # acceleration over this time (the reaction time T_r, during which the person keeps
    # speeding up before the robot brakes; ISO/TS 15066 eq. 1 integrates v_h over T_r + T_s,
    # its constant-speed form assumes none), and at most ISO 13855's 2 m/s hand speed.
    acceleration_horizon: float = 0.15
    # m/s^2: for the arm (hand, forearm, upper arm) that acceleration is at least this, so a
    # still hand counts as starting towards the robot (3 m/s^2 over 0.15 s: 0.45 m/s). The
    # simulated reaches reach 10-20 m/s^2 in their first 50 ms; 3 m/s^2 is the least that kept
    # every checked run free of violations (docs/decisions.md).
    presumed_acceleration: float = 3.0


@dc.dataclass
class PerceptionConfig:
    """The robot's sensors of the person and the cubes (systems/perception.py), each sampled at
    ``estimator.observation_rate_hz`` with seeded noise."""

    # Mocap of the hand: per-axis Gaussian noise, m.
    mocap_noise: float = 0.001
    # Probability that a mocap dropout starts at a frame, and its mean length (geometric), frames.
    dropout_rate: float = 0.02
    dropout_mean_frames: float = 2.0
    # Gaze sensor (systems/gaze_tracker.py): "eye" (a head-mounted eye tracker) or "head" (head
    # pose only, as the paper's head markers).
    gaze_tracker: str = "eye"
    # Calibration bias of a recording, deg, magnitude uniform (indoor accuracy of head-mounted
    # eye trackers 0.8-1.4 deg: MacInnes et al. 2018).
    gaze_calibration_deg: list[float] = dc.field(
        default_factory=lambda: [0.8, 1.4], metadata=_shape(2)
    )
    # Eye tracker slipping on the head: a drift growing to this, deg, over gaze_slippage_time s
    # (0.8-3.1 deg: Niehorster et al. 2020).
    gaze_slippage_deg: list[float] = dc.field(
        default_factory=lambda: [0.8, 3.1], metadata=_shape(2)
    )
    gaze_slippage_time: float = 60.0
    # Eye tracker: bias per fixation, deg, magnitude uniform.
    gaze_bias_deg: list[float] = dc.field(default_factory=lambda: [0.0, 1.0], metadata=_shape(2))
    # Head pose only: the head's direction departs from the gaze by this, deg, per fixation
    # ("several degrees": Pelz, Hayhoe & Loeber 2001).
    gaze_head_offset_deg: list[float] = dc.field(
        default_factory=lambda: [3.0, 8.0], metadata=_shape(2)
    )
    # Frame noise: Student-t of this scale, deg, with this many degrees of freedom (heavy
    # tails; 0: Gaussian, the scale then its RMS).
    gaze_noise_deg: float = 0.5
    gaze_noise_dof: float = 3.0
    # Lost samples (blinks, a lost pupil): a dropout starts at a frame with this probability and
    # lasts a geometric number of frames of this mean (about 7 % of samples; 5-10 % is usual).
    gaze_dropout_rate: float = 0.02
    gaze_dropout_mean_frames: float = 4.0
    # Object detector: per-axis Gaussian noise of the cube centres, m, clipped to +-this, m (the
    # paper's "+-5 mm precision"), and a detection confidence uniform in this range.
    object_noise: float = 0.0025
    object_clip: float = 0.005
    object_confidence: list[float] = dc.field(
        default_factory=lambda: [0.7, 1.0], metadata=_shape(2)
    )
    # Torso tracker (the proximity prior's "human pose"): per-axis noise, m, and yaw noise, deg.
    torso_noise: float = 0.005
    torso_yaw_noise_deg: float = 1.0


@dc.dataclass
class EstimatorConfig:
    """The intent estimator (systems/abc_intent_estimator.py) and its priors."""

    # Rate of hand observations and estimator updates, Hz (the paper's 30 Hz).
    observation_rate_hz: float = OBSERVATION_RATE
    # Surrogate folder (weights + card.json); empty: the shipped models/surrogate/.
    surrogate: str = ""
    # Fixed durations of the generator reference of the grid's rows, s (one block of rows per
    # duration, within the surrogate's trained range); empty: each row's duration is drawn from
    # the Fitts prior given the start-target distance (systems/reach_nuisance.py).
    durations: list[float] = dc.field(default_factory=list, metadata=_shape(None))
    # Nuisance draws per cell (rows = cells x draws) when the durations are drawn; the draws
    # (duration scatter, speed peak, lift, bow, correction) come from the scenario's seed.
    nuisance_draws: int = 5
    # A velocity error of this much, m/s, weighs as a position error of ``tolerance`` in the
    # similarity (0: positions only); calibrated with ``tolerance`` on the generator's own
    # held-out reaches (diagrams/calibrate_likelihood.py).
    velocity_tolerance: float = 0.10
    # Similarity: a Gaussian kernel over the last 10 points. ``tolerance`` and
    # ``velocity_tolerance`` are the best mean log score of the posterior mass near the true
    # target on 200 of the generator's held-out reaches (``python -m
    # diagrams.calibrate_likelihood``, tuning seed 1; never the intent evaluation's families or
    # seeds).
    # RMS windowed error of an accepted row (the Gaussian kernel's scale), m.
    tolerance: float = 0.06
    # Observed points in the windowed MSE.
    window: int = 10
    # "uniform" (accept/reject) or "gaussian".
    kernel: str = "gaussian"
    # When no row is within the tolerance, the tolerance widens to this quantile of the rows'
    # windowed errors (the fallback). 0: the best row's error, the smallest tolerance that
    # accepts a row; chosen on tuning seeds by the Brier score (0 against 1e-6, 1e-4, 1e-3 and
    # 0.01: the widest fallbacks left the posterior flattest and scored worst).
    fallback_quantile: float = 0.0
    # The heading likelihood (systems/grid_abc.py): a cell ``along`` m ahead of the hand's
    # direction of travel and ``perp`` across it weighs exp(-perp^2 / 2 (width^2 + (spread
    # along)^2)). A floor of a path's bow (a few cm, Atkeson & Hollerbach 1985) and an angular
    # spread of a few degrees (Gordon, Ghilardi & Ghez 1994); the pair with the best mean log
    # probability of the true cube on the person's tuning layouts 70,000-70,047, motion alone
    # (``python -m diagrams.heading_tuning``). ``heading_width`` 0: no heading term.
    heading_width: float = 0.02
    heading_spread: float = 0.1
    # A cell's mass goes to the nearest cube within this distance, m.
    object_radius: float = 0.05
    # Torch threads of the first inference (1: about 3 ms and immune to a busy core; 0: torch's).
    threads: int = 1
    # Prior mixture weights [proximity, gaze, objects] (systems/prior_mixture.py); a component
    # without data drops out and the rest renormalise. The gaze weight was chosen on tuning
    # seeds 0-9 (``python -m diagrams.gaze_tuning``: the candidate with the highest mean log
    # probability of the true cube, realistic eye tracker and head pose pooled), keeping the
    # proximity-to-objects ratio 1 : 4.
    prior_weights: list[float] = dc.field(
        default_factory=lambda: [0.004, 0.98, 0.016], metadata=_shape(3)
    )
    # Covariance of the proximity prior N(mu_human, c I), m^2 (the paper's 0.1).
    proximity_cov: float = 0.1
    # Gaze-table hits of the last this many seconds make the gaze prior (systems/priors.py),
    # each weighted exp(-age / gaze_recency) (s).
    gaze_window: float = 1.0
    gaze_recency: float = 0.3
    # The tracker's accuracy, deg: the floor of each fixation's spread in the gaze prior, for an
    # eye tracker (its calibration, slippage and fixation biases together) and for head pose
    # (the head points 3-8 deg off the gaze: perception.gaze_head_offset_deg).
    gaze_floor_deg: float = 2.5
    gaze_floor_head_deg: float = 6.0
    # Each fixation's heavy tail: this share of its weight on a mode gaze_tail_scale times wider.
    gaze_tail_weight: float = 0.2
    gaze_tail_scale: float = 3.0
    # A turn of the gaze ray by more than this, deg, starts a new fixation.
    gaze_break_deg: float = 4.0


@dc.dataclass
class Hold:
    """Both agents hold their home postures (a scene check; no task is done)."""


@dc.dataclass
class Scripted:
    """Both agents replay joint-space waypoints and timed grasp commands (for demos and tests).

    An agent without waypoints holds home; between waypoints joints move on a cubic that keeps
    the waypoints' shape (no overshoot), and stay at the last one.
    """

    # Human waypoints, rows [t, q_0 .. q_8] (s, rad), t increasing.
    human_waypoints: list[list[float]] = dc.field(default_factory=list, metadata=_shape(None, 10))
    # Robot waypoints, rows [t, q_0 .. q_5] (s, rad), t increasing.
    robot_waypoints: list[list[float]] = dc.field(default_factory=list, metadata=_shape(None, 7))
    # Grasp commands, rows [t, holder, cube]: holder 0 robot, 1 human; cube -1 releases.
    grasps: list[list[float]] = dc.field(default_factory=list, metadata=_shape(None, 3))
    # Ground-truth phases the script claims, rows [t, holder, phase, cube] (phase codes of
    # systems/packing_task.py: 0 idle .. 5 retreat); each holds until the holder's next row.
    phases: list[list[float]] = dc.field(default_factory=list, metadata=_shape(None, 4))


@dc.dataclass
class SoloRobot:
    """The robot packs every cube into the box by itself, nearest to its base first; the human
    stays home (the paper's "solo robot" baseline)."""

    # How many times one cube may be commanded before the robot gives it up.
    max_attempts: int = 3


@dc.dataclass
class SoloHuman:
    """The person packs every cube into the box by itself; the robot stays home (the paper's
    "solo human" baseline)."""


@dc.dataclass
class TurnTaking:
    """The paper's collaborative baseline: the robot starts a pick-and-place (the cube nearest
    its base) when the human starts a retreat, or when the human has waited idle at home."""

    # The human idle at home this long counts as waiting: the robot goes, s (longer than the
    # person's 0.4-0.7 s target fixation before a reach; its decision glances, when it makes
    # them, add 0.15-1 s).
    idle_patience: float = 1.0
    # How many times one cube may be commanded before the robot gives it up.
    max_attempts: int = 3


@dc.dataclass
class IntentRules:
    """The intent supervisor's rules and thresholds (``systems/anticipation_supervisor.py``),
    shared by ``Intent``, ``PhaseOnly`` and ``Oracle``, which differ only in the target
    probabilities the rules read."""

    # A cube is safe to take when the target probability of it and of every cube within
    # conflict_distance of it sums below this (16 cubes under a flat posterior: 0.06 each).
    threshold: float = 0.05
    # Cubes above this probability are "still likely": the robot picks the safe cube farthest
    # from them, and aborts its reach when its own cube's risk rises above it.
    likely_threshold: float = 0.2
    # Cubes whose centres lie this close in the table plane count with a likely target, m
    # (about one cube pitch of the "5 cm apart" layouts).
    conflict_distance: float = 0.10
    # While the human is idle at home this long with no safe cube, take the nearest one anyway, s.
    idle_patience: float = 1.0
    # How many times one cube may be commanded before the robot gives it up.
    max_attempts: int = 3
    # The box gate: false, the robot carries its cube into the box whenever the human is not
    # grasping, transporting or releasing; true (the paper's), only once the human retreats or
    # is idle at home.
    strict_box_gate: bool = False
    # Among the safe cubes: false, the one farthest from the likely cubes; true, the one whose
    # path from the robot's base keeps farthest from the hand's predicted path (hand to each
    # cube, weighted by its target probability).
    path_choice: bool = False


@dc.dataclass
class Intent(IntentRules):
    """The robot starts its reach during the human's reach once the posterior puts a cube away
    from the human's likely target, and carries it into the box only while the box gate allows
    (``systems/anticipation_supervisor.py``)."""


@dc.dataclass
class PhaseOnly(IntentRules):
    """The intent supervisor's rules on an uninformative posterior (uniform over the cubes on
    the table): the same rules without prediction, and no estimator."""


@dc.dataclass
class Oracle(IntentRules):
    """The intent supervisor's rules on the simulated person's committed cube (ground truth, as
    a one-hot posterior): an upper bound on what prediction can give, not a method a real robot
    can run."""


# The supervisor's methods (a tagged union: ``method: !Intent {threshold: 0.05}``).
SupervisorMethod = typing.Union[  # noqa: UP007 (Drake's YAML needs typing.Union)
    Hold,
    Scripted,
    SoloRobot,
    SoloHuman,
    TurnTaking,
    Intent,
    PhaseOnly,
    Oracle,
]


@dc.dataclass
class SupervisorConfig:
    """What the robot does: the method is a tagged union, e.g. ``method: !Hold {}``."""

    method: SupervisorMethod = dc.field(default_factory=Hold)


@dc.dataclass
class VisualizationConfig:
    """Meshcat."""

    # How often Meshcat (and the HTML recording) is updated, s.
    publish_period: float = 1.0 / 30.0
    # Show collision geometry instead of visual geometry.
    show_collision: bool = False


@dc.dataclass
class LcmConfig:
    """The robot's side as a live service over LCM (``hrc serve``, ``hrc simulate --lcm``)."""

    # LCM URL: UDP multicast on this host only (ttl=0), or memq:// (one process).
    url: str = "udpm://239.255.76.67:7671?ttl=0"
    # A sensor stream with nothing newer than this (s, message time) is stale.
    stale_after: float = 0.5
    # A frame waits for a late or stopped stream while another is at most this far ahead, s.
    max_lag: float = 0.1
    # A timestamp jump longer than this (s, either way) starts a new session.
    restart_after: float = 1.0
    # hrc simulate --lcm: wall seconds to wait for the service's reply to a frame.
    reply_timeout: float = 30.0


def _default_plant_config() -> MultibodyPlantConfig:
    # The plant steps at the human-arm generator's 120 Hz (the paper's rate); the generator's
    # update falls just before each step (diagrams/human_side.py), so each step applies the
    # command computed for it.
    return MultibodyPlantConfig(
        time_step=1.0 / 120.0,
        discrete_contact_approximation="sap",
        contact_model="point",
        penetration_allowance=0.0005,
    )


@dc.dataclass
class Scenario:
    """One simulation: the scene, both agents, the estimator, the method and Drake's configs."""

    # Seed of every random draw (layout, noise, the human's choices).
    seed: int = 0
    # Longest simulated time, s (a run that needs longer is reported as a timeout).
    duration: float = 120.0
    scene: SceneConfig = dc.field(default_factory=SceneConfig)
    human: HumanConfig = dc.field(default_factory=HumanConfig)
    robot: RobotConfig = dc.field(default_factory=RobotConfig)
    safety: SafetyConfig = dc.field(default_factory=SafetyConfig)
    perception: PerceptionConfig = dc.field(default_factory=PerceptionConfig)
    estimator: EstimatorConfig = dc.field(default_factory=EstimatorConfig)
    supervisor: SupervisorConfig = dc.field(default_factory=SupervisorConfig)
    visualization: VisualizationConfig = dc.field(default_factory=VisualizationConfig)
    lcm: LcmConfig = dc.field(default_factory=LcmConfig)
    # Drake's plant settings: discrete SAP at the arm generator's 120 Hz by default.
    plant_config: MultibodyPlantConfig = dc.field(default_factory=_default_plant_config)
    # Drake's simulator settings (target_realtime_rate 0: as fast as possible).
    simulator_config: SimulatorConfig = dc.field(default_factory=SimulatorConfig)


# ------------------------------------------------------------------- raw YAML checking


class _Tagged(typing.NamedTuple):
    tag: str
    value: object


# Limits of a scenario document: a scenario is a few kB of plain YAML, so these stop only a
# hostile file (deep nesting that would exhaust the stack, an alias "billion laughs").
MAX_BYTES = 1_000_000
MAX_DEPTH = 64
MAX_NODES = 100_000
# YAML 1.2's floats (``1e9``, ``-1.5E-1``), which PyYAML's YAML 1.1 rule reads as strings.
_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class _TagLoader(yaml.SafeLoader):
    """A YAML loader that keeps ``!Tag`` values as :class:`_Tagged` for schema checks, refuses
    duplicate keys, nesting deeper than :data:`MAX_DEPTH` and documents that expand (aliases
    included) to more than :data:`MAX_NODES` nodes, and reads YAML 1.2 floats."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"nested deeper than {MAX_DEPTH} levels",
                    self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_document(self, node):
        _expanded_size(node, {}, set())
        return super().construct_document(node)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, typing.Hashable):
                    if key in seen:
                        raise yaml.constructor.ConstructorError(
                            None, None, f"duplicate key {key!r}", key_node.start_mark
                        )
                    seen.add(key)
        return super().construct_mapping(node, deep=deep)


_TagLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def _expanded_size(node, sizes: dict, open_nodes: set) -> int:
    """Nodes under ``node`` with every alias expanded; raises past :data:`MAX_NODES` (the node
    graph shares aliased nodes, so this costs one visit per distinct node)."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in open_nodes:
        raise yaml.composer.ComposerError(
            None, None, "an alias refers to a node that contains it", node.start_mark
        )
    open_nodes.add(key)
    if isinstance(node, yaml.SequenceNode):
        children = node.value
    elif isinstance(node, yaml.MappingNode):
        children = [n for pair in node.value for n in pair]
    else:
        children = []
    size = 1 + sum(_expanded_size(child, sizes, open_nodes) for child in children)
    if size > MAX_NODES:
        raise yaml.composer.ComposerError(
            None, None, f"more than {MAX_NODES:,} values, aliases expanded", node.start_mark
        )
    open_nodes.discard(key)
    sizes[key] = size
    return size


def _construct_tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        value = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        value = loader.construct_scalar(node)
    return _Tagged(suffix, value)


_TagLoader.add_multi_constructor("!", _construct_tagged)


def _fields_of(schema) -> dict[str, tuple[object, dict]]:
    """Field name -> (type, metadata) for a dataclass or a Drake config struct."""
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: (hints[f.name], dict(f.metadata)) for f in dc.fields(schema)}
    if hasattr(schema, "__fields__"):
        return {f.name: (f.type, {}) for f in schema.__fields__}
    raise TypeError(f"not a schema type: {schema}")


def _is_schema(t) -> bool:
    return dc.is_dataclass(t) or hasattr(t, "__fields__")


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 6, 4, 40, 40


def _describe(value) -> str:
    """A short repr (reprlib's: it stops early, so a large value costs nothing)."""
    text = _REPR.repr(value)
    return text if len(text) < 60 else text[:57] + "..."


def _check_node(node, schema, path: str, errors: list[str]) -> None:
    """Appends to ``errors`` every mismatch between raw YAML ``node`` and ``schema``."""
    origin = typing.get_origin(schema)
    if origin is typing.Union:
        options = typing.get_args(schema)
        names = [o.__name__ for o in options]
        if not isinstance(node, _Tagged):
            errors.append(f"{path}: needs a tag, one of {', '.join('!' + n for n in names)}")
            return
        match = [o for o in options if o.__name__ == node.tag]
        if not match:
            hint = difflib.get_close_matches(node.tag, names, n=1)
            extra = f" (did you mean '!{hint[0]}'?)" if hint else ""
            errors.append(
                f"{path}: unknown method '!{node.tag}'{extra}; one of "
                + ", ".join("!" + n for n in names)
            )
            return
        _check_node(node.value if node.value is not None else {}, match[0], path, errors)
        return
    if isinstance(node, _Tagged):
        if _is_schema(schema) and node.tag == getattr(schema, "__name__", None):
            _check_node(node.value if node.value is not None else {}, schema, path, errors)
            return
        errors.append(f"{path}: unexpected tag '!{node.tag}'")
        return
    if _is_schema(schema):
        if node is None:
            return
        if not isinstance(node, dict):
            errors.append(f"{path or 'scenario'}: expected a mapping, got {_describe(node)}")
            return
        fields = _fields_of(schema)
        for key, value in node.items():
            where = f"{path}.{key}" if path else str(key)
            if key not in fields:
                hint = difflib.get_close_matches(str(key), list(fields), n=1)
                extra = f" (did you mean '{hint[0]}'?)" if hint else ""
                errors.append(f"{where}: unknown field{extra}; known: {', '.join(fields)}")
                continue
            field_type, metadata = fields[key]
            if "shape" in metadata:
                _check_array(value, metadata["shape"], where, errors)
            else:
                _check_node(value, field_type, where, errors)
        return
    _check_scalar(node, schema, path, errors)


def _check_scalar(node, schema, path: str, errors: list[str]) -> None:
    if schema is float:
        ok = isinstance(node, int | float) and not isinstance(node, bool)
        if ok and not math.isfinite(float(node)):
            errors.append(f"{path}: must be finite, got {node}")
        expected = "a number"
    elif schema is int:
        ok = isinstance(node, int) and not isinstance(node, bool)
        expected = "an integer"
    elif schema is bool:
        ok = isinstance(node, bool)
        expected = "true or false"
    elif schema is str:
        ok = isinstance(node, str)
        expected = "a string"
    else:
        return
    if not ok:
        errors.append(f"{path}: expected {expected}, got {_describe(node)}")


def _check_array(node, shape: tuple, path: str, errors: list[str]) -> None:
    """Checks a nested list of numbers against ``shape`` (None: any length)."""
    if not isinstance(node, list):
        errors.append(
            f"{path}: expected a list of shape {_shape_text(shape)}, got {_describe(node)}"
        )
        return
    if shape[0] is not None and len(node) != shape[0]:
        errors.append(
            f"{path}: expected shape {_shape_text(shape)}, got {len(node)} entries {_describe(node)}"
        )
        return
    for i, item in enumerate(node):
        if len(shape) > 1:
            _check_array(item, shape[1:], f"{path}[{i}]", errors)
        else:
            _check_scalar(item, float, f"{path}[{i}]", errors)


def _shape_text(shape: tuple) -> str:
    return (
        "("
        + ", ".join("N" if d is None else str(d) for d in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )


# ------------------------------------------------------------------------------ loading


def _parse(text: str, source: str):
    try:
        return yaml.load(text, Loader=_TagLoader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {_yaml_problem(e)}") from None


def _yaml_problem(error: yaml.YAMLError) -> str:
    """One line: where in the document, and what is wrong."""
    mark = getattr(error, "problem_mark", None)
    if isinstance(error, yaml.MarkedYAMLError) and mark is not None:
        context = f" ({' '.join(error.context.split())})" if error.context else ""
        return f"line {mark.line + 1}, column {mark.column + 1}: {error.problem}{context}"
    return " ".join(str(error).split())


def _read_text(path: Path) -> str:
    """The scenario file's text, or a ScenarioError saying why it is not a YAML text file."""
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a scenario file")
    try:
        if path.stat().st_size > MAX_BYTES:
            raise ScenarioError(f"{path}: larger than {MAX_BYTES:,} bytes: not a scenario file")
        data = path.read_bytes()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not a YAML text file (not UTF-8 at byte {e.start})") from None


def _load_checked(text: str, source: str, defaults: Scenario | None) -> Scenario:
    raw = _parse(text, source)
    errors: list[str] = []
    _check_node(raw if raw is not None else {}, Scenario, "", errors)
    if errors:
        raise ScenarioError(f"{source}: " + f"\n{source}: ".join(errors))
    try:
        if defaults is None:
            return yaml_load_typed(schema=Scenario, data=text or "{}")
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ScenarioError(f"{source}: {e}") from None


def parse_override(assignment: str) -> str:
    """Turns ``human.height=1.62`` into the YAML ``{human: {height: 1.62}}``."""
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment}: expected KEY=VALUE, e.g. human.height=1.62")
    key, value = assignment.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ScenarioError(f"--set {assignment}: empty key")
    text = value.strip()
    for part in reversed(parts):
        text = f"{{{part}: {text}}}"
    return text


def load_scenario(
    path: str | Path | None = None,
    overrides: typing.Sequence[str] = (),
    validate: bool = True,
    estimator: bool | None = None,
) -> Scenario:
    """Loads a scenario file (``None``: the defaults), applies ``--set`` overrides, validates
    (``estimator``: as :func:`validate_scenario`; True for a tool that runs the estimator
    whatever the method).

    Raises :class:`ScenarioError` whose message names the file, the field and the problem.
    """
    if path is None:
        scenario, source = Scenario(), "<defaults>"
    else:
        path = Path(path)
        if not path.exists():
            raise ScenarioError(f"{path}: no such scenario file")
        source = str(path)
        scenario = _load_checked(_read_text(path), source, None)
    overridden = []
    for assignment in overrides:
        scenario = _load_checked(parse_override(assignment), f"--set {assignment}", scenario)
        overridden.append((assignment, _override_key(assignment)))
    if validate:
        try:
            validate_scenario(scenario, source, estimator=estimator)
        except (ScenarioError, layout.LayoutError) as e:
            raise type(e)(_blame(str(e), source, overridden)) from None
    return scenario


def _override_key(assignment: str) -> str:
    key = assignment.split("=", 1)[0]
    return ".".join(p for p in key.strip().split(".") if p)


def _blame(message: str, source: str, overridden: list[tuple[str, str]]) -> str:
    """``message``'s lines about a field the last ``--set`` of it (or of a section holding it)
    set name that ``--set`` instead of the file."""
    lines = []
    for line in message.splitlines():
        rest = line[len(source) + 2 :] if line.startswith(f"{source}: ") else None
        field = rest.split(": ", 1)[0] if rest else ""
        for assignment, key in reversed(overridden):
            if field and (
                field == key
                or field.startswith((f"{key}.", f"{key}["))
                or key.startswith(f"{field}.")
            ):
                line = f"--set {assignment}: {rest}"
                break
        lines.append(line)
    return "\n".join(lines)


# --------------------------------------------------------------------------- validation

#: The gaze sensor's kinds (``perception.gaze_tracker``).
GAZE_TRACKERS = ("eye", "head")
#: The estimator's similarity kernels (``estimator.kernel``).
KERNELS = ("uniform", "gaussian")


def _require(errors: list[str], ok: bool, field: str, message: str) -> None:
    if not ok:
        errors.append(f"{field}: {message}")


def _within(errors: list[str], field: str, value, lo, hi, unit: str = "") -> None:
    """``lo <= value <= hi`` or an error naming ``field``."""
    _require(errors, lo <= value <= hi, field, f"must be in [{lo}, {hi}]{unit}, got {value}")


def _raise(errors: list[str], source: str) -> None:
    if errors:
        raise ScenarioError(f"{source}: " + f"\n{source}: ".join(errors))


_LCM_URL = re.compile(r"udpm://\d{1,3}(?:\.\d{1,3}){3}:(\d{1,5})(?:\?[\w=&.]*)?|memq://.*")


def lcm_problems(c: LcmConfig) -> list[tuple[str, str]]:
    """(field, what is wrong) of each bad ``lcm`` field (Drake only prints an error for a URL
    it cannot open and goes on with an LCM that carries nothing)."""
    out = []
    m = _LCM_URL.fullmatch(c.url)
    if not m or (m.group(1) is not None and not 0 < int(m.group(1)) < 65536):
        out.append(("lcm.url", f"not udpm://GROUP:PORT[?ttl=0] or memq://, got {c.url!r}"))
    for name, hi in (("stale_after", 60.0), ("restart_after", 3600.0), ("reply_timeout", 3600.0)):
        v = getattr(c, name)
        if not 0 < v <= hi:
            out.append((f"lcm.{name}", f"must be in (0, {hi:g}] s, got {v}"))
    bound = min(v for v in (c.stale_after, c.restart_after, math.inf) if 0 < v)  # valid ones
    if not 0 < c.max_lag <= bound:
        out.append(("lcm.max_lag", f"must be positive, at most lcm.stale_after, got {c.max_lag}"))
    return out


def uses_estimator(scenario: Scenario) -> bool:
    """Whether the scenario's method runs the intent estimator (and so needs its surrogate)."""
    return isinstance(scenario.supervisor.method, Intent)


def validate_scenario(
    scenario: Scenario,
    source: str = "<scenario>",
    check_reach: bool = True,
    estimator: bool | None = None,
):
    """Checks values the schema cannot: every field's range, the cube layout, reachability, and
    (``estimator``; None: when the method uses it) that the surrogate covers the scenario.

    Raises :class:`ScenarioError`, one line per problem naming the field.
    """
    errors: list[str] = []
    _require(errors, scenario.seed >= 0, "seed", f"must be non-negative, got {scenario.seed}")
    _require(
        errors,
        0 < scenario.duration <= MAX_DURATION,
        "duration",
        f"must be positive and at most {MAX_DURATION:g} s, got {scenario.duration}",
    )
    _validate_scene(scenario.scene, errors)
    _validate_human(scenario, errors)
    _validate_robot(scenario, errors)
    _validate_safety(scenario.safety, errors)
    _validate_perception(scenario.perception, errors)
    _validate_estimator(scenario.estimator, errors)
    _validate_supervisor(scenario.supervisor.method, scenario.scene.cube_count, errors)
    _require(
        errors,
        scenario.visualization.publish_period > 0,
        "visualization.publish_period",
        f"must be positive, got {scenario.visualization.publish_period}",
    )
    errors += [f"{field}: {message}" for field, message in lcm_problems(scenario.lcm)]
    _validate_drake_configs(scenario, errors)
    _raise(errors, source)
    if estimator is None:
        estimator = uses_estimator(scenario)
    if estimator:
        # Before the layout: a person the surrogate does not cover fails without a reach grid.
        _validate_surrogate(scenario, errors)
        _raise(errors, source)
    if scenario.scene.cubes:
        layout.check_explicit_cubes(scenario, source)
    else:
        try:  # the seeded layout the diagram will use: inside the region and the reach grid
            layout.cube_layout(scenario)
        except layout.LayoutError as e:
            raise ScenarioError(f"{source}: {e}") from None
    if check_reach:
        layout.check_reachability(scenario, source)


def _validate_scene(s: SceneConfig, errors: list[str]) -> None:
    _require(
        errors,
        0.5 <= s.table_size[0] <= 3 and 0.5 <= s.table_size[1] <= 3,
        "scene.table_size",
        f"each side must be in [0.5, 3] m, got {s.table_size}",
    )
    _within(errors, "scene.table_height", s.table_height, 0.6, 1.2, " m")
    half = np.asarray(s.table_size) / 2
    centre_on_table = bool(np.all(np.abs(s.box_xy) <= half))
    _require(
        errors,
        centre_on_table,
        "scene.box_xy",
        f"the box's centre must lie on the table (|x|<={half[0]}, |y|<={half[1]}), got {s.box_xy}",
    )
    _require(
        errors,
        all(0.1 <= v <= 0.6 for v in s.box_inner_size),
        "scene.box_inner_size",
        f"each entry must be in [0.1, 0.6] m, got {s.box_inner_size}",
    )
    if centre_on_table:
        _check_box_overhang(s, half, errors)
    _within(errors, "scene.cube_count", s.cube_count, 1, MAX_CUBES)
    _require(
        errors,
        0.03 <= s.cube_size <= 0.06,
        "scene.cube_size",
        f"must be in [0.03, 0.06] m (the gripper and hand hold 4-5 cm cubes), got {s.cube_size}",
    )
    _within(errors, "scene.cube_mass", s.cube_mass, 0.01, 1.0, " kg")
    _within(errors, "scene.min_edge_gap", s.min_edge_gap, 0.0, 0.3, " m")
    _within(errors, "scene.box_clearance", s.box_clearance, 0.0, 0.3, " m")
    _within(errors, "scene.box_zone_margin", s.box_zone_margin, 0.0, 5.0)
    _within(errors, "scene.box_zone_height", s.box_zone_height, 0.0, 5.0)
    region = np.asarray(s.cube_region, dtype=float)
    if len(region) < 3:
        errors.append("scene.cube_region: needs at least 3 vertices")
    elif not layout.is_convex_ccw(region):
        errors.append("scene.cube_region: vertices must form a convex polygon, counter-clockwise")
    if len(region) >= 3 and np.any(np.abs(region) > half + 1e-9):
        errors.append(
            f"scene.cube_region: vertices must lie on the table (|x|<={half[0]}, |y|<={half[1]})"
        )


def _check_box_overhang(s: SceneConfig, half: np.ndarray, errors: list[str]) -> None:
    """The box stands on the table: at most a quarter of its outer width (along x or y, yaw
    included) may hang over an edge (a box half over the edge tips once loaded on that side)."""
    outer = np.asarray(s.box_inner_size[:2]) / 2 + BOX_WALL
    c, w = abs(math.cos(s.box_yaw)), abs(math.sin(s.box_yaw))
    extent = np.array([c * outer[0] + w * outer[1], w * outer[0] + c * outer[1]])
    axis = int(np.argmax(np.abs(s.box_xy) + extent - half - extent / 2))
    overhang = float(abs(s.box_xy[axis]) + extent[axis] - half[axis])
    allowed = float(extent[axis]) / 2
    _require(
        errors,
        overhang <= allowed + 1e-9,
        "scene.box_xy",
        f"the box overhangs the table by {overhang:.3f} m (at most a quarter of its width, "
        f"{allowed:.3f} m, may), with box_yaw {s.box_yaw} and box_inner_size {s.box_inner_size}",
    )


def _validate_human(scenario: Scenario, errors: list[str]) -> None:
    h, half = scenario.human, np.asarray(scenario.scene.table_size) / 2
    _within(errors, "human.height", h.height, 1.4, 2.1, " m")
    _require(errors, h.hand in HANDS, "human.hand", f"must be left or right, got {h.hand!r}")
    _require(
        errors,
        bool(np.any(np.abs(h.base_xy) > half)),
        "human.base_xy",
        f"the person stands beside the table (|x|>{half[0]} or |y|>{half[1]}), got {h.base_xy}",
    )
    _require(
        errors,
        0.0 <= h.gaze_lead[0] <= h.gaze_lead[1] <= 3.0,
        "human.gaze_lead",
        f"must be [low, high] with 0 <= low <= high <= 3 s, got {h.gaze_lead}",
    )
    _require(
        errors,
        0.0 <= h.gaze_next_lead <= 3.0,
        "human.gaze_next_lead",
        f"must be in [0, 3] s, got {h.gaze_next_lead}",
    )
    for name in ("gaze_look_ahead_time", "gaze_glance_duration"):
        lo, hi = getattr(h, name)
        _require(
            errors, 0.0 <= lo <= hi <= 10.0, f"human.{name}",
            f"must be [low, high] with 0 <= low <= high <= 10 s, got {[lo, hi]}",
        )  # fmt: skip
    glances = h.gaze_decision_glances
    _require(
        errors,
        len(glances) == 2 and all(isinstance(g, int) for g in glances)
        and 0 <= glances[0] <= glances[1] <= 10,
        "human.gaze_decision_glances",
        f"must be [low, high] integers with 0 <= low <= high <= 10, got {glances}",
    )  # fmt: skip
    for name in ("gaze_look_ahead_rate", "gaze_decision_rate", "gaze_robot_glance_rate",
                 "gaze_no_fixation_rate"):  # fmt: skip
        _within(errors, f"human.{name}", getattr(h, name), 0.0, 1.0)
    _within(errors, "human.gaze_robot_near", h.gaze_robot_near, 0.0, 2.0, " m")
    _within(errors, "human.grasp_dwell", h.grasp_dwell, 0.0, 5.0)
    _within(errors, "human.release_dwell", h.release_dwell, 0.0, 5.0)
    _within(errors, "human.robot_clearance", h.robot_clearance, 0.0, 2.0)
    _within(errors, "human.withdraw_after", h.withdraw_after, 0.0, 60.0)
    _require(
        errors,
        all(abs(v) <= 0.3 for v in h.withdraw_offset),
        "human.withdraw_offset",
        f"each component must be within 0.3 m, got {h.withdraw_offset}",
    )
    _require(
        errors, h.choice_scale > 0, "human.choice_scale", f"must be positive, got {h.choice_scale}"
    )
    _within(errors, "human.mind_change_rate", h.mind_change_rate, 0.0, 1.0)
    _within(errors, "human.movement_time_scale", h.movement_time_scale, 0.5, 3.0)
    lo, hi = h.mind_change_fraction
    _require(
        errors,
        0.0 < lo <= hi < 1.0,
        "human.mind_change_fraction",
        f"must be [low, high] with 0 < low <= high < 1, got {h.mind_change_fraction}",
    )
    _check_posture(errors, "human.home_posture", h.home_posture, "human")
    _check_posture(errors, "human.rest_posture", h.rest_posture, "human")


def _validate_robot(scenario: Scenario, errors: list[str]) -> None:
    r, half = scenario.robot, np.asarray(scenario.scene.table_size) / 2
    _require(
        errors,
        bool(np.all(np.abs(r.base_xyz[:2]) <= half)) and abs(r.base_xyz[2]) <= 0.5,
        "robot.base_xyz",
        f"the base must stand on the table (|x|<={half[0]}, |y|<={half[1]}, |z|<=0.5), "
        f"got {r.base_xyz}",
    )
    _check_posture(errors, "robot.home_posture", r.home_posture, "ur5e")
    _within(errors, "robot.tcp_speed", r.tcp_speed, 0.05, 2.0)
    _within(errors, "robot.tcp_acceleration", r.tcp_acceleration, 0.1, 20.0)
    _within(errors, "robot.grasp_dwell", r.grasp_dwell, 0.0, 2.0)
    _within(errors, "robot.release_dwell", r.release_dwell, 0.0, 2.0)
    _within(errors, "robot.control_period", r.control_period, 0.001, 0.05)


def _check_posture(errors: list[str], field: str, q, model: str) -> None:
    names = human_model.HUMAN_JOINTS if model == "human" else ur5e_model.UR5E_JOINTS
    lower, upper = joint_limits(model)
    for i, (value, lo, hi) in enumerate(zip(q, lower, upper, strict=True)):
        _require(
            errors,
            lo - 1e-9 <= value <= hi + 1e-9,
            f"{field}[{i}]",
            f"{names[i]} = {value} is outside its limits [{lo:.3f}, {hi:.3f}]",
        )


def _validate_safety(safety: SafetyConfig, errors: list[str]) -> None:
    for name in ("reaction_time", "braking_delay"):
        _within(errors, f"safety.{name}", getattr(safety, name), 0.0, 5.0, " s")
    _require(
        errors,
        0.0 < safety.braking_time <= 5.0,
        "safety.braking_time",
        f"must be in (0, 5] s, got {safety.braking_time}",
    )
    _require(
        errors,
        safety.stop_category in (1, 2),
        "safety.stop_category",
        f"must be 1 or 2, got {safety.stop_category}",
    )
    for name in ("intrusion", "tracking_uncertainty", "robot_uncertainty", "slowdown_band"):
        _within(errors, f"safety.{name}", getattr(safety, name), 0.0, 1.0, " m")
    _within(
        errors, "safety.assumed_approach_speed", safety.assumed_approach_speed, 0.0, 3.0, " m/s"
    )
    _within(errors, "safety.acceleration_horizon", safety.acceleration_horizon, 0.0, 1.0, " s")
    _within(
        errors, "safety.presumed_acceleration", safety.presumed_acceleration, 0.0, 50.0, " m/s^2"
    )


def _validate_perception(p: PerceptionConfig, errors: list[str]) -> None:
    for name in ("mocap_noise", "object_noise", "object_clip", "torso_noise"):
        _within(errors, f"perception.{name}", getattr(p, name), 0.0, 0.1, " m")
    _within(errors, "perception.dropout_rate", p.dropout_rate, 0.0, 1.0)
    _require(
        errors,
        p.dropout_mean_frames >= 1,
        "perception.dropout_mean_frames",
        f"must be at least 1, got {p.dropout_mean_frames}",
    )
    for name in ("gaze_noise_deg", "torso_yaw_noise_deg"):
        _within(errors, f"perception.{name}", getattr(p, name), 0.0, 30.0, " deg")
    _require(
        errors,
        p.gaze_tracker in GAZE_TRACKERS,
        "perception.gaze_tracker",
        f"must be one of {', '.join(GAZE_TRACKERS)}, got {p.gaze_tracker!r}",
    )
    for name in ("gaze_bias_deg", "gaze_calibration_deg", "gaze_slippage_deg",
                 "gaze_head_offset_deg"):  # fmt: skip
        lo, hi = getattr(p, name)
        _require(
            errors,
            0.0 <= lo <= hi <= 30.0,
            f"perception.{name}",
            f"must be [low, high] with 0 <= low <= high <= 30 deg, got {[lo, hi]}",
        )
    _within(errors, "perception.gaze_slippage_time", p.gaze_slippage_time, 0.0, 1e5, " s")
    _require(
        errors,
        p.gaze_noise_dof == 0 or 1.0 <= p.gaze_noise_dof <= 1000.0,
        "perception.gaze_noise_dof",
        f"must be 0 (Gaussian) or in [1, 1000], got {p.gaze_noise_dof}",
    )
    _within(errors, "perception.gaze_dropout_rate", p.gaze_dropout_rate, 0.0, 1.0)
    _require(
        errors,
        p.gaze_dropout_mean_frames >= 1,
        "perception.gaze_dropout_mean_frames",
        f"must be at least 1, got {p.gaze_dropout_mean_frames}",
    )
    _require(
        errors,
        0.0 <= p.object_confidence[0] <= p.object_confidence[1] <= 1.0,
        "perception.object_confidence",
        f"must be [low, high] with 0 <= low <= high <= 1, got {p.object_confidence}",
    )


def _validate_estimator(est: EstimatorConfig, errors: list[str]) -> None:
    """The estimator's settings on their own; :func:`_validate_surrogate` checks them against
    the surrogate."""
    _require(
        errors,
        est.observation_rate_hz > 0,
        "estimator.observation_rate_hz",
        f"must be positive, got {est.observation_rate_hz}",
    )
    _require(
        errors,
        all(d > 0 for d in est.durations),
        "estimator.durations",
        f"must be positive durations (s; empty: drawn), got {est.durations}",
    )
    _require(
        errors,
        1 <= est.nuisance_draws <= 100,
        "estimator.nuisance_draws",
        f"must be an integer in [1, 100], got {est.nuisance_draws}",
    )
    _require(
        errors,
        0 <= est.velocity_tolerance <= 10,
        "estimator.velocity_tolerance",
        f"must be in [0, 10] m/s (0: positions only), got {est.velocity_tolerance}",
    )
    _require(
        errors, est.tolerance > 0, "estimator.tolerance", f"must be positive, got {est.tolerance}"
    )
    _require(errors, est.window >= 1, "estimator.window", f"must be at least 1, got {est.window}")
    _require(
        errors,
        est.kernel in KERNELS,
        "estimator.kernel",
        f"must be one of {', '.join(KERNELS)}, got {est.kernel!r}",
    )
    _require(
        errors,
        0 <= est.fallback_quantile <= 1,
        "estimator.fallback_quantile",
        f"must be in [0, 1], got {est.fallback_quantile}",
    )
    _within(errors, "estimator.heading_width", est.heading_width, 0, 1, " m (0: no heading term)")
    _within(errors, "estimator.heading_spread", est.heading_spread, 0, 10)
    _require(
        errors,
        est.object_radius > 0,
        "estimator.object_radius",
        f"must be positive, got {est.object_radius}",
    )
    _require(
        errors,
        est.threads >= 0,
        "estimator.threads",
        f"must be non-negative (0: torch's default), got {est.threads}",
    )
    _require(
        errors,
        all(w >= 0 for w in est.prior_weights) and sum(est.prior_weights) > 0,
        "estimator.prior_weights",
        f"must be non-negative with a positive sum, got {est.prior_weights}",
    )
    _within(errors, "estimator.gaze_tail_weight", est.gaze_tail_weight, 0.0, 1.0)
    if est.surrogate:  # named, so checked under every method: a typo shows before it matters
        card = _surrogate_card(str(Path(est.surrogate).resolve()))
        if isinstance(card, str):
            errors.append(f"estimator.surrogate: {card}")
    for field, value, lo, hi in [
        ("estimator.proximity_cov", est.proximity_cov, 1e-4, 10.0),
        ("estimator.gaze_window", est.gaze_window, 0.0, 5.0),
        ("estimator.gaze_floor_deg", est.gaze_floor_deg, 0.0, 20.0),
        ("estimator.gaze_floor_head_deg", est.gaze_floor_head_deg, 0.0, 30.0),
        ("estimator.gaze_recency", est.gaze_recency, 0.0, 10.0),
        ("estimator.gaze_tail_scale", est.gaze_tail_scale, 0.0, 100.0),
        ("estimator.gaze_break_deg", est.gaze_break_deg, 0.0, 90.0),
    ]:
        _require(errors, lo < value <= hi, field, f"must be in ({lo}, {hi}], got {value}")


def _validate_supervisor(method, cube_count: int, errors: list[str]) -> None:
    where = "supervisor.method"
    if isinstance(method, SoloRobot | TurnTaking | IntentRules):
        _require(
            errors,
            method.max_attempts >= 1,
            f"{where}.max_attempts",
            f"must be at least 1, got {method.max_attempts}",
        )
    if isinstance(method, TurnTaking | IntentRules):
        _within(errors, f"{where}.idle_patience", method.idle_patience, 0.0, 60.0)
    if isinstance(method, IntentRules):
        _within(errors, f"{where}.threshold", method.threshold, 0.0, 1.0)
        _within(errors, f"{where}.likely_threshold", method.likely_threshold, 0.0, 1.0)
        _within(errors, f"{where}.conflict_distance", method.conflict_distance, 0.0, 0.5)
        _require(
            errors,
            method.threshold <= method.likely_threshold,
            f"{where}.threshold",
            f"must not exceed likely_threshold ({method.likely_threshold}), got {method.threshold}",
        )
    if isinstance(method, Scripted):
        _validate_scripted(method, cube_count, errors)


def _validate_drake_configs(scenario: Scenario, errors: list[str]) -> None:
    """Drake's plant and simulator settings: numbers here (Drake aborts on some), names by Drake."""
    p, sim = scenario.plant_config, scenario.simulator_config
    before = len(errors)
    _within(errors, "plant_config.time_step", p.time_step, 0.0005, 0.02, " s for this scene")
    for name in ("penetration_allowance", "stiction_tolerance"):
        value = getattr(p, name)
        _require(errors, value > 0, f"plant_config.{name}", f"must be positive, got {value}")
    _require(
        errors,
        p.sap_near_rigid_threshold >= 0,
        "plant_config.sap_near_rigid_threshold",
        f"must be non-negative, got {p.sap_near_rigid_threshold}",
    )
    if len(errors) == before:
        try:  # the names: contact_model, discrete_contact_approximation, ...
            AddMultibodyPlant(p, DiagramBuilder())
        except RuntimeError as e:
            errors.append(f"{_bad_plant_field(p)}: {' '.join(str(e).split())}")
    _require(
        errors,
        sim.integration_scheme in GetIntegrationSchemes(),
        "simulator_config.integration_scheme",
        f"must be one of {', '.join(GetIntegrationSchemes())}, got {sim.integration_scheme!r}",
    )
    for name in ("max_step_size", "accuracy"):
        value = getattr(sim, name)
        _require(errors, value > 0, f"simulator_config.{name}", f"must be positive, got {value}")
    _require(
        errors,
        sim.target_realtime_rate >= 0,
        "simulator_config.target_realtime_rate",
        f"must be non-negative (0: as fast as possible), got {sim.target_realtime_rate}",
    )
    _require(
        errors,
        sim.start_time == 0,
        "simulator_config.start_time",
        f"must be 0 (a run's times count from its start), got {sim.start_time}",
    )


def _bad_plant_field(config: MultibodyPlantConfig) -> str:
    """The dotted name of the plant setting Drake refuses (each tried alone on the defaults)."""
    for f in MultibodyPlantConfig.__fields__:
        value = getattr(config, f.name)
        if isinstance(value, str):
            try:
                AddMultibodyPlant(
                    MultibodyPlantConfig(time_step=config.time_step, **{f.name: value}),
                    DiagramBuilder(),
                )
            except RuntimeError:
                return f"plant_config.{f.name}"
    return "plant_config"


def _surrogate_card(folder: str):
    """The card (``card.json``) of the surrogate in ``folder``, or the reason it has none."""
    path = Path(folder)
    if not path.is_dir():
        return f"{folder}: no such surrogate folder"
    try:  # the card's fields and its weights' sha256; no network is loaded
        return surrogate_card.check_folder(path)
    except surrogate_card.SurrogateFileError as e:
        return str(e)


def _validate_surrogate(scenario: Scenario, errors: list[str]) -> None:
    """The surrogate loads and covers the scenario: its person, grasp height, durations, window
    and sample rate (cheap: the card and its weights' hash; no network is loaded)."""
    est = scenario.estimator
    folder = est.surrogate or str(SURROGATE_DIR)
    card = _surrogate_card(str(Path(folder).resolve()))
    if isinstance(card, str):
        errors.append(f"estimator.surrogate: {card}")
        return
    try:
        card.check_person(scenario.human.height)
    except surrogate_card.SurrogateCoverageError as e:
        errors.append(f"human.height: {e}")
    z = scenario.scene.table_height + scenario.scene.cube_size / 2
    _require(
        errors,
        abs(z - card.grasp_z) <= 1e-3,
        "scene.table_height",
        f"the surrogate was trained for a grasp height of {card.grasp_z:.4f} m above the "
        f"person's floor (table_height + cube_size / 2), not {z:.4f} m: generate a dataset and "
        "train one for this scene (hrc dataset ..., hrc train-surrogate ...)",
    )
    lo, hi = card.duration_range
    _require(
        errors,
        all(lo - 1e-9 <= d <= hi + 1e-9 for d in est.durations),
        "estimator.durations",
        f"must lie in the surrogate's trained range [{lo}, {hi}] s, got {est.durations}",
    )
    n = surrogate_card.N_SAMPLES
    _require(
        errors,
        est.window <= n,
        "estimator.window",
        f"must be an integer in [1, {n}] (the surrogate's samples per reach), got {est.window}",
    )
    _require(
        errors,
        abs(est.observation_rate_hz - OBSERVATION_RATE) <= 1e-9,
        "estimator.observation_rate_hz",
        f"must be the surrogate's sample rate, {OBSERVATION_RATE} Hz, got {est.observation_rate_hz}",
    )


def _validate_scripted(method: Scripted, cube_count: int, errors: list[str]) -> None:
    where = "supervisor.method"
    for field, rows, model in [
        ("human_waypoints", method.human_waypoints, "human"),
        ("robot_waypoints", method.robot_waypoints, "ur5e"),
    ]:
        times = [row[0] for row in rows]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)) or any(t < 0 for t in times):
            errors.append(
                f"{where}.{field}: times must be non-negative and increasing, got {times}"
            )
        lower, upper = joint_limits(model)
        for i, row in enumerate(rows):
            q = np.asarray(row[1:])
            if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
                errors.append(f"{where}.{field}[{i}]: joints outside their limits")
    for holder in (0, 1):
        times = [row[0] for row in method.grasps if row[1] == holder]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            errors.append(f"{where}.grasps: holder {holder}'s times must increase, got {times}")
    for i, (t, holder, cube) in enumerate(method.grasps):
        if t < 0 or holder not in (0, 1) or not (-1 <= cube < cube_count) or cube != int(cube):
            errors.append(
                f"{where}.grasps[{i}]: expected [t >= 0, holder 0 (robot) or 1 (human), "
                f"cube in -1..{cube_count - 1}], got {[t, holder, cube]}"
            )
    for holder in (0, 1):
        times = [row[0] for row in method.phases if row[1] == holder]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            errors.append(f"{where}.phases: holder {holder}'s times must increase, got {times}")
    for i, (t, holder, phase, cube) in enumerate(method.phases):
        if (
            t < 0
            or holder not in (0, 1)
            or phase not in range(6)
            or not (-1 <= cube < cube_count)
            or cube != int(cube)
        ):
            errors.append(
                f"{where}.phases[{i}]: expected [t >= 0, holder 0 or 1, phase 0..5, "
                f"cube in -1..{cube_count - 1}], got {[t, holder, phase, cube]}"
            )


def joint_limits(model: str) -> tuple[np.ndarray, np.ndarray]:
    """Position limits (lower, upper) of ``"human"`` or ``"ur5e"`` in joint order."""
    if model == "human":
        limits = np.array([human_model.JOINT_LIMITS[n] for n in human_model.HUMAN_JOINTS])
        return limits[:, 0], limits[:, 1]
    return np.asarray(ur5e_model.UR5E_POSITION_LOWER), np.asarray(ur5e_model.UR5E_POSITION_UPPER)
