"""The person-side adapters: for the default scenario they give the systems' own defaults, and a
scenario's settings reach the systems' parameters."""

import inspect
import json
import math
import re

import numpy as np
import pytest

from diagrams import adapters
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from systems import rates
from systems.gaze_behaviour import GazeBehaviour
from systems.gaze_tracker import TrackerParams
from systems.human_arm_generator import GeneratorParams
from systems.human_reach import draw_reach
from systems.perception import MocapParams, ObjectParams
from systems.perception_systems import GazeTracker, ObjectDetector, TorsoTracker
from systems.phase_segmenter import SegmenterParams
from systems.reach_surrogate import CARD_FILE, SURROGATE_DIR
from systems.safety_monitor import SeparationParameters, SpeedSeparationMonitor
from systems.simulated_human import HumanBehaviour, SimulatedHuman


def _default(cls, name):
    return inspect.signature(cls.__init__).parameters[name].default


@pytest.mark.parametrize(
    ("adapter", "defaults"),
    [
        (adapters.human_behaviour, HumanBehaviour()),
        (adapters.mocap_params, MocapParams()),
        (adapters.gaze_params, TrackerParams()),
        (adapters.gaze_behaviour, GazeBehaviour()),
        (adapters.object_params, ObjectParams()),
        (adapters.segmenter_params, SegmenterParams()),
        (adapters.separation_parameters, SeparationParameters()),
    ],
    ids=lambda v: getattr(v, "__name__", type(v).__name__),
)
def test_default_scenario_gives_the_systems_defaults(adapter, defaults):
    assert adapter(Scenario()) == defaults


def test_default_torso_noise_is_the_trackers():
    assert adapters.torso_noise(Scenario()) == (
        _default(TorsoTracker, "noise"),
        _default(TorsoTracker, "yaw_noise"),
    )


def test_systems_default_rates_and_periods_are_the_scenarios():
    s = Scenario()
    assert s.estimator.observation_rate_hz == rates.OBSERVATION_RATE
    for cls in (GazeTracker, ObjectDetector, TorsoTracker):
        assert _default(cls, "rate") == s.estimator.observation_rate_hz
    assert _default(SpeedSeparationMonitor, "period") == s.robot.control_period
    assert _default(SimulatedHuman, "period") == s.robot.control_period


def test_generator_steps_with_the_plant_and_has_the_surrogates_gains():
    params = adapters.generator_params(Scenario())
    assert params.time_step == pytest.approx(Scenario().plant_config.time_step)
    card = json.loads((SURROGATE_DIR / CARD_FILE).read_text())
    assert [params.kp, params.ki, params.kd] == card["dataset"]["generator_gains_kp_ki_kd"]
    assert params == GeneratorParams()


def test_scenario_settings_reach_the_systems():
    s = load_scenario(
        None,
        [
            "human.grasp_dwell=0.3",
            "scene.box_zone_margin=0.12",
            "perception.mocap_noise=0.002",
            "perception.gaze_bias_deg=[1.0, 4.0]",
            "perception.gaze_tracker=head",
            "perception.gaze_noise_dof=0",
            "human.gaze_decision_glances=[2, 2]",
            "human.gaze_no_fixation_rate=0.15",
            "perception.object_confidence=[0.5, 0.9]",
            "perception.torso_yaw_noise_deg=2.0",
            "safety.reaction_time=0.2",
            "robot.tcp_speed=0.8",
        ],
        validate=False,
    )
    behaviour = adapters.human_behaviour(s)
    assert behaviour.grasp_dwell == 0.3 and behaviour.box_zone_margin == 0.12
    assert adapters.mocap_params(s).noise == 0.002
    tracker = adapters.gaze_params(s)
    assert tracker.fixation_bias == (math.radians(1.0), math.radians(4.0))
    assert tracker.kind == "head" and tracker.noise_dof == 0.0
    gaze = adapters.gaze_behaviour(s)
    assert gaze.decision_glances == (2, 2) and gaze.no_fixation_rate == 0.15
    assert behaviour.gaze == gaze
    assert adapters.object_params(s).confidence_range == (0.5, 0.9)
    assert adapters.torso_noise(s)[1] == pytest.approx(math.radians(2.0))
    separation = adapters.separation_parameters(s)
    assert separation.reaction_time == 0.2
    assert separation.top_speed == 0.8  # the robot's top TCP speed
    s.safety.braking_time = 0.4
    s.safety.stop_category = 1
    assert adapters.separation_parameters(s).deceleration == pytest.approx(2.0)
    assert adapters.separation_parameters(s).stop_category == 1
    # The controller brakes with the monitor's model.
    limits = adapters.motion_limits(s)
    assert limits.braking_deceleration == pytest.approx(2.0)
    assert limits.braking_delay == s.safety.braking_delay
    s.safety.acceleration_horizon, s.safety.presumed_acceleration = 0.2, 4.0
    separation = adapters.separation_parameters(s)
    assert (separation.acceleration_horizon, separation.presumed_acceleration) == (0.2, 4.0)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("safety.stop_category=0", "safety.stop_category: must be 1 or 2, got 0"),
        ("safety.braking_time=0.0", "safety.braking_time: must be in (0, 5] s"),
        ("safety.intrusion=-0.01", "safety.intrusion: must be in [0.0, 1.0] m"),
        ("safety.assumed_approach_speed=4", "safety.assumed_approach_speed: must be in"),
        (
            "safety.acceleration_horizon=-0.1",
            "safety.acceleration_horizon: must be in [0.0, 1.0] s",
        ),
        ("safety.presumed_acceleration=60", "safety.presumed_acceleration: must be in [0.0, 50.0]"),
        ("human.rest_posture=[0,0,0,0,0,0,0,0]", "human.rest_posture"),
        ("human.rest_posture=[0,0,0,0,0,9,0,0,0]", "human.rest_posture"),
    ],
)
def test_bad_safety_fields_are_named(override, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        load_scenario(None, [override])


def test_mind_change_settings_reach_the_person():
    s = load_scenario("scenarios/contested.yaml")
    b = adapters.human_behaviour(s)
    assert b.mind_change_rate == s.human.mind_change_rate > 0
    assert b.mind_change_fraction == tuple(s.human.mind_change_fraction)
    s = load_scenario(None, ["human.mind_change_rate=0.3", "human.mind_change_fraction=[0.4, 0.6]"])
    b = adapters.human_behaviour(s)
    assert (b.mind_change_rate, b.mind_change_fraction) == (0.3, (0.4, 0.6))


def test_a_slower_person_takes_longer_for_every_movement():
    b = adapters.human_behaviour(load_scenario(None, ["human.movement_time_scale=1.5"]))
    default = adapters.human_behaviour(Scenario())
    for slow, base in ((b.reach, default.reach), (b.carry, default.carry)):
        assert slow.duration_offset == pytest.approx(1.5 * base.duration_offset)
        assert slow.duration_per_metre == pytest.approx(1.5 * base.duration_per_metre)
        assert slow.duration_range == pytest.approx(tuple(1.5 * v for v in base.duration_range))
        assert slow.peak_fraction == base.peak_fraction and slow.lift == base.lift
    # The same seeded trials take 1.5 times as long (every one inside the ranges here).
    start, aim = np.array([-0.47, 0.26, 0.06]), np.array([-0.2, 0.0, 0.0225])
    for seed in range(5):
        fast = draw_reach(np.random.default_rng(seed), start, aim, default.reach)
        slow = draw_reach(np.random.default_rng(seed), start, aim, b.reach)
        assert slow.duration == pytest.approx(1.5 * fast.duration)
        np.testing.assert_allclose(slow.endpoint, fast.endpoint)
    with pytest.raises(ScenarioError, match="human.movement_time_scale: must be in"):
        load_scenario(None, ["human.movement_time_scale=0.1"])
