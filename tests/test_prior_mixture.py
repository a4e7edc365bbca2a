"""Priors over the reach target: sampling matches scoring, gaze, objects, mixture, LeafSystem."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from systems.abc_intent_estimator import AbcIntentEstimator
from systems.grid_abc import GridAbc
from systems.prior_mixture import PriorMixture
from systems.priors import (
    GaussianMixture2D,
    MixturePrior,
    PriorParams,
    PriorWeights,
    gaze_hits,
    gaze_prior,
    grid_log_weights,
    in_gaze_window,
    make_mixture,
    object_prior,
    proximity_prior,
)

Z = 0.0225  # the grasp height of the default scene (world)
EYE = np.array([-0.53, 0.0, 0.68])


def chi2_quantile(df: int, z: float = 3.7) -> float:
    """Wilson-Hilferty approximation of the chi-square quantile (z = 3.7: p about 1e-4)."""
    return df * (1 - 2 / (9 * df) + z * math.sqrt(2 / (9 * df))) ** 3


def binned_chi_square(prior, lo, hi, bins=12, n=20_000, seed=0) -> tuple[float, int]:
    """(statistic, degrees of freedom) of prior samples against its own log_prob."""
    pts = prior.sample(np.random.default_rng(seed), n)
    np.testing.assert_allclose(pts[:, 2], Z)
    ex, ey = np.linspace(lo[0], hi[0], bins + 1), np.linspace(lo[1], hi[1], bins + 1)
    counts, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=[ex, ey])
    # Expected counts: the density integrated over each bin on a 10 x 10 sub-lattice.
    sub = 10
    fx = (np.arange(bins * sub) + 0.5) / (bins * sub) * (hi[0] - lo[0]) + lo[0]
    fy = (np.arange(bins * sub) + 0.5) / (bins * sub) * (hi[1] - lo[1]) + lo[1]
    gx, gy = np.meshgrid(fx, fy, indexing="ij")
    dens = np.exp(prior.log_prob(np.column_stack([gx.ravel(), gy.ravel()])))
    area = (hi[0] - lo[0]) * (hi[1] - lo[1]) / (bins * sub) ** 2
    expected = (dens * area).reshape(bins, sub, bins, sub).sum(axis=(1, 3)) * n
    observed = counts.ravel()
    expected = expected.ravel()
    outside_obs, outside_exp = n - observed.sum(), n - expected.sum()
    keep = expected >= 5
    stat = np.sum((observed[keep] - expected[keep]) ** 2 / expected[keep])
    rest_o = observed[~keep].sum() + outside_obs
    rest_e = expected[~keep].sum() + outside_exp
    df = int(keep.sum())
    if rest_e >= 5:
        stat += (rest_o - rest_e) ** 2 / rest_e
        df += 1
    return float(stat), df - 1


def rays_at(point, n=9, noise_deg=1.0, seed=0, eye=EYE):
    rng = np.random.default_rng(seed)
    d = np.asarray(point) - eye
    d = d / np.linalg.norm(d) + rng.normal(0, math.radians(noise_deg), size=(n, 3))
    return np.tile(eye, (n, 1)), d


PRIORS = {
    "proximity": (
        proximity_prior([-0.6, 0.0, 0.0], Z, offset=(0.0, 0.22)),
        (-1.5, -1.0),
        (0.3, 1.2),
    ),
    "gaze": (gaze_prior(*rays_at([-0.2, 0.1, Z]), Z), (-0.35, -0.05), (-0.05, 0.25)),
    "objects": (
        object_prior([[-0.3, 0.0, Z], [-0.2, 0.1, Z], [-0.1, -0.1, Z]], Z, 0.045, [1.0, 0.5, 0.8]),
        (-0.4, -0.2),
        (0.0, 0.2),
    ),
}


@pytest.mark.parametrize("name", sorted(PRIORS))
def test_samples_of_each_prior_match_its_log_prob_by_binned_chi_square(name):
    prior, lo, hi = PRIORS[name]
    stat, df = binned_chi_square(prior, lo, hi)
    assert df > 20
    assert stat < chi2_quantile(df), (stat, df)


def test_samples_of_the_mixture_match_its_log_prob_by_binned_chi_square():
    weights = PriorWeights(proximity=0.1, gaze=0.5, objects=0.4).as_dict()
    mix = MixturePrior({k: v[0] for k, v in PRIORS.items()}, weights)
    stat, df = binned_chi_square(mix, (-0.5, -0.3), (0.1, 0.4), bins=15)
    assert stat < chi2_quantile(df), (stat, df)
    # And a wrong density would fail the same test: the mixture without its proximity part.
    wrong = MixturePrior(
        {k: v[0] for k, v in PRIORS.items() if k != "proximity"}, {"gaze": 0.5, "objects": 0.4}
    )
    pts = mix.sample(np.random.default_rng(1), 20_000)
    assert np.mean(wrong.log_prob(pts) < -20) > 0.02  # mass the wrong density cannot explain


def test_proximity_prior_is_the_papers_normal_with_covariance_point_one():
    prior = proximity_prior([-0.6, 0.0, 0.0], Z, offset=(0.0, 0.0))
    np.testing.assert_allclose(prior.covs[0], 0.1 * np.eye(2))
    peak = prior.log_prob([[-0.6, 0.0]])[0]
    assert peak == pytest.approx(-math.log(2 * math.pi * 0.1))
    # One sigma (0.316 m) away: the density falls by exp(-1/2).
    assert prior.log_prob([[-0.6 + math.sqrt(0.1), 0.0]])[0] == pytest.approx(peak - 0.5)
    # The offset turns with the person's heading: facing +y, "left" is -x.
    turned = proximity_prior([0.0, 0.0, math.pi / 2], Z, offset=(0.0, 0.2))
    np.testing.assert_allclose(turned.means[0], [-0.2, 0.0], atol=1e-12)


def test_gaze_prior_centres_on_the_ray_table_intersection():
    target = np.array([-0.15, 0.2, Z])
    o, d = rays_at(target, n=9, noise_deg=0.0)
    prior = gaze_prior(o, d, Z)
    np.testing.assert_allclose(prior.means[0], target[:2], atol=1e-9)
    hits, _ = gaze_hits(o, d, Z)
    np.testing.assert_allclose(hits, np.tile(target[:2], (9, 1)), atol=1e-9)
    # Identical rays have no scatter: the covariance is the floor, L tan(2.5 deg) across.
    length = np.linalg.norm(target - EYE)
    across = length * math.tan(math.radians(2.5))
    eig = np.linalg.eigvalsh(prior.covs[0])
    assert math.sqrt(eig[0]) == pytest.approx(across, rel=1e-6)
    assert math.sqrt(eig[1]) > across  # stretched along the ray by 1 / sin(elevation)


def test_gaze_prior_weighs_fixations_by_recency_and_duration_and_ignores_the_box():
    a, b, box = [-0.3, 0.0, Z], [-0.1, 0.2, Z], [-0.05, 0.48, Z]
    oa, da = rays_at(a, n=9, noise_deg=0.0)  # 0.3 s on a, ending 0.1 s ago
    ob, db = rays_at(b, n=3, noise_deg=0.0)  # 0.1 s on b, now
    origins, directions = np.vstack([oa, ob]), np.vstack([da, db])
    ages = np.append(np.arange(12, 3, -1), np.arange(2, -1, -1)) / 30.0
    prior = gaze_prior(origins, directions, Z, ages=ages, recency=0.3, tail_weight=0.2)
    # Two fixations, each a core and a tail mode (0.8 : 0.2 of its weight, 3x the spread).
    assert len(prior) == 4
    np.testing.assert_allclose(prior.means[[0, 2]], [a[:2], b[:2]], atol=1e-9)
    w = prior.weights
    assert w[1] / w[0] == pytest.approx(0.25) and w[3] / w[2] == pytest.approx(0.25)
    np.testing.assert_allclose(prior.covs[1], 9 * prior.covs[0])
    # Weight: the sum of exp(-age / 0.3 s) over each fixation's rays.
    want = np.exp(-ages[:9] / 0.3).sum() / np.exp(-ages[9:] / 0.3).sum()
    assert (w[0] + w[1]) / (w[2] + w[3]) == pytest.approx(want)
    # Without recency the longer fixation weighs 3 times the shorter.
    flat = gaze_prior(origins, directions, Z, ages=ages, recency=0.0)
    w = flat.weights
    assert (w[0] + w[1]) / (w[2] + w[3]) == pytest.approx(3.0)
    # A fixation on the box carries no weight; only the box: no gaze prior.
    obox, dbox = rays_at(box, n=6, noise_deg=0.0)
    rect = [(-0.05, 0.48, 0.138, 0.138)]
    mixed = gaze_prior(np.vstack([oa, obox]), np.vstack([da, dbox]), Z, exclude=rect)
    assert len(mixed) == 2
    np.testing.assert_allclose(mixed.means[0], a[:2], atol=1e-9)
    assert gaze_prior(obox, dbox, Z, exclude=rect) is None


def test_gaze_prior_tail_keeps_a_biased_fixations_neighbour_possible():
    target, neighbour = np.array([-0.2, 0.1, Z]), np.array([-0.2, 0.3, Z])
    o, d = rays_at(target, n=9, noise_deg=0.0)
    light = gaze_prior(o, d, Z, tail_weight=0.0)
    heavy = gaze_prior(o, d, Z, tail_weight=0.2)
    # 20 cm off the fixation the Gaussian all but rules the cube out (about e^-19 of the
    # peak); the tail keeps it at about e^-6.
    assert light.log_prob(neighbour[None])[0] < heavy.log_prob(neighbour[None])[0] - 10.0
    assert heavy.log_prob(target[None])[0] > heavy.log_prob(neighbour[None])[0]


def test_gaze_prior_widens_with_scattered_rays():
    target = [-0.2, 0.1, Z]
    one = math.radians(90.0)  # every ray one fixation
    tight = gaze_prior(*rays_at(target, noise_deg=0.5, seed=3), Z, break_angle=one)
    wide = gaze_prior(*rays_at(target, noise_deg=6.0, seed=3), Z, break_angle=one)
    assert np.linalg.det(wide.covs[0]) > 4 * np.linalg.det(tight.covs[0])
    np.testing.assert_allclose(tight.means[0], target[:2], atol=0.01)


def test_gaze_rays_that_point_upward_or_off_the_table_are_ignored():
    o, d = rays_at([-0.2, 0.1, Z], n=5, noise_deg=0.0)
    up = np.array([[1.0, 0.0, 0.3]])  # upward
    level = np.array([[1.0, 0.0, 0.0]])
    far = np.array([[1.0, 0.0, -0.2]])  # meets the plane 3 m away: off the table
    nan = np.full((1, 3), np.nan)
    origins = np.vstack([o, [EYE] * 4])
    dirs = np.vstack([d, up, level, far, nan])
    hits, idx = gaze_hits(origins, dirs, Z, table_half=(0.45, 0.6))
    assert list(idx) == [0, 1, 2, 3, 4]
    prior = gaze_prior(origins, dirs, Z, table_half=(0.45, 0.6))
    np.testing.assert_allclose(prior.means[0], [-0.2, 0.1], atol=1e-9)
    assert gaze_prior(origins[5:], dirs[5:], Z, table_half=(0.45, 0.6)) is None


def test_object_modes_sit_at_the_objects_and_widen_with_low_confidence():
    objects = np.array([[-0.3, 0.0, Z], [-0.2, 0.1, Z]])
    prior = object_prior(objects, Z, 0.045, [1.0, 1.0])
    np.testing.assert_allclose(prior.means, objects[:, :2])
    at = prior.log_prob(objects)
    between = prior.log_prob([[-0.25, 0.05]])[0]
    assert np.all(at > between + 3)
    np.testing.assert_allclose(np.sqrt(prior.covs[:, 0, 0]), 0.0225)  # half the edge
    doubtful = object_prior(objects, Z, 0.045, [1.0, 0.25])
    assert np.sqrt(doubtful.covs[1, 0, 0]) == pytest.approx(0.045)
    assert doubtful.weights[1] == pytest.approx(0.2)
    assert object_prior(np.zeros((0, 3)), Z) is None


def test_mixture_renormalises_when_a_component_drops_out():
    prox = PRIORS["proximity"][0]
    objs = PRIORS["objects"][0]
    weights = PriorWeights(proximity=0.1, gaze=0.5, objects=0.4).as_dict()
    mix = MixturePrior({"proximity": prox, "gaze": None, "objects": objs}, weights)
    assert mix.names == ("proximity", "objects")
    np.testing.assert_allclose(mix.weights, [0.2, 0.8])
    pts = np.random.default_rng(0).uniform(-0.5, 0.3, size=(50, 2))
    expected = np.log(0.2 * np.exp(prox.log_prob(pts)) + 0.8 * np.exp(objs.log_prob(pts)))
    np.testing.assert_allclose(mix.log_prob(pts), expected, rtol=1e-10)
    # Nothing left: flat (zeros), and it cannot be sampled.
    empty = MixturePrior({"proximity": None, "gaze": None, "objects": None}, weights)
    assert empty.empty
    np.testing.assert_array_equal(grid_log_weights(empty, np.zeros((4, 3))), 0.0)
    with pytest.raises(ValueError, match="empty"):
        empty.sample(np.random.default_rng(0), 3)


def test_make_mixture_without_gaze_is_the_proximity_object_mixture():
    p = PriorParams()
    objects = np.array([[-0.3, 0.0, Z], [-0.2, 0.1, Z]])
    mix = make_mixture(p, Z, [-0.6, 0.0, 0.0], None, None, objects, [0.9, 0.8])
    assert mix.names == ("proximity", "objects")
    np.testing.assert_allclose(mix.weights, [0.2, 0.8])


def log_sum_exp(c):
    top = c.max(axis=1, keepdims=True)
    return (top + np.log(np.exp(c - top).sum(axis=1, keepdims=True)))[:, 0]


def test_log_prob_is_the_log_sum_exp_of_the_weighted_components_far_and_near():
    """The compiled pass (which skips terms below e^-50 of the largest) against the plain
    log-sum-exp of every component's terms, near the modes and metres away."""
    objs = object_prior(
        np.random.default_rng(2).uniform(-0.4, 0.2, size=(16, 3)),
        Z,
        0.045,
        np.random.default_rng(3).uniform(0.7, 1.0, size=16),
    )
    gaze = PRIORS["gaze"][0]
    prox = PRIORS["proximity"][0]
    pts = np.random.default_rng(1).uniform(-1.5, 1.5, size=(4000, 2))
    pts[:100] = objs.means[np.arange(100) % 16] + 0.01  # at the modes
    for prior in (objs, gaze, prox):
        want = log_sum_exp(prior.component_log_probs(pts))
        np.testing.assert_allclose(prior.log_prob(pts), want, rtol=1e-13, atol=1e-13)
    mix = MixturePrior({"proximity": prox, "gaze": gaze, "objects": objs}, PriorWeights().as_dict())
    terms = [
        np.log(w) + log_sum_exp(p.component_log_probs(pts))
        for w, p in zip(mix.weights, mix.components, strict=True)
    ]
    want = log_sum_exp(np.column_stack(terms))
    np.testing.assert_allclose(mix.log_prob(pts), want, rtol=1e-13, atol=1e-13)
    assert np.isnan(mix.log_prob([[np.nan, 0.0]])).all()


@pytest.mark.parametrize("m", [1, 16])
def test_diagonal_covariances_factor_exactly_as_lapack(m):
    var = np.random.default_rng(m).uniform(1e-4, 0.2, size=(m, 2))
    covs = var[:, :, None] * np.eye(2)[None]
    prior = GaussianMixture2D(np.ones(m), np.zeros((m, 2)), covs, Z)
    np.testing.assert_array_equal(prior._chol, np.linalg.cholesky(covs))
    np.testing.assert_array_equal(prior._inv, np.linalg.inv(covs))
    covs[-1, 1, 1] = 0.0  # not positive definite
    with pytest.raises(np.linalg.LinAlgError):
        GaussianMixture2D(np.ones(m), np.zeros((m, 2)), covs, Z)


# ----------------------------------------------------------------------------- LeafSystem


def small_grid():
    xs, ys = np.meshgrid(np.arange(-0.40, 0.01, 0.01), np.arange(-0.2, 0.31, 0.01), indexing="ij")
    cells = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, Z)])
    return SimpleNamespace(cells_world=cells)


def gaze_vector(point):
    d = np.asarray(point) - EYE
    return np.concatenate([EYE, d / np.linalg.norm(d)])


@pytest.fixture(scope="module")
def system():
    params = PriorParams(gaze_window=0.3)
    return PriorMixture(small_grid(), params, max_objects=4, table_half=(0.45, 0.6))


def fix_inputs(system, context, gaze_point, objects=None):
    system.GetInputPort("human_pose").FixValue(context, [-0.6, 0.0, 0.0])
    system.GetInputPort("gaze_ray").FixValue(context, gaze_vector(gaze_point))
    rows = np.zeros((4, 3)) if objects is None else objects
    system.GetInputPort("object_positions").FixValue(context, rows.ravel())
    mask = np.zeros(4) if objects is None else np.ones(4)
    system.GetInputPort("object_mask").FixValue(context, mask)


def argmax_cell(system, context):
    lw = system.GetOutputPort("prior_log_weights").Eval(context)
    return small_grid().cells_world[int(np.argmax(lw))]


def test_leaf_system_prior_follows_the_gaze_of_its_own_context_and_forgets_after_the_window(
    system,
):
    a_point, b_point = [-0.3, 0.0, Z], [-0.1, 0.2, Z]
    sim_a, sim_b = Simulator(system), Simulator(system)
    ctx_a, ctx_b = sim_a.get_mutable_context(), sim_b.get_mutable_context()
    fix_inputs(system, ctx_a, a_point)
    fix_inputs(system, ctx_b, b_point)
    # Before any ray is recorded: no gaze component, the proximity prior alone.
    mix = system.GetOutputPort("prior").Eval(ctx_a)
    assert mix.names == ("proximity",)
    sim_a.Initialize()
    sim_b.Initialize()
    sim_a.AdvanceTo(0.21)
    sim_b.AdvanceTo(0.21)
    np.testing.assert_allclose(argmax_cell(system, ctx_a)[:2], a_point[:2], atol=0.011)
    np.testing.assert_allclose(argmax_cell(system, ctx_b)[:2], b_point[:2], atol=0.011)
    assert len(system.recent_rays(ctx_a)) == 7  # frames at 0, 1/30, ..., 0.2 s
    # The person looks elsewhere: after the 0.3 s window only the new fixation remains.
    system.GetInputPort("gaze_ray").FixValue(ctx_a, gaze_vector(b_point))
    sim_a.AdvanceTo(0.36)
    gaze = system.GetOutputPort("prior").Eval(ctx_a).components[1]
    # Both fixations in the window: a core and a tail mode each, the recent one heavier.
    assert len(gaze) == 4
    np.testing.assert_allclose(gaze.means[[0, 2]], [a_point[:2], b_point[:2]], atol=1e-9)
    assert gaze.weights[2] > gaze.weights[0]
    sim_a.AdvanceTo(0.61)
    mix = system.GetOutputPort("prior").Eval(ctx_a)
    np.testing.assert_allclose(mix.components[1].means[0], b_point[:2], atol=1e-9)
    assert len(system.recent_rays(ctx_a)) == 9  # 0.3 s at 30 Hz
    # Context b never saw a's new ray.
    np.testing.assert_allclose(argmax_cell(system, ctx_b)[:2], b_point[:2], atol=0.011)
    # Re-initialising clears the history.
    ctx_a.SetTime(0.0)
    sim_a.Initialize()
    assert len(system.recent_rays(ctx_a)) == 0


def test_leaf_system_objects_and_dropouts(system):
    objects = np.array([[-0.3, 0.1, Z], [-0.2, -0.1, Z], [-0.1, 0.2, Z], [-0.35, -0.15, Z]])
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    fix_inputs(system, ctx, [-0.2, -0.1, Z], objects)
    sim.Initialize()
    sim.AdvanceTo(0.11)
    mix = system.GetOutputPort("prior").Eval(ctx)
    assert mix.names == ("proximity", "gaze", "objects")
    np.testing.assert_allclose(argmax_cell(system, ctx)[:2], [-0.2, -0.1], atol=0.011)
    assert len(system.recent_rays(ctx)) == 4
    # NaN rays (tracker dropouts) are not recorded: the old ones age out, gaze drops out.
    system.GetInputPort("gaze_ray").FixValue(ctx, np.full(6, np.nan))
    sim.AdvanceTo(0.45)
    assert len(system.recent_rays(ctx)) == 0
    assert system.GetOutputPort("prior").Eval(ctx).names == ("proximity", "objects")
    lw = system.GetOutputPort("prior_log_weights").Eval(ctx)
    assert np.all(np.isfinite(lw))


def test_prior_mixture_feeds_the_estimator_whose_posterior_before_an_onset_is_that_prior():
    abc = GridAbc()
    builder = DiagramBuilder()
    prior = builder.AddSystem(PriorMixture(abc.grid, PriorParams(), max_objects=16))
    estimator = builder.AddSystem(AbcIntentEstimator(abc, max_objects=16))
    builder.Connect(
        prior.GetOutputPort("prior_log_weights"), estimator.GetInputPort("prior_log_weights")
    )
    builder.ExportInput(prior.GetInputPort("human_pose"), "human_pose")
    builder.ExportInput(prior.GetInputPort("gaze_ray"), "gaze_ray")
    builder.ExportInput(estimator.GetInputPort("hand_position"), "hand_position")
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    target = abc.cells[len(abc.cells) // 2]
    eye = np.array([-0.53, 0.0, 0.68])
    d = (target - eye) / np.linalg.norm(target - eye)
    diagram.GetInputPort("human_pose").FixValue(ctx, [-0.6, 0.0, 0.0])
    diagram.GetInputPort("gaze_ray").FixValue(ctx, np.concatenate([eye, d]))
    home = abc.grid.to_world(abc.surrogate.card.start_centre[None])[0]
    diagram.GetInputPort("hand_position").FixValue(ctx, home)
    sim.Initialize()
    sim.AdvanceTo(0.25)
    est_ctx = estimator.GetMyContextFromRoot(ctx)
    post = estimator.GetOutputPort("posterior").Eval(est_ctx)
    lw = prior.GetOutputPort("prior_log_weights").Eval(prior.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(post, np.exp(lw - lw.max()) / np.exp(lw - lw.max()).sum(), rtol=1e-9)
    assert np.linalg.norm(abc.cells[np.argmax(post)][:2] - target[:2]) < 0.015


def test_the_gaze_window_keeps_the_rays_of_the_last_window_seconds_up_to_now():
    times = np.append(np.arange(12) / 30.0, np.nan)
    keep = in_gaze_window(times, 10 / 30.0, 0.3)
    assert np.flatnonzero(keep).tolist() == list(range(2, 11))  # 9 frames: 1/30 s .. 0.3 s old
    assert np.flatnonzero(in_gaze_window(times, 10 / 30.0 + 1e-6, 0.3)).tolist() == list(
        range(2, 11)
    )
    assert not in_gaze_window([0.5], 0.5 - 1e-6, 0.3).any()  # not from the future
