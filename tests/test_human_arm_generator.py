"""The generator's plain core (eqs. 1-3): reaching, limits, repulsion, nullspace, tracking."""

from pathlib import Path

import numpy as np
import pytest

from diagrams import layout
from diagrams.scenario import load_scenario
from models import human_model
from systems.human_arm_generator import (
    N_SAMPLES,
    SAMPLE_RATE,
    GeneratorParams,
    HumanArmCore,
    human_like,
    minimum_jerk,
    repulsion,
    shaped,
)
from systems.reach_nuisance import CORRECTION_ONSET, fitts_duration, gamma_for_peak

REPO = Path(__file__).resolve().parents[1]
HOME = np.asarray(human_model.HOME_POSTURE)


@pytest.fixture(scope="module")
def core():
    return HumanArmCore()


@pytest.fixture(scope="module")
def grid():
    return layout.reach_grid(load_scenario(REPO / "scenarios/default.yaml"))


@pytest.fixture(scope="module")
def reaches(core, grid):
    """Reaches from home to 200 seeded cells of the reach grid (base frame)."""
    rng = np.random.default_rng(200)
    targets = grid.cells_base[rng.choice(len(grid), 200, replace=False)]
    durations = rng.uniform(0.6, 1.2, size=200)
    return targets, [core.reach(t, duration=d) for t, d in zip(targets, durations, strict=True)]


def _segment_distances(path: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Distance from ``point`` to each segment between consecutive path samples."""
    a, b = path[:-1], path[1:]
    t = np.clip(np.sum((point - a) * (b - a), axis=1) / np.sum((b - a) ** 2, axis=1), 0, 1)
    return np.linalg.norm(a + t[:, None] * (b - a) - point, axis=1)


@pytest.mark.slow  # 200 reaches: 3-7 s
def test_98_percent_of_200_seeded_reachable_cells_are_reached_from_home_within_1cm(reaches):
    targets, results = reaches
    final = np.array(
        [np.linalg.norm(r.hand[-1] - t) for t, r in zip(targets, results, strict=True)]
    )
    assert np.mean(final <= 0.01) >= 0.98
    assert all(r.hand.shape == (N_SAMPLES, 3) for r in results)


@pytest.mark.slow  # 200 reaches: 3-7 s
def test_no_joint_leaves_its_limits_or_exceeds_its_speed_limit(core, reaches):
    _targets, results = reaches
    for r in results:
        assert np.all(r.q >= core.lower - 1e-12) and np.all(r.q <= core.upper + 1e-12)
        assert np.all(r.qdot_max <= core.speed_limits + 1e-9)
        # The 30 Hz samples agree: no joint moves faster than its limit between them.
        assert np.all(np.abs(np.diff(r.q, axis=0)) * SAMPLE_RATE <= core.speed_limits + 1e-9)
    # The paper's step reference asks for the largest speeds: the limits hold there too.
    r = core.reach(np.array([0.65, 0.3, 0.9225]), reference_kind="step")
    assert r.qdot_max.max() == pytest.approx(core.speed_limits.max(), rel=0.05)  # saturated
    assert np.all(r.qdot_max <= core.speed_limits + 1e-9)


def test_the_trajectory_starts_at_the_start(core):
    start = core.hand_position(HOME) + np.array([0.03, -0.04, 0.02])
    r = core.reach(np.array([0.45, 0.1, 0.9225]), start=start)
    assert np.linalg.norm(r.hand[0] - start) <= 0.001
    r_home = core.reach(np.array([0.45, 0.1, 0.9225]))
    np.testing.assert_allclose(r_home.hand[0], core.hand_position(HOME), atol=1e-12)


def test_reaches_are_deterministic(core):
    a = core.reach(np.array([0.5, 0.3, 0.9225]), duration=0.8)
    b = core.reach(np.array([0.5, 0.3, 0.9225]), duration=0.8)
    np.testing.assert_array_equal(a.hand, b.hand)


def _progress_speed_peak(core, target, duration, kind):
    """Where the hand's speed along start -> target peaks, as a fraction of ``duration``."""
    r = core.reach(target, duration=duration, reference_kind=kind)
    axis = (target - r.hand[0]) / np.linalg.norm(target - r.hand[0])
    progress = np.diff(r.hand, axis=0) @ axis
    return (np.argmax(progress) + 0.5) / SAMPLE_RATE / duration, r


@pytest.mark.parametrize("duration", [0.6, 0.9, 1.2])
def test_the_default_reference_peaks_early_and_lifts_like_a_person(core, duration):
    # Reach-to-grasp speed peaks at about 35-45 % of the movement and
    # the hand lifts on the way. Default "human_like": MJ(tau^0.8) (39 %) plus a 6 cm lift.
    target = np.array([0.5, 0.25, 0.9225])
    peak_h, r = _progress_speed_peak(core, target, duration, "human_like")
    peak_mj, r_mj = _progress_speed_peak(core, target, duration, "min_jerk")
    assert 0.30 <= peak_h <= 0.45
    assert 0.45 <= peak_mj <= 0.58  # plain minimum jerk: symmetric, mid-movement
    assert peak_h < peak_mj - 0.05
    x0, d = r.hand[0], target - r.hand[0]
    fraction = np.clip((r.hand[:, :2] - x0[:2]) @ d[:2] / (d[:2] @ d[:2]), 0.0, 1.0)
    above_line = r.hand[:, 2] - (x0[2] + fraction * d[2])
    assert 0.05 <= above_line.max() <= 0.07  # the 6 cm lift, within 1 cm
    assert r_mj.hand[:, 2].max() <= max(x0[2], target[2]) + 0.005  # straight: no lift
    assert np.linalg.norm(r.hand[-1] - target) <= 0.01


def test_the_papers_step_is_fastest_at_the_start_and_the_ramps_start_at_rest(core):
    target = np.array([0.5, 0.25, 0.9225])
    for kind in ("human_like", "min_jerk"):
        speed = np.linalg.norm(
            np.diff(core.reach(target, reference_kind=kind).hand, axis=0), axis=1
        )
        assert speed[0] < 0.05 * speed.max()
    speed_step = np.linalg.norm(
        np.diff(core.reach(target, reference_kind="step").hand, axis=0), axis=1
    )
    assert np.argmax(speed_step) <= 1  # the fixed target: fastest at t = 0


def test_human_like_reference_velocity_is_its_derivative_and_reduces_to_minimum_jerk():
    t = np.linspace(0.0, 1.5, 3001)
    start, target = np.array([0.1, 0.2, 1.0]), np.array([0.5, -0.1, 0.9225])
    x, v = human_like(start, target, 0.9, t)
    np.testing.assert_allclose(v[1:-1], np.gradient(x, t, axis=0)[1:-1], atol=2e-3)
    np.testing.assert_allclose(x[t >= 0.9], np.tile(target, (np.sum(t >= 0.9), 1)), atol=1e-12)
    x1, v1 = human_like(start, target, 0.9, t, gamma=1.0, lift=0.0)
    xm, vm = minimum_jerk(start, target, 0.9, t)
    np.testing.assert_allclose(x1, xm, atol=1e-12)
    np.testing.assert_allclose(v1, vm, atol=1e-12)
    # The speed along the path (no lift in x, y) peaks at 39 % of the duration.
    s_speed = np.linalg.norm(v - v[:, 2:3] * [0, 0, 1], axis=1)
    assert 0.37 <= t[np.argmax(s_speed)] / 0.9 <= 0.41


@pytest.mark.parametrize("peak", [0.30, 0.42, 0.55])
def test_the_shaped_reference_peaks_lifts_bows_and_corrects_as_its_nuisances_say(peak):
    t = np.linspace(0.0, 1.5, 6001)
    start, target = np.array([0.1, 0.2, 1.0]), np.array([0.5, 0.2, 1.0])  # along +x
    x, v = shaped(start, target, 1.0, t, (peak, 0.0, 0.0, 0.0))
    assert t[np.argmax(np.linalg.norm(v, axis=1))] == pytest.approx(peak, abs=0.002)
    x, v = shaped(start, target, 1.0, t, (peak, 0.08, 0.03, 0.02))
    np.testing.assert_allclose(v[1:-1], np.gradient(x, t, axis=0)[1:-1], atol=3e-3)
    np.testing.assert_allclose(x[t >= 1.0], np.tile(target, (np.sum(t >= 1.0), 1)), atol=1e-12)
    assert (x[:, 2] - 1.0).max() == pytest.approx(0.08, abs=1e-3)  # the lift at mid-path
    assert (x[:, 1] - 0.2).max() == pytest.approx(0.03, abs=1e-3)  # the bow, to the left (+y)
    # The primary submovement aims 2 cm beyond the target; the corrective one, from
    # CORRECTION_ONSET on, brings the hand back to it.
    x0, _ = shaped(start, target, 1.0, t, (peak, 0.08, 0.03, 0.0))
    k = np.searchsorted(t, CORRECTION_ONSET)
    assert x[k, 0] - x0[k, 0] == pytest.approx(0.02 * (x0[k, 0] - 0.1) / 0.4, abs=1e-9)
    assert x[:, 0].max() > 0.5


def test_the_time_warp_places_the_speed_peak_and_fitts_durations_grow_with_distance():
    assert gamma_for_peak(0.5) == pytest.approx(1.0, abs=0.01)
    assert gamma_for_peak(0.3) < gamma_for_peak(0.39) < 1.0 < gamma_for_peak(0.55)
    d = fitts_duration([0.05, 0.1, 0.2, 0.4, 0.8])
    assert np.all(np.diff(d) > 0) and d[0] == pytest.approx(0.4)
    assert fitts_duration(0.3, z=10.0) == 2.0  # clipped to 0.4-2 s


@pytest.mark.parametrize("target", [(0.5, 0.2, 0.9225), (0.45, -0.1, 0.9225), (0.35, 0.45, 0.9225)])
def test_repulsion_moves_the_path_3cm_from_an_obstacle_on_the_straight_line(core, target):
    target = np.asarray(target)
    x0 = core.hand_position(HOME)
    obstacle = x0 + 0.5 * (target - x0)
    # The plain minimum-jerk ramp runs on the straight line (the default lifts 6 cm over it).
    free = core.reach(target, reference_kind="min_jerk").hand
    assert _segment_distances(free, obstacle).min() < 0.01  # without it the hand runs through
    r = core.reach(target, reference_kind="min_jerk", obstacles=[obstacle])
    assert _segment_distances(r.hand, obstacle).min() >= 0.03
    # It never diverges: the hand stays near the task and still ends within 1 cm of the target.
    assert np.all(np.linalg.norm(r.hand - target, axis=1) <= np.linalg.norm(x0 - target) + 0.1)
    assert np.linalg.norm(r.hand[-1] - target) <= 0.01


def test_repulsion_acts_only_within_the_influence_distance_and_grows_towards_the_obstacle():
    o = np.zeros((1, 3))
    rho0 = GeneratorParams().influence_distance
    far = repulsion(np.array([rho0 + 1e-3, 0, 0]), o, 8.5, rho0)
    edge = repulsion(np.array([rho0 - 1e-6, 0, 0]), o, 8.5, rho0)
    near = repulsion(np.array([0.05, 0, 0]), o, 8.5, rho0)
    nearer = repulsion(np.array([0.02, 0, 0]), o, 8.5, rho0)
    assert np.all(far == 0.0) and np.linalg.norm(edge) < 1e-3  # continuous at rho_0
    assert near[0] > 0 and nearer[0] > near[0]  # pushes away, harder when closer
    assert repulsion(np.array([0.5, 0, 0]), np.zeros((0, 3)), 8.5, rho0).tolist() == [0, 0, 0]


@pytest.mark.parametrize("target", [(0.5, 0.2, 0.9225), (0.45, -0.1, 0.9225), (0.6, 0.4, 0.9225)])
def test_the_nullspace_term_keeps_the_posture_nearer_theta_sec(core, target):
    target = np.asarray(target)
    with_null = core.reach(target)
    without = core.reach(target, k_null=0.0)
    d_with = np.linalg.norm(with_null.q - core.theta_sec, axis=1)
    d_without = np.linalg.norm(without.q - core.theta_sec, axis=1)
    assert d_with[-1] < d_without[-1] - 0.01
    assert d_with.mean() < d_without.mean()
    assert np.linalg.norm(with_null.hand[-1] - target) <= 0.01  # the task itself is kept


@pytest.mark.parametrize("duration", [0.6, 0.8, 1.1])
def test_with_feed_forward_the_arm_tracks_a_minimum_jerk_reference_within_1cm(core, duration):
    p = core.params
    t = np.arange((N_SAMPLES - 1) * p.substeps + 1) * p.time_step
    x0 = core.hand_position(HOME)
    x_des, v_ff = minimum_jerk(x0, np.array([0.55, 0.3, 0.9225]), duration, t)
    # A person's reach lifts the hand on the way: add a 6 cm bump (with its velocity).
    tau = np.clip(t / duration, 0, 1)
    x_des[:, 2] += 0.06 * np.sin(np.pi * tau) ** 2
    v_ff[:, 2] += 0.06 * np.pi / duration * np.sin(2 * np.pi * tau) * (t < duration)
    tracked = core.reach(x_des=x_des, v_ff=v_ff)
    assert np.linalg.norm(tracked.hand - x_des[:: p.substeps], axis=1).max() <= 0.01
    lagging = core.reach(x_des=x_des)  # the PID alone lags the moving reference
    assert np.linalg.norm(lagging.hand - x_des[:: p.substeps], axis=1).max() > 0.03


def _numpy_step(core, q, x_des, v_ff, integral, e_prev, obstacles=None, k_null=None):
    """Eqs. 1-3 with the limits, written with numpy (the compiled step must agree)."""
    p = core.params
    x, J = core.hand_jacobian(q)
    e = x_des - x
    e_prev = e if e_prev is None else e_prev
    integral = integral + e * p.time_step
    x_dot = v_ff + p.kp * e + p.ki * integral + p.kd * (e - e_prev) / p.time_step
    if obstacles is not None:
        x_dot = x_dot + repulsion(x, obstacles, p.krep, p.influence_distance)
    d = (p.k_null if k_null is None else k_null) * (core.theta_sec - q)
    inv_w = 1.0 / np.asarray(p.joint_weights)

    def resolve(x_dot, d, inv_w):
        Jw = J * inv_w
        return d + Jw.T @ np.linalg.solve(Jw @ J.T + p.damping**2 * np.eye(3), x_dot - J @ d)

    lo = np.maximum((core.lower - q) / p.time_step, -core.speed_limits)
    hi = np.minimum((core.upper - q) / p.time_step, core.speed_limits)
    qdot = resolve(x_dot, d, inv_w)
    bounded = np.clip(qdot, lo, hi)
    held = bounded != qdot
    while held.any():
        q_held = np.where(held, bounded, 0.0)
        qdot = q_held + resolve(x_dot - J @ q_held, np.where(held, 0, d), np.where(held, 0, inv_w))
        bounded = np.clip(qdot, lo, hi)
        out = bounded != qdot
        if not out.any():
            break
        held |= out
    return q + bounded * p.time_step, bounded, integral, e, x


def test_the_compiled_step_agrees_with_the_equations_written_in_numpy(core):
    rng = np.random.default_rng(3)
    held = 0
    for k in range(300):
        q = rng.uniform(core.lower, core.upper)
        x = core.hand_position(q)
        args = (q, x + rng.normal(0, 0.1, 3), rng.normal(0, 0.3, 3), rng.normal(0, 0.01, 3))
        e_prev = None if k % 5 == 0 else rng.normal(0, 0.02, 3)
        obstacles = x + rng.normal(0, 0.08, (3, 3)) if k % 2 else None
        k_null = 0.0 if k % 7 == 0 else None
        got = core.step(*args, e_prev, obstacles, k_null)
        want = _numpy_step(core, *args, e_prev, obstacles, k_null)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-9)
        held += np.any(np.abs(got[1]) >= core.speed_limits - 1e-12)
    assert 30 < held < 290  # both the free and the speed-limited branches were compared


def test_step_writes_into_out_and_rejects_bad_sizes(core):
    x = core.hand_position(HOME)
    out = np.full(2 * len(HOME) + 6, np.nan)
    q_next, qdot, integral, e, _ = core.step(
        HOME, x + 0.01, np.zeros(3), np.zeros(3), None, out=out
    )
    assert np.shares_memory(q_next, out) and np.all(np.isfinite(out))
    np.testing.assert_array_equal(out, np.concatenate([q_next, qdot, integral, e]))
    with pytest.raises(ValueError, match="x_des"):
        core.step(HOME, x[:2], np.zeros(3), np.zeros(3), None)
    with pytest.raises(ValueError, match="out"):
        core.step(HOME, x, np.zeros(3), np.zeros(3), None, out=np.empty(5))
    with pytest.raises(ValueError, match="theta_sec"):
        HumanArmCore(theta_sec=np.zeros(4))


def test_the_system_steps_in_the_base_frame_with_the_masked_obstacles():
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.systems.analysis import Simulator

    from systems.human_arm_generator import HumanArmGenerator

    X = RigidTransform(RollPitchYaw(0.0, 0.0, 2.5), [1.2, -0.4, 0.1])
    system = HumanArmGenerator(max_obstacles=3, X_W_base=X)
    core = system.core
    hand_B = core.hand_position(HOME)
    x_des_B, v_B = hand_B + [0.04, 0.03, 0.02], np.array([0.2, -0.1, 0.05])
    near_B, masked_B = hand_B + [0.0, 0.08, 0.0], hand_B + [0.03, 0.0, 0.0]
    context = system.CreateDefaultContext()
    system.GetInputPort("arm_state").FixValue(context, np.concatenate([HOME, np.zeros(9)]))
    system.GetInputPort("hand_reference").FixValue(context, X.multiply(x_des_B))
    system.GetInputPort("hand_reference_velocity").FixValue(context, X.rotation().multiply(v_B))
    points_W = [X.multiply(p) for p in (masked_B, near_B, hand_B + [1.0, 0.0, 0.0])]
    system.GetInputPort("obstacle_points").FixValue(context, np.concatenate(points_W))
    system.GetInputPort("obstacle_mask").FixValue(context, [0.0, 1.0, 1.0])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.5 * core.params.time_step)  # the update at t = 0 only
    q_next, qdot, integral, e, _ = core.step(
        HOME, x_des_B, v_B, np.zeros(3), None, [near_B, hand_B + [1.0, 0.0, 0.0]]
    )
    state = context.get_discrete_state(0).get_value()
    np.testing.assert_allclose(state[:24], np.concatenate([q_next, qdot, integral, e]), atol=1e-12)
    assert state[24] == 1.0
    # The masked row was not used: with it the step would differ.
    with_masked = core.step(HOME, x_des_B, v_B, np.zeros(3), None, [masked_B, near_B])[1]
    assert np.abs(with_masked - qdot).max() > 1e-3


def test_with_an_offset_the_first_update_comes_just_before_the_plants_step():
    """The diagram's setting (offset = period - 1 us): nothing moves before the offset, and the
    state after it is exactly the core's first step; the desired state a plant step at one period
    reads is that new command, not the initial posture."""
    from pydrake.systems.analysis import Simulator

    from systems.human_arm_generator import HumanArmGenerator

    period = GeneratorParams().time_step
    system = HumanArmGenerator(offset=period - 1e-6)
    core = system.core
    target = core.hand_position(HOME) + [0.05, 0.0, 0.0]
    context = system.CreateDefaultContext()
    system.GetInputPort("arm_state").FixValue(context, np.concatenate([HOME, np.zeros(9)]))
    system.GetInputPort("hand_reference").FixValue(context, target)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(period - 2e-6)
    desired = system.GetOutputPort("desired_state").Eval(context)
    np.testing.assert_array_equal(desired[:9], HOME)  # still the initial command
    simulator.AdvanceTo(period)
    q_next = core.step(HOME, target, np.zeros(3), np.zeros(3), None, [])[0]
    desired = system.GetOutputPort("desired_state").Eval(context)
    np.testing.assert_allclose(desired[:9], q_next, atol=1e-12)
    assert np.abs(q_next - HOME).max() > 1e-4
