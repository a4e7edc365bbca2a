"""The simulated person's reach reference: endpoint scatter, bell-shaped speed, durations."""

import numpy as np
import pytest

from models import human_model
from systems.human_arm_generator import N_SAMPLES, HumanArmCore
from systems.human_reach import HumanReachParams, draw_reach

START = np.array([0.13, 0.26, 0.96])  # the home hand (base frame, m)


def targets(rng, n):
    return np.column_stack(
        [rng.uniform(0.22, 0.63, n), rng.uniform(-0.22, 0.52, n), np.full(n, 0.9225)]
    )


@pytest.fixture(scope="module")
def reaches():
    rng = np.random.default_rng(7)
    return [draw_reach(rng, START, t) for t in targets(np.random.default_rng(8), 300)]


def test_reach_ends_within_its_anisotropic_scatter_of_the_target(reaches):
    along, across = [], []
    for r in reaches:
        x, v = r.reference([-0.1, r.duration, r.duration + 0.5])
        np.testing.assert_allclose(x[0], r.start)
        np.testing.assert_allclose(x[1:], [r.endpoint, r.endpoint], atol=1e-12)
        np.testing.assert_allclose(v[[0, 2]], 0.0, atol=1e-12)
        d = r.aim - r.start
        fwd = np.array([d[0], d[1], 0.0]) / np.hypot(d[0], d[1])
        left = np.array([-fwd[1], fwd[0], 0.0])
        along.append((r.endpoint - r.aim) @ fwd)
        across.append((r.endpoint - r.aim) @ left)
    sa, sc = np.std(along), np.std(across)
    assert 0.0045 < sa < 0.0075 and 0.0022 < sc < 0.0038
    assert 1.5 < sa / sc < 2.5  # up to twice as wide along the movement
    assert max(np.linalg.norm(r.endpoint - r.aim) for r in reaches) < 0.03


def test_speed_is_bell_shaped_peaking_before_the_midpoint_with_a_slow_final_approach(reaches):
    peaks, late = [], []
    for r in reaches:
        t = np.linspace(0.0, r.duration, 1001)
        _, v = r.reference(t)
        speed = np.linalg.norm(v, axis=1)
        i = int(np.argmax(speed))
        peaks.append(t[i] / r.duration)
        late.append(speed[750] / speed[i])
        assert speed[0] < 1e-9 and speed[-1] < 0.05 * speed[i]
        # One bell: no dip before the peak or bump after it of more than 2 % of the peak.
        assert np.all(speed[:i] >= np.maximum.accumulate(speed[:i]) - 0.02 * speed[i])
        after = speed[i:][::-1]
        assert np.all(after >= np.maximum.accumulate(after) - 0.02 * speed[i])
    assert 0.35 <= np.median(peaks) <= 0.45
    assert np.percentile(peaks, 95) < 0.5
    assert np.median(late) < 0.3  # slow approach from 75 % of the movement


def test_path_lifts_in_the_vertical_plane_and_bows_sideways(reaches):
    for r in reaches[:50]:
        x, _ = r.reference(np.linspace(0.0, r.duration, 601))
        d = r.endpoint - r.start
        h = np.array([d[0], d[1], 0.0])
        u = (x - r.start) @ h / (h @ h)  # progress along the line (the bow is across it)
        straight = r.start + u[:, None] * d
        off = x - straight
        left = np.array([-h[1], h[0], 0.0]) / np.linalg.norm(h)
        assert np.max(off[:, 2]) == pytest.approx(r.lift, abs=2e-4)
        assert np.argmax(off[:, 2]) < np.argmax(off @ left * np.sign(r.bow) + 1e-12) + 600
        assert np.max(np.abs(off @ left)) == pytest.approx(abs(r.bow), abs=2e-4)
    for r in reaches:
        h = np.hypot(*(r.aim - r.start)[:2])
        assert min(0.03, 0.5 * h) - 1e-12 <= r.lift <= min(0.10, 0.5 * h) + 1e-12
    assert np.mean([r.bow > 0 for r in reaches]) > 0.7  # mostly to the left


def test_durations_lie_in_range_and_grow_with_distance(reaches):
    d = np.array([r.duration for r in reaches])
    dist = np.array([np.linalg.norm(r.aim - r.start) for r in reaches])
    assert d.min() >= 0.6 and d.max() <= 1.1
    assert np.corrcoef(dist, d)[0, 1] > 0.8
    near, far = d[dist < 0.2].mean(), d[dist > 0.4].mean()
    assert far - near > 0.2


def test_draws_are_reproducible_from_the_seed():
    a = draw_reach(np.random.default_rng(3), START, [0.4, 0.0, 0.9225])
    b = draw_reach(np.random.default_rng(3), START, [0.4, 0.0, 0.9225])
    c = draw_reach(np.random.default_rng(4), START, [0.4, 0.0, 0.9225])
    t = np.linspace(0, 1.2, 50)
    np.testing.assert_array_equal(a.reference(t)[0], b.reference(t)[0])
    assert not np.allclose(a.reference(t)[0], c.reference(t)[0])
    assert HumanReachParams().duration_range == (0.6, 1.1)


def test_the_arm_tracks_the_reference_with_feed_forward():
    core = HumanArmCore()
    q0 = np.asarray(human_model.HOME_POSTURE)
    start = core.hand_position(q0)
    r = draw_reach(np.random.default_rng(5), start, [0.42, 0.05, 0.9225])
    times = np.arange((N_SAMPLES - 1) * core.params.substeps + 1) * core.params.time_step
    x, v = r.reference(times)
    hand = core.reach(x_des=x, v_ff=v, q0=q0).hand
    err = np.linalg.norm(hand - x[:: core.params.substeps], axis=1)
    assert err.max() < 0.01
    assert np.linalg.norm(hand[-1] - r.endpoint) < 0.003


@pytest.mark.parametrize("hump", [0.0, 0.06])
def test_reference_at_one_time_equals_the_vectorised_reference(hump):
    rng = np.random.default_rng(11)
    for k, aim in enumerate(targets(rng, 40)):
        r = draw_reach(rng, START, aim if k else START, hump=hump)  # k = 0: no motion at all
        t = np.concatenate([[-0.3, 0.0, r.duration, r.duration + 0.2], rng.uniform(0, 1.2, 40)])
        x, v = r.reference(t)
        for i, ti in enumerate(t):
            xi, vi = r.reference_at(ti)
            np.testing.assert_allclose(xi, x[i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(vi, v[i], rtol=0, atol=1e-12)
