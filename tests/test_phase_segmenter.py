"""The phase segmenter: boundaries of synthetic pick-and-place tracks, and the LeafSystem."""

import types

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from diagrams.layout import box_release_point
from systems.human_reach import draw_reach
from systems.packing_task import GRASP, IDLE, REACH, RELEASE, RETREAT, TRANSPORT
from systems.perception import observe_hand
from systems.phase_segmenter import PhaseSegmenter, PhaseSegmenterCore
from systems.rates import OBSERVATION_RATE

RATE = OBSERVATION_RATE
# The default scene (scenarios/default.yaml), world frame, table top at z = 0.
HOME = np.array([-0.47, 0.26, 0.06])  # the hand at the home posture
SCENE = types.SimpleNamespace(box_xy=(-0.05, 0.48), box_inner_size=(0.26, 0.26, 0.10))
RELEASE_POINT = box_release_point(SCENE)
GRASP_Z = 0.0225  # the cube centre (4.5 cm cubes)


def core():
    return PhaseSegmenterCore(HOME, RELEASE_POINT, GRASP_Z)


def pick_and_place_track(seed, cycles=3):
    """(true hand (T, 3) at 30 Hz, true transitions [(time, phase)]) of seeded cycles."""
    rng = np.random.default_rng(seed)
    t_now, pieces, truth = 0.0, [], []

    def dwell(point, duration, phase):
        nonlocal t_now
        pieces.append((t_now, duration, lambda t: np.broadcast_to(point, (len(t), 3))))
        if phase is not None:
            truth.append((t_now, phase))
        t_now += duration

    def move(reach, phase):
        nonlocal t_now
        pieces.append((t_now, reach.duration, lambda t: reach.reference(t)[0]))
        truth.append((t_now, phase))
        t_now += reach.duration
        return reach.endpoint

    hand = HOME.copy()
    dwell(hand, rng.uniform(0.6, 1.2), None)
    for _ in range(cycles):
        cube = np.array([rng.uniform(-0.33, 0.0), rng.uniform(-0.2, 0.3), GRASP_Z])
        hand = move(draw_reach(rng, hand, cube), REACH)
        dwell(hand, rng.uniform(0.3, 0.6), GRASP)
        hand = move(draw_reach(rng, hand, RELEASE_POINT), TRANSPORT)
        dwell(hand, rng.uniform(0.3, 0.6), RELEASE)
        hand = move(draw_reach(rng, hand, HOME), RETREAT)
        dwell(hand, rng.uniform(0.6, 1.2), IDLE)
    t = np.arange(int(t_now * RATE)) / RATE
    x = np.empty((len(t), 3))
    for start, duration, f in pieces:
        m = (t >= start) & (t < start + duration)
        x[m] = f(t[m] - start)
    return x, truth


def transitions(phases, starts):
    """[(start, phase)] at every change of the segmenter's phase."""
    change = np.flatnonzero(np.diff(phases) != 0) + 1
    return [(starts[i], phases[i]) for i in change]


def boundary_errors(seeds):
    """Per true transition, |estimated - true| start (inf when missed); count of extras."""
    errors, extras = [], 0
    for seed in seeds:
        x, truth = pick_and_place_track(seed)
        obs = observe_hand(np.random.default_rng([seed, 1]), x)
        est = transitions(*core().run(obs))
        extras += max(0, len(est) - len(truth))
        for t, phase in truth:
            near = [abs(s - t) for s, ph in est if ph == phase]
            errors.append(min(near, default=np.inf))
    return np.array(errors), extras


def test_boundaries_within_0_2_s_on_95_percent_of_transitions():
    errors, extras = boundary_errors(range(20))  # 20 runs x 3 cycles x 6 transitions
    assert len(errors) == 360
    within = np.mean(errors <= 0.2)
    assert within >= 0.95, (within, np.sort(errors)[-10:])
    assert extras <= 0.05 * len(errors)


def test_noise_free_sequence_is_the_task_order():
    x, truth = pick_and_place_track(7)
    phases, starts = core().run(x)
    assert [ph for _, ph in transitions(phases, starts)] == [ph for _, ph in truth]


def test_a_hand_resting_at_home_stays_idle():
    rng = np.random.default_rng(2)
    obs = observe_hand(rng, np.tile(HOME, (300, 1)))
    phases, _ = core().run(obs)
    assert np.all(phases == IDLE)


def test_a_grasp_given_up_comes_home_and_ends_idle():
    rng = np.random.default_rng(3)
    cube = np.array([-0.2, 0.0, GRASP_Z])
    up = draw_reach(rng, HOME, cube)
    back = draw_reach(rng, up.endpoint, HOME)
    t = np.arange(0, 1.5, 1 / RATE)
    x = np.concatenate([np.tile(HOME, (15, 1)), up.reference(t)[0], back.reference(t)[0]])
    phases, starts = core().run(x)
    # Leaving a grasp reads as its transport; coming to rest at home, not the box, ends it.
    assert [ph for _, ph in transitions(phases, starts)] == [REACH, GRASP, TRANSPORT, IDLE]


def _diagram(x):
    builder = DiagramBuilder()
    t = np.arange(len(x)) / RATE
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t, x.T)))
    seg = builder.AddSystem(PhaseSegmenter(core()))
    builder.Connect(source.get_output_port(), seg.GetInputPort("hand_position"))
    return builder.Build(), seg


def _simulate(diagram, seg, context, t_end):
    sim = Simulator(diagram, context)
    sim.Initialize()
    phases = []
    for k in range(1, int(t_end * RATE)):
        sim.AdvanceTo(k / RATE + 1e-3)
        sc = seg.GetMyContextFromRoot(context)
        phases.append(seg.GetOutputPort("phase").Eval(sc)[0])
    start = seg.GetOutputPort("phase_start").Eval(sc)[0]
    return np.array(phases), start


def test_leaf_system_matches_the_core_with_two_contexts_and_re_initialisation():
    x, _ = pick_and_place_track(4, cycles=1)
    x = x[: int(4.0 * RATE)]
    phases_core, starts_core = core().run(x)
    diagram, seg = _diagram(x)
    a, b = diagram.CreateDefaultContext(), diagram.CreateDefaultContext()
    pa, sa = _simulate(diagram, seg, a, 4.0)
    # a second Context sees its own state; the first re-initialised from defaults repeats itself
    pb, sb = _simulate(diagram, seg, b, 4.0)
    a.SetTime(0.0)
    diagram.SetDefaultContext(a)
    pa2, sa2 = _simulate(diagram, seg, a, 4.0)
    assert set(phases_core) >= {IDLE, REACH, GRASP, TRANSPORT}
    np.testing.assert_array_equal(pa, phases_core[1 : len(pa) + 1])  # frames 0..k at k / 30 s
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(pa, pa2)
    assert sa == pytest.approx(starts_core[len(pa)]) and sa == sb == sa2
    assert RELEASE in phases_core or TRANSPORT in phases_core
