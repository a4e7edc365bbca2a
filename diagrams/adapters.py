"""The one adapter from a :class:`diagrams.scenario.Scenario` to the systems' parameters.

The scenario dataclasses own every default. Each function here reads a scenario (or one of its
sections) and fills one system's parameter class, so that the LeafSystems and the offline tools
(``hrc predict``, ``hrc evaluate-intent``) are configured the same way. The systems' own
parameter classes carry no default that disagrees (tests/test_adapters_*.py).
"""

from __future__ import annotations

import math

from systems.human_arm_generator import GeneratorParams
from systems.perception import GazeParams, MocapParams, ObjectParams
from systems.phase_segmenter import SegmenterParams
from systems.safety_monitor import SeparationParameters
from systems.simulated_human import HumanBehaviour

# ---------------------------------------------------------------------------------------------
# Estimator, priors and onset
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Robot controller and supervisors
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Person, perception, segmenter and safety
# ---------------------------------------------------------------------------------------------


def human_behaviour(scenario) -> HumanBehaviour:
    """The simulated person's task behaviour: the ``human`` section and the scene's box zone."""
    h, s = scenario.human, scenario.scene
    return HumanBehaviour(
        gaze_lead=(float(h.gaze_lead[0]), float(h.gaze_lead[1])),
        grasp_dwell=h.grasp_dwell,
        release_dwell=h.release_dwell,
        robot_clearance=h.robot_clearance,
        choice_scale=h.choice_scale,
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


def gaze_params(scenario) -> GazeParams:
    """The eye tracker's bias and noise (``perception`` section, degrees to radians)."""
    p = scenario.perception
    return GazeParams(
        bias=(math.radians(p.gaze_bias_deg[0]), math.radians(p.gaze_bias_deg[1])),
        noise=math.radians(p.gaze_noise_deg),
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
    """Speed and separation monitoring from the ``safety`` section; its ``robot_speed`` 0 means
    the robot's top ``tcp_speed``."""
    safety = scenario.safety
    return SeparationParameters(
        reaction_time=safety.reaction_time,
        stopping_time=safety.stopping_time,
        intrusion=safety.intrusion,
        uncertainty=safety.uncertainty,
        slowdown_band=safety.slowdown_band,
        robot_speed=safety.robot_speed if safety.robot_speed > 0 else scenario.robot.tcp_speed,
    )
