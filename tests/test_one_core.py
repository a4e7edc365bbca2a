"""One observation stream through the simulation's estimator, ``hrc predict`` and ``hrc
evaluate-intent``: the same posteriors, frame by frame (they run one loop and one gaze window)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams import intent_evaluation as ie
from diagrams.adapters import (
    grid_abc_for,
    onset_params,
    person_pose,
    prior_params,
    table_half,
)
from diagrams.predict import Predictor
from diagrams.scenario import Scenario
from systems.abc_intent_estimator import AbcIntentEstimator
from systems.prior_mixture import PriorMixture
from systems.rates import OBSERVATION_RATE
from systems.reach_onset import minimum_jerk_shape

FRAMES = 90
RATE = OBSERVATION_RATE


@pytest.fixture(scope="module")
def scenario():
    return Scenario()


@pytest.fixture(scope="module")
def abc(scenario):
    return grid_abc_for(scenario)


@pytest.fixture(scope="module")
def stream(abc):
    """Hand frames (rest, then a reach to cube 2, with dropouts), gaze rays (on the box, then on
    the target, one lost frame) and six cubes, at 30 Hz."""
    rng = np.random.default_rng(5)
    start = abc.grid.to_world(abc.surrogate.card.start_centre[None])[0]
    cubes = abc.cells[rng.choice(abc.n_cells, 6, replace=False)]
    target = cubes[2]
    t = np.arange(FRAMES) / RATE
    s = minimum_jerk_shape((t - 0.52) / 0.85)[:, None]
    hand = start + s * (target - start) + rng.normal(0.0, 0.001, (FRAMES, 3))
    hand[[8, 30, 41, 42]] = np.nan  # mocap dropouts, one at rest
    eye = np.array([-0.55, 0.05, 1.45])
    look = np.where((t < 0.2)[:, None], [-0.05, 0.48, 0.1], target)
    look = look + rng.normal(0.0, 0.01, (FRAMES, 3))
    d = (look - eye) / np.linalg.norm(look - eye, axis=1, keepdims=True)
    gaze = np.concatenate([np.tile(eye, (FRAMES, 1)), d], axis=1)
    gaze[50] = np.nan  # a tracker dropout
    return hand, gaze, cubes


def leaf_system_posteriors(scenario, abc, hand, gaze, cubes):
    """(a) The simulation's systems: PriorMixture -> AbcIntentEstimator, stepped at 30 Hz."""
    m = len(cubes)
    period = 1.0 / RATE
    builder = DiagramBuilder()
    prior = builder.AddSystem(
        PriorMixture(
            abc.grid, prior_params(scenario), max_objects=m, table_half=table_half(scenario),
            period=period,
        )
    )  # fmt: skip
    estimator = builder.AddSystem(
        AbcIntentEstimator(
            abc, max_objects=m, object_radius=scenario.estimator.object_radius,
            onset=onset_params(scenario), period=period,
        )
    )  # fmt: skip
    builder.Connect(
        prior.GetOutputPort("prior_log_weights"), estimator.GetInputPort("prior_log_weights")
    )
    for name in ("human_pose", "gaze_ray", "object_confidence"):
        builder.ExportInput(prior.GetInputPort(name), name)
    objects = builder.ExportInput(prior.GetInputPort("object_positions"), "object_positions")
    builder.ConnectInput(objects, estimator.GetInputPort("object_positions"))
    builder.ExportInput(estimator.GetInputPort("hand_position"), "hand_position")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    diagram.GetInputPort("human_pose").FixValue(ctx, person_pose(scenario))
    diagram.GetInputPort("object_positions").FixValue(ctx, cubes.ravel())
    diagram.GetInputPort("object_confidence").FixValue(ctx, np.ones(m))
    est_ctx = estimator.GetMyContextFromRoot(ctx)
    simulator.Initialize()
    out = []
    for k in range(FRAMES):
        diagram.GetInputPort("hand_position").FixValue(ctx, hand[k])
        diagram.GetInputPort("gaze_ray").FixValue(ctx, gaze[k])
        simulator.AdvanceTo(k / RATE + 1e-6)  # the update at k / 30 s, read just after it
        out.append(estimator.posterior(est_ctx))
    return out


def test_the_estimator_predict_and_evaluate_intent_give_the_same_posteriors(scenario, abc, stream):
    hand, gaze, cubes = stream
    leaf = leaf_system_posteriors(scenario, abc, hand, gaze, cubes)

    # (b) hrc predict: frame f at t0 + f / 30 s, rays [t, origin, direction].
    rays = np.column_stack([np.arange(FRAMES) / RATE, gaze])
    predicted = Predictor(scenario, abc).posteriors(hand, 0.0, rays, cubes)

    # (c) hrc evaluate-intent's per-reach estimate (the mixture prior, confidence 1).
    record = ie.ReachRecord(0, 2, cubes, np.ones(len(cubes)), hand, gaze, 0.52, 0.85)
    estimator = ie._Estimator(scenario, ie.EvaluationConfig(), abc)
    evaluated = estimator.posteriors(record, list(range(FRAMES)))

    reaching = [p.sums is not None for p in leaf]
    assert not any(reaching[:15]) and all(reaching[25:])  # the onset is found, once
    for k in range(FRAMES):
        for other in (predicted[k], evaluated[k]):
            np.testing.assert_array_equal(other.weights, leaf[k].weights, err_msg=f"frame {k}")
            assert (other.frames, other.skipped, other.accepted) == (
                leaf[k].frames,
                leaf[k].skipped,
                leaf[k].accepted,
            )
            assert other.tolerance == leaf[k].tolerance and other.fallback == leaf[k].fallback
    # The stream is informative: the prior moves with the gaze, the reach picks the target.
    assert not np.array_equal(leaf[3].weights, leaf[20].weights)
    assert np.linalg.norm(leaf[-1].map_target[:2] - cubes[2, :2]) < 0.03
    assert leaf[-1].frames == FRAMES - 15 and leaf[-1].skipped == 3  # those after the onset
