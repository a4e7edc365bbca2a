"""Grid ABC, Algorithm 1 and the AbcIntentEstimator LeafSystem."""

import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator

from diagrams.adapters import grid_abc_for
from diagrams.scenario import load_scenario
from systems.abc_algorithm1 import GridPrior, SurrogateGenerator, abc_reject, windowed_mse
from systems.abc_intent_estimator import STATUS_NAMES, AbcIntentEstimator
from systems.grid_abc import _EMPTY, GridAbc, _gaussian_weights_within
from systems.posterior import ObjectProbabilities
from systems.rates import OBSERVATION_RATE
from systems.reach_nuisance import fitts_duration
from systems.reach_onset import minimum_jerk_shape
from systems.reach_surrogate import SurrogateCoverageError


@pytest.fixture(scope="module")
def abc():
    return GridAbc()


@pytest.fixture(scope="module")
def uniform_abc():
    """Accept/reject on positions alone (a sharper posterior than the defaults; no heading)."""
    return GridAbc(
        kernel="uniform", tolerance=0.03, window=10, velocity_tolerance=0.0, heading_width=0.0
    )


@pytest.fixture(scope="module")
def start(abc):
    """The centre of the card's start region, in the world."""
    return abc.grid.to_world(abc.surrogate.card.start_centre[None])[0]


def cached_row(abc, start, cell, duration_index=1):
    """The surrogate's trajectory (90, 3) for one (nuisance draw, cell) row, from ``start``."""
    cache = abc.make_cache(start)
    return cache.traj[:, :, duration_index * abc.n_cells + cell].astype(float)


def test_default_grid_abc_uses_the_shipped_surrogate_and_its_grid(abc):
    assert abc.n_cells == abc.surrogate.card.data["grid"]["n_cells"]
    assert abc.cells.shape == (abc.n_cells, 3)
    assert abc.durations is None  # drawn: the Fitts prior's scatter, per row
    assert abc.n_rows == abc.n_cells * abc.n_durations == abc.n_cells * 5
    assert abc.row_shapes.shape == (abc.n_rows, 4)
    table_top_z = abc.cells[0, 2] - 0.0225  # the grid sits at the cube-centre height
    assert table_top_z == pytest.approx(0.0, abs=1e-9)


def test_running_sums_equal_a_direct_windowed_mse(start):
    abc = GridAbc(window=7, velocity_tolerance=0.0)  # positions only
    abc.start_reach(start)
    cache = abc._cache
    rng = np.random.default_rng(0)
    observed = cached_row(abc, start, 100) + rng.normal(scale=0.01, size=(90, 3))
    observed = np.concatenate([observed, observed[-5:]])  # points past the 90th
    observed[[3, 4, 40]] = np.nan  # dropouts
    everything = cache.traj.transpose(2, 0, 1).astype(float)
    for k, point in enumerate(observed):
        post = abc.observe(point)
        if k % 9 == 0 or k == len(observed) - 1:
            direct = windowed_mse(observed[: k + 1], everything, abc.window)
            rel = np.abs(post.row_mse - direct) / np.maximum(direct, 1e-300)
            assert rel.max() < 1e-5
    assert post.skipped == 3
    assert post.frames == len(observed)


def direct_sums(observed, traj, window, lam):
    """The windowed sums by their definition: squared position errors plus ``lam`` times the
    squared errors of the displacement per frame over the last two frames (one after a gap)."""
    valid = np.flatnonzero(np.all(np.isfinite(observed), axis=1))
    total = np.zeros(traj.shape[0])
    for k in valid[-window:]:
        i = min(k, traj.shape[1] - 1)
        total += np.sum((traj[:, i] - observed[k]) ** 2, axis=1)
        before = [p for p in valid[: np.searchsorted(valid, k)][-2:] if k - p <= 2]
        if before and lam > 0:
            p = before[0]
            gap = k - p
            d_obs = (observed[k] - observed[p]) / gap
            d_gen = (traj[:, i] - traj[:, i - gap]) / gap
            total += lam * np.sum((d_gen - d_obs) ** 2, axis=1)
    return total


def test_running_sums_with_velocities_equal_their_definition(start):
    abc = GridAbc(window=6, velocity_tolerance=0.15)
    assert abc.velocity_weight == pytest.approx((abc.tolerance * 30 / 0.15) ** 2)
    abc.start_reach(start)
    everything = abc._cache.traj.transpose(2, 0, 1).astype(float)
    rng = np.random.default_rng(3)
    observed = cached_row(abc, start, 200) + rng.normal(scale=0.005, size=(90, 3))
    observed = np.concatenate([observed, observed[-4:]])
    observed[[5, 20, 21, 50]] = np.nan  # dropouts: one-frame and two-frame gaps
    for k, point in enumerate(observed):
        abc.observe(point)
        if k % 7 == 0 or k == len(observed) - 1:
            want = direct_sums(observed[: k + 1], everything, abc.window, abc.velocity_weight)
            rel = np.abs(abc._sums - want) / np.maximum(want, 1e-300)
            assert rel.max() < 1e-5


def test_the_rows_durations_follow_fitts_law_from_the_start(abc, start):
    d = abc.row_durations(start).numpy().astype(float)
    distance = np.linalg.norm(np.tile(abc.cells, (abc.n_durations, 1)) - start, axis=1)
    want = fitts_duration(distance, abc.priors, abc.row_scatter)
    np.testing.assert_allclose(d, want, rtol=1e-6)
    lo, hi = abc.priors.duration_range
    assert d.min() >= lo and d.max() <= hi
    # a farther start gives longer durations on average
    far = start + abc.grid.R_W_base @ [0.0, 0.2, 0.0]
    assert abc.row_durations(far).numpy().mean() != pytest.approx(d.mean())
    # the rows' nuisance draws come from the seed
    again = GridAbc(nuisance_seed=abc.nuisance_seed)
    np.testing.assert_array_equal(again.row_shapes, abc.row_shapes)
    assert not np.array_equal(GridAbc(nuisance_seed=7).row_shapes, abc.row_shapes)


def test_a_right_handed_person_is_the_mirror_image_of_the_left():
    right = grid_abc_for(load_scenario(None, ["human.hand=right"], validate=False))
    left = grid_abc_for(load_scenario(None))
    assert right.mirror and not left.mirror and right.folded.mirror
    flip = np.diag([1.0, -1.0, 1.0])
    # the right grid's cells (kept in the left arm's frame) lie at the reflection of base y
    world_of_left_frame = left.grid.to_world(right.grid.cells_base @ flip)
    np.testing.assert_allclose(right.cells, world_of_left_frame, atol=1e-12)
    assert np.mean(left.grid.to_base(left.cells)[:, 1]) > 0  # the left hand's side
    assert np.mean(left.grid.to_base(right.cells)[:, 1]) < 0  # the right hand's side
    np.testing.assert_array_equal(right.grid.lookup(right.cells), np.arange(right.n_cells))
    # a start mirrored from the left's start region is covered
    start_B = right.surrogate.card.start_centre
    right.check_start(left.grid.to_world((flip @ start_B)[None])[0])
    with pytest.raises(SurrogateCoverageError, match="start region"):
        right.check_start(left.grid.to_world((start_B + [0, 0, 0.5])[None])[0])


def test_observing_a_cells_whole_trajectory_puts_the_map_and_the_mass_on_it(start):
    abc = GridAbc(tolerance=0.005)  # a fixed absolute RMS tolerance of 5 mm
    rng = np.random.default_rng(1)
    for cell in rng.choice(abc.n_cells, size=5, replace=False):
        observed = cached_row(abc, start, cell)
        abc.start_reach(start)
        for point in observed:
            post = abc.observe(point)
        near = np.linalg.norm(abc.cells - abc.cells[cell], axis=1) <= 0.02
        assert post.map_index == cell
        assert post.weights[near].sum() >= 0.9
        assert not post.fallback


def test_uniform_prior_and_kernel_give_exactly_the_accepted_set(uniform_abc, start):
    abc = uniform_abc
    abc.start_reach(start)
    for point in cached_row(abc, start, 2000)[:15]:
        post = abc.observe(point)
    accepted_rows = post.row_mse <= abc.tolerance**2
    assert post.accepted == accepted_rows.sum() > 0
    per_cell = accepted_rows.reshape(abc.n_durations, abc.n_cells).sum(axis=0)
    np.testing.assert_allclose(post.weights, per_cell / per_cell.sum(), rtol=1e-12)
    assert post.weights.sum() == pytest.approx(1.0)


def test_a_prior_reweights_the_accepted_set_and_excludes_minus_infinity(uniform_abc, start):
    abc = uniform_abc
    abc.start_reach(start)
    for point in cached_row(abc, start, 2000)[:15]:
        plain = abc.observe(point)
    accepted = plain.weights > 0
    log_prior = np.zeros(abc.n_cells)
    banned = np.flatnonzero(accepted)[:3]
    log_prior[banned] = -np.inf
    log_prior[np.flatnonzero(accepted)[3]] = np.log(10.0)
    post = abc.posterior(abc._sums, abc._window, log_prior)
    assert np.all(post.weights[banned] == 0.0)
    assert np.all(post.weights[~accepted] == 0.0)
    assert post.weights.sum() == pytest.approx(1.0)
    i, j = np.flatnonzero(accepted)[3:5]
    ratio = post.weights[i] / post.weights[j]
    assert ratio == pytest.approx(10.0 * plain.weights[i] / plain.weights[j])


def test_nothing_within_the_tolerance_falls_back_to_a_quantile_and_says_so(abc, start):
    abc.start_reach(start)
    for point in cached_row(abc, start, 10)[:20] + [0.0, 0.0, 0.5]:  # 50 cm above any reach
        post = abc.observe(point)
    assert post.fallback
    assert post.tolerance > abc.tolerance
    assert post.accepted >= 1
    assert np.all(np.isfinite(post.weights)) and post.weights.sum() == pytest.approx(1.0)
    # the default widens to the best row's windowed RMS error, the smallest that accepts a row
    assert abc.fallback_quantile == 0.0
    assert post.tolerance == pytest.approx(np.sqrt(abc._sums.min() / abc.window))


def test_gaussian_kernel_is_normalised_and_concentrates_on_the_observed_cell(start):
    abc = GridAbc(kernel="gaussian", tolerance=0.005)
    cell = 1500
    abc.start_reach(start)
    for point in cached_row(abc, start, cell):
        post = abc.observe(point)
    assert post.weights.sum() == pytest.approx(1.0)
    assert post.map_index == cell
    near = np.linalg.norm(abc.cells - abc.cells[cell], axis=1) <= 0.02
    assert post.weights[near].sum() >= 0.9


def test_a_nan_observation_is_skipped_and_counted(abc, start):
    abc.start_reach(start)
    row = cached_row(abc, start, 123)
    for point in row[:5]:
        before = abc.observe(point)
    after = abc.observe([np.nan, 0.0, 0.0])
    assert after.skipped == 1 and after.frames == before.frames + 1
    np.testing.assert_array_equal(after.weights, before.weights)


def test_object_probabilities_give_each_cell_to_the_nearest_object_within_the_radius(
    uniform_abc, start
):
    abc = uniform_abc
    abc.start_reach(start)
    for point in cached_row(abc, start, 3000)[:60]:
        post = abc.observe(point)
    objects = np.array([abc.cells[3000], abc.cells[3000] + [0.3, 0.0, 0.0], [9.0, 9.0, 9.0]])
    probs = post.object_probabilities(objects, radius=0.05)
    assert probs.per_object[0] > 0.9
    assert probs.per_object.sum() + probs.none == pytest.approx(1.0)
    assert probs.normalised().sum() == pytest.approx(1.0)
    masked = post.object_probabilities(objects, radius=0.05, valid=[False, True, True])
    assert masked.per_object[0] == 0.0 and masked.none > 0.9


def test_nearest_object_mass_against_a_brute_force_assignment(abc):
    rng = np.random.default_rng(0)
    weights = rng.uniform(size=abc.n_cells)
    objects = abc.cells[rng.choice(abc.n_cells, 12)] + rng.normal(0, 0.01, size=(12, 3))
    objects[5] = objects[2]  # a tie: the first of the two takes the cells
    objects[7] = np.nan  # never the nearest
    d2 = ((abc.cells[:, None, :] - objects[None]) ** 2).sum(axis=2)
    nearest = np.argmin(np.where(np.isnan(d2), np.inf, d2), axis=1)
    close = d2[np.arange(abc.n_cells), nearest] <= 0.03**2
    want = np.bincount(nearest[close], weights[close], minlength=12)
    probs = ObjectProbabilities.from_weights(weights, abc.cells, objects, 0.03)
    np.testing.assert_allclose(probs.per_object, want, rtol=1e-12)
    assert probs.per_object[5] == 0.0 and probs.per_object[7] == 0.0 and want[2] > 0
    assert probs.none == pytest.approx(weights.sum() - want.sum())


def test_step_into_a_given_array_is_the_same_step(abc, start):
    cache = abc.make_cache(start)
    window, sums = abc.new_window()
    for point in cached_row(abc, start, 1500)[:25]:
        into = np.full_like(sums, np.nan)
        w_into, s_into = abc.step(cache, window, sums, point, out=into)
        window, sums = abc.step(cache, window, sums, point)
        assert s_into is into
        np.testing.assert_array_equal(w_into, window)
        np.testing.assert_array_equal(into, sums)
    skipped, same = abc.step(cache, window, sums, [np.nan] * 3, out=np.empty_like(sums))
    assert same is sums and skipped[2] == window[2] + 1


def test_abc_reject_and_the_grid_agree_on_the_posterior_mean(start):
    abc = GridAbc(kernel="uniform", tolerance=0.03, window=10, velocity_tolerance=0.0)
    cell = 2500
    observed = cached_row(abc, start, cell)[:18]  # the first 0.6 s of a reach
    abc.start_reach(start)
    for point in observed:
        grid_post = abc.observe(point)
    # Algorithm 1 draws the nuisances as the grid's rows do: the rows' Fitts durations from
    # this start, the shapes from the card's priors
    prior = GridPrior(abc.grid, durations=abc.row_durations(start).numpy(), priors=abc.priors)
    generator = SurrogateGenerator(abc.surrogate, start, abc.grid.X_W_base)
    result = abc_reject(
        observed, prior, generator, 0.03, n=100, budget=400_000, batch=20_000,
        window=abc.window, rng=0,
    )  # fmt: skip
    assert not result.fallback and result.accepted == 100
    assert result.samples.shape == (100, 8)
    assert np.all(result.mse <= 0.03**2)
    assert np.linalg.norm(result.mean()[:3] - grid_post.mean) < 0.015


def test_abc_reject_with_a_plain_generator_and_its_fallback(abc):
    """Any callable generates; with nothing within epsilon it keeps the best quantile."""
    t = np.arange(90) / OBSERVATION_RATE

    def straight_line(rows):
        s = np.clip(t / 0.9, 0, 1)[None, :, None]
        return np.zeros((len(rows), 1, 3)) + s * rows[:, None, :3]

    prior = GridPrior(abc.grid, duration_range=(0.6, 1.2))
    observed = straight_line(np.array([[*abc.cells[7], 0.9]]))[0][:20]
    ok = abc_reject(observed, prior, straight_line, 0.01, n=50, budget=50_000, batch=5000, rng=1)
    assert ok.accepted == 50 and not ok.fallback
    assert np.linalg.norm(ok.mean()[:3] - abc.cells[7]) < 0.02
    none = abc_reject(observed + 1.0, prior, straight_line, 0.01, n=50, budget=4000, rng=1)
    assert none.fallback and none.n_simulated == 4000 and none.accepted >= 1
    assert none.tolerance > 0.01


def test_a_start_outside_the_card_is_refused(abc, start):
    with pytest.raises(SurrogateCoverageError, match="start region"):
        abc.start_reach(start + [0.0, 0.0, 0.2])
    with pytest.raises(RuntimeError, match="start_reach"):
        GridAbc().observe(start)


def test_a_scenarios_grid_abc_uses_its_settings_and_refuses_another_person(abc, start):
    scenario = load_scenario(None, ["estimator.tolerance=0.03", "estimator.durations=[0.8, 1.0]"])
    from_scenario = grid_abc_for(scenario)
    assert from_scenario.tolerance == 0.03 and from_scenario.n_durations == 2
    assert from_scenario.kernel == "gaussian" and from_scenario.window == 10  # EstimatorConfig
    before = torch.get_num_threads()
    from_scenario.make_cache(start)
    assert from_scenario.threads == 1 and torch.get_num_threads() == before
    np.testing.assert_allclose(from_scenario.cells, abc.cells)  # the default person's grid
    with pytest.raises(SurrogateCoverageError, match="height"):
        grid_abc_for(load_scenario(None, ["human.height=1.80"], validate=False))
    with pytest.raises(SurrogateCoverageError, match="durations"):
        grid_abc_for(load_scenario(None, ["estimator.durations=[2.5]"], validate=False))


# ---------------------------------------------------------------------------- LeafSystem


def human_like_reach(start, target, onset=0.5, duration=0.8, frames=75):
    """Hand samples at 30 Hz: rest, then a minimum-jerk reach to ``target``."""
    t = np.arange(frames) / OBSERVATION_RATE
    s = minimum_jerk_shape((t - onset) / duration)[:, None]
    return start + s * (np.asarray(target) - start)


def run_estimator(estimator, context, hand, gate=None):
    """Feeds 30 Hz hand samples; returns per-frame (status, posterior weights)."""
    context.SetTime(0.0)
    simulator = Simulator(estimator, context)
    simulator.Initialize()
    out = []
    for i, p in enumerate(hand):
        estimator.GetInputPort("hand_position").FixValue(context, p)
        estimator.GetInputPort("reach_gate").FixValue(context, [1.0 if gate is None else gate[i]])
        simulator.AdvanceTo(i / OBSERVATION_RATE + 1e-6)
        status = estimator.GetOutputPort("estimator_status").Eval(context).copy()
        out.append((status, estimator.GetOutputPort("posterior").Eval(context).copy()))
    return out


@pytest.fixture(scope="module")
def estimator(uniform_abc):
    return AbcIntentEstimator(uniform_abc, max_objects=4)


def test_estimator_detects_the_onset_and_finds_the_target_cube(estimator, abc, start):
    target = abc.cells[2200]
    hand = human_like_reach(start, target)
    context = estimator.CreateDefaultContext()
    objects = np.array([target, target + [0.12, 0.0, 0.0], target + [0.0, -0.12, 0.0], [0, 0, 0]])
    estimator.GetInputPort("object_positions").FixValue(context, objects.ravel())
    estimator.GetInputPort("object_mask").FixValue(context, [1.0, 1.0, 1.0, 0.0])
    log = run_estimator(estimator, context, hand)
    reaching = np.array([s[STATUS_NAMES.index("reaching")] for s, _ in log])
    assert reaching[:15].sum() == 0 and reaching[-1] == 1.0
    onset_time = log[-1][0][STATUS_NAMES.index("onset_time")]
    assert abs(onset_time - 0.5) <= 1.0 / OBSERVATION_RATE
    np.testing.assert_allclose(log[0][1], 1.0 / abc.n_cells)  # the prior before the onset
    probs = estimator.GetOutputPort("object_probabilities").Eval(context)
    assert probs[0] > 0.8 and probs[3] == 0.0
    assert probs.sum() == pytest.approx(1.0)
    map_target = estimator.GetOutputPort("map_target").Eval(context)
    assert np.linalg.norm(map_target - target) < 0.03


def test_two_contexts_and_reinitialisation_reproduce_a_run(estimator, abc, start):
    hand_a = human_like_reach(start, abc.cells[500])
    hand_b = human_like_reach(start, abc.cells[3500], onset=0.4)
    ctx_a, ctx_b = estimator.CreateDefaultContext(), estimator.CreateDefaultContext()
    first = run_estimator(estimator, ctx_a, hand_a)
    other = run_estimator(estimator, ctx_b, hand_b)
    again = run_estimator(estimator, ctx_a, hand_a)  # Initialize() again on a used Context
    for (s1, w1), (s2, w2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(s1, s2)
        np.testing.assert_array_equal(w1, w2)
    assert np.argmax(first[-1][1]) != np.argmax(other[-1][1])
    # the two Contexts stepped in turn give what each gives alone
    sims = []
    for ctx in (ctx_a, ctx_b):
        ctx.SetTime(0.0)
        sims.append(Simulator(estimator, ctx))
        sims[-1].Initialize()
    for i in range(len(hand_a)):
        for sim, ctx, hand in ((sims[0], ctx_a, hand_a), (sims[1], ctx_b, hand_b)):
            estimator.GetInputPort("hand_position").FixValue(ctx, hand[i])
            estimator.GetInputPort("reach_gate").FixValue(ctx, [1.0])
            sim.AdvanceTo(i / OBSERVATION_RATE + 1e-6)
        np.testing.assert_array_equal(estimator.GetOutputPort("posterior").Eval(ctx_a), first[i][1])
        np.testing.assert_array_equal(estimator.GetOutputPort("posterior").Eval(ctx_b), other[i][1])


def test_a_closed_gate_keeps_the_prior_and_ends_the_reach(estimator, abc, start):
    hand = human_like_reach(start, abc.cells[2200])
    context = estimator.CreateDefaultContext()
    log = run_estimator(estimator, context, hand, gate=np.zeros(len(hand)))
    assert all(s[0] == 0.0 for s, _ in log)
    gate = np.ones(len(hand))
    gate[60:] = 0.0
    log = run_estimator(estimator, context, hand, gate=gate)
    assert log[59][0][0] == 1.0 and log[-1][0][0] == 0.0
    np.testing.assert_allclose(log[-1][1], 1.0 / abc.n_cells)


def test_the_vectorised_gaussian_weights_equal_the_compiled_kernel(abc, start):
    cache = abc.make_cache(start)
    window, sums = abc.new_window()
    rng = np.random.default_rng(2)
    for point in cached_row(abc, start, 900)[:20] + rng.normal(0, 0.002, (20, 3)):
        window, sums = abc.step(cache, window, sums, point)
    n_in = abc.window
    threshold = abc.tolerance**2 * n_in
    scale = 1.0 / (2.0 * abc.tolerance**2 * n_in)
    fast = np.empty(abc.n_cells)
    compiled = np.empty(abc.n_cells)
    got = abc._gaussian_numpy(sums, threshold, scale, None, fast)
    want = _gaussian_weights_within(
        sums, threshold, scale, _EMPTY, False, abc.n_durations, abc.n_cells, compiled
    )
    assert got[0] == want[0] > 0
    np.testing.assert_allclose(fast, compiled, rtol=1e-4, atol=1e-12)
    prior = rng.uniform(0.5, 1.0, abc.n_cells)
    abc._gaussian_numpy(sums, threshold, scale, prior, fast)
    _gaussian_weights_within(
        sums, threshold, scale, prior, True, abc.n_durations, abc.n_cells, compiled
    )
    np.testing.assert_allclose(fast, compiled, rtol=1e-4, atol=1e-12)


def test_a_first_inference_of_some_samples_fills_the_rest_when_they_are_read(start):
    lazy = GridAbc(first_samples=10)
    full = GridAbc(first_samples=90)
    a, b = lazy.make_cache(start), full.make_cache(start)
    assert a.ready == 10 and b.ready == 90
    np.testing.assert_array_equal(a.upto(9)[:10], b.traj[:10])
    window, sums = lazy.new_window()
    window_b, sums_b = full.new_window()
    for point in cached_row(full, start, 77)[:14]:  # the 11th observation reads sample 10
        window, sums = lazy.step(a, window, sums, point)
        window_b, sums_b = full.step(b, window_b, sums_b, point)
    assert a.ready == 90
    np.testing.assert_array_equal(a.traj, b.traj)
    np.testing.assert_array_equal(sums, sums_b)


def test_the_heading_term_weighs_each_cell_by_its_offset_from_the_direction_of_travel(start):
    abc = GridAbc(heading_width=0.02, heading_spread=0.1)
    window, _ = abc.new_window()
    cache = abc.make_cache(start)
    sums = np.zeros(abc.n_rows)
    # the hand along +x at 0.6 m/s (2 cm per frame), one frame lost: the velocity is taken, as
    # the velocity ray takes it, between the latest point and the latest one 3 frames before
    hand = start + np.array([0.1, 0.0, 0.0])
    for dx in (-0.08, -0.06, -0.04, np.nan, 0.0):
        p = hand + [dx, 0.0, 0.0] if np.isfinite(dx) else np.full(3, np.nan)
        window, sums = abc.step(cache, window, sums, p)
    cells = np.array(
        [
            [0.20, 0.0, 0.0],  # 20 cm ahead on the path
            [0.20, 0.05, 0.0],  # 20 cm ahead, 5 cm across
            [-0.05, 0.0, 0.0],  # 5 cm behind
            [0.0, -0.30, 0.0],  # 30 cm to the side
        ]
    )
    grid = abc.cells
    idx = [int(np.argmin(np.linalg.norm(grid[:, :2] - (hand[:2] + c[:2]), axis=1))) for c in cells]
    rel = grid[idx, :2] - hand[:2]  # the cells as they lie on the grid
    h = abc.heading_weights(window).copy()  # the buffer is the next call's
    along, perp = rel[:, 0], rel[:, 1]
    ahead = np.maximum(along, 0.0)
    e = -0.5 * perp**2 / (0.02**2 + (0.1 * ahead) ** 2) - 0.5 * np.minimum(along, 0) ** 2 / 0.02**2
    np.testing.assert_allclose(h[idx], np.exp(np.maximum(e, -30.0)), rtol=1e-5)  # float32
    # 5 cm across at 20 cm ahead keeps about a fifth of the weight on the path; 5 cm behind
    # about 4 %; 30 cm to the side e^-30 (never zero: the prior's zeros stay the only ones)
    assert h[idx[0]] > 0.9
    assert 0.1 < h[idx[1]] < 0.3 and 0.01 < h[idx[2]] < 0.1
    assert h[idx[3]] == pytest.approx(np.exp(-30.0), rel=1e-5) and h.min() > 0
    # the posterior: the kernel's weights times these, normalised
    plain = GridAbc(heading_width=0.0).posterior(sums, window).weights
    got = abc.posterior(sums, window).weights
    np.testing.assert_allclose(got, plain * h / np.dot(plain, h), rtol=1e-9, atol=1e-15)


def test_a_still_hand_or_no_heading_term_leaves_the_kernel_weights(start):
    with_heading, without = GridAbc(), GridAbc(heading_width=0.0)
    row = cached_row(without, start, 1500)
    for abc in (with_heading, without):
        abc.start_reach(start)
    for point in row[:12]:
        a, b = with_heading.observe(point), without.observe(point)
    assert not np.allclose(a.weights, b.weights)  # moving: the heading term acts
    assert without.heading_weights(without._window) is None
    assert with_heading.heading_weights(with_heading._window, width=0.0) is None
    assert with_heading.heading_weights(with_heading._window) is not None
    # the hand standing still (below 5 cm/s) after the same start: left as the kernel has it
    for abc in (with_heading, without):
        abc.start_reach(start)
    for _ in range(6):
        a, b = with_heading.observe(row[0]), without.observe(row[0])
    np.testing.assert_array_equal(a.weights, b.weights)


def test_a_hand_heading_straight_for_a_cell_puts_more_mass_there_with_the_heading_term(start):
    # a straight, constant-speed path (no minimum-jerk start, no lift): timing and shape unlike
    # the rows'; the heading term reads where it points
    with_heading, without = GridAbc(), GridAbc(heading_width=0.0)
    target = with_heading.cells[1500]
    path = start + np.linspace(0.0, 0.35, 12)[:, None] * (target - start)
    for abc in (with_heading, without):
        abc.start_reach(start)
        for point in path:
            post = abc.observe(point)
        near = np.linalg.norm(abc.cells[:, :2] - target[:2], axis=1) <= 0.05
        abc.mass = post.weights[near].sum()
    assert with_heading.mass > 1.5 * without.mass
