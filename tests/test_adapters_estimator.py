"""The estimator's, the priors' and the onset detector's own defaults equal the scenario's."""

import inspect
import math

import numpy as np
import pytest

from diagrams.adapters import (
    grid_abc_for,
    onset_params,
    person_pose,
    prior_params,
    reach_tracker_for,
    table_half,
)
from diagrams.errors import ScenarioError
from diagrams.scenario import Scenario, load_scenario
from systems import rates
from systems.abc_algorithm1 import abc_reject
from systems.abc_intent_estimator import AbcIntentEstimator
from systems.grid_abc import GridAbc
from systems.posterior import DEFAULT_OBJECT_RADIUS
from systems.prior_mixture import PriorMixture
from systems.priors import PriorParams, PriorWeights
from systems.reach_onset import OnsetParams


@pytest.fixture(scope="module")
def scenario():
    return Scenario()


@pytest.fixture(scope="module")
def adapted(scenario):
    return grid_abc_for(scenario)


def default_of(fn, name):
    return inspect.signature(fn).parameters[name].default


def test_grid_abc_defaults_are_the_scenarios(scenario, adapted):
    plain = GridAbc()
    est = scenario.estimator
    for abc in (plain, adapted):
        assert abc.kernel == est.kernel == "gaussian"
        assert abc.tolerance == est.tolerance == 0.06
        assert abc.window == est.window == 10
        assert abc.fallback_quantile == est.fallback_quantile
        assert abc.durations is None and est.durations == []  # drawn from the Fitts prior
        assert abc.n_durations == est.nuisance_draws == 5
        assert abc.velocity_tolerance == est.velocity_tolerance
        assert abc.rate == est.observation_rate_hz
        assert abc.nuisance_seed == scenario.seed == 0
        assert abc.threads == est.threads == 1
    assert plain.surrogate.card.data == adapted.surrogate.card.data
    np.testing.assert_allclose(plain.cells, adapted.cells, atol=1e-12)  # the card's grid


def test_a_scenarios_estimator_settings_reach_the_grid_abc():
    s = Scenario()
    s.estimator.kernel, s.estimator.tolerance, s.estimator.window = "uniform", 0.03, 7
    s.estimator.durations, s.estimator.threads = [0.8, 1.0], 0
    s.estimator.velocity_tolerance, s.seed = 0.2, 4
    abc = grid_abc_for(s)
    assert (abc.kernel, abc.tolerance, abc.window, abc.n_durations) == ("uniform", 0.03, 7, 2)
    assert abc.threads is None  # 0: torch's own setting
    assert abc.velocity_tolerance == 0.2 and abc.nuisance_seed == 4
    s.estimator.durations, s.estimator.nuisance_draws = [], 3
    assert grid_abc_for(s).n_durations == 3


def test_prior_params_defaults_are_the_scenarios(scenario):
    est = scenario.estimator
    assert PriorParams() == prior_params(scenario)
    assert PriorWeights().as_dict() == dict(
        zip(("proximity", "gaze", "objects"), est.prior_weights, strict=True)
    )
    assert PriorParams().gaze_floor_angle == math.radians(est.gaze_floor_deg)
    assert PriorParams().object_size == scenario.scene.cube_size


def test_onset_and_rate_defaults_are_the_scenarios(scenario, adapted):
    assert OnsetParams() == onset_params(scenario)
    assert rates.OBSERVATION_RATE == scenario.estimator.observation_rate_hz
    assert default_of(AbcIntentEstimator, "period") == rates.OBSERVATION_PERIOD
    assert default_of(PriorMixture, "period") == rates.OBSERVATION_PERIOD
    assert default_of(AbcIntentEstimator, "object_radius") == DEFAULT_OBJECT_RADIUS
    assert DEFAULT_OBJECT_RADIUS == scenario.estimator.object_radius
    for system in (AbcIntentEstimator, PriorMixture):
        assert default_of(system, "max_objects") == scenario.scene.cube_count
    assert default_of(abc_reject, "window") == scenario.estimator.window
    assert default_of(abc_reject, "fallback_quantile") == scenario.estimator.fallback_quantile
    tracker = reach_tracker_for(scenario, adapted)
    assert tracker.abc is adapted and tracker.rate == scenario.estimator.observation_rate_hz


def test_the_person_and_the_table_as_the_priors_read_them(scenario):
    h = scenario.human
    np.testing.assert_array_equal(person_pose(scenario), [*h.base_xy, h.base_yaw])
    np.testing.assert_array_equal(table_half(scenario), np.asarray(scenario.scene.table_size) / 2)


def test_head_pose_gives_the_head_floor_and_the_box_is_the_gaze_exclusion():
    s = load_scenario(
        None, ["perception.gaze_tracker=head", "estimator.gaze_floor_head_deg=7.0"], validate=False
    )
    assert prior_params(s).gaze_floor_angle == math.radians(7.0)
    assert prior_params(Scenario()).gaze_floor_angle == math.radians(2.5)
    # The default box: centre (-0.05, 0.48), inner 0.26 m plus 8 mm walls.
    assert prior_params(Scenario()).gaze_exclude == ((-0.05, 0.48, 0.138, 0.138),)


@pytest.mark.parametrize(
    ("assignment", "field"),
    [
        ("perception.gaze_tracker=eyes", "perception.gaze_tracker"),
        ("perception.gaze_noise_dof=0.5", "perception.gaze_noise_dof"),
        ("perception.gaze_slippage_deg=[2.0, 1.0]", "perception.gaze_slippage_deg"),
        ("perception.gaze_dropout_rate=1.5", "perception.gaze_dropout_rate"),
        ("human.gaze_decision_glances=[3, 1]", "human.gaze_decision_glances"),
        ("human.gaze_no_fixation_rate=-0.1", "human.gaze_no_fixation_rate"),
        ("human.gaze_glance_duration=[0.3, 0.1]", "human.gaze_glance_duration"),
        ("estimator.gaze_tail_weight=2", "estimator.gaze_tail_weight"),
        ("estimator.gaze_recency=-1", "estimator.gaze_recency"),
    ],
)
def test_bad_gaze_fields_are_named(assignment, field):
    with pytest.raises(ScenarioError) as e:
        load_scenario(None, [assignment])
    lines = str(e.value).splitlines()
    assert len(lines) == 1 and f"{field}:" in lines[0]
