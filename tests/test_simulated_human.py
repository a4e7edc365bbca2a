"""The simulated person: choice, gaze and commitment, waiting at the box, re-targeting, and a
whole solo run on a 6-cube scene (tracking, phase segmentation, every cube packed)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams import adapters, human_side
from diagrams.collaboration import MakeCollaborationDiagram
from diagrams.scenario import load_scenario
from systems import packing_task as task
from systems.gaze_behaviour import GazeBehaviour
from systems.phase_segmenter import transition_errors
from systems.rates import OBSERVATION_RATE
from systems.simulated_human import (
    M_FIXATE,
    M_GRASP,
    M_IDLE,
    M_REACH,
    M_RELEASE,
    M_RETREAT,
    M_TRANSPORT,
    HumanBehaviour,
    SimulatedHuman,
    SimulatedHumanCore,
    mode_name,
)

HOME = np.array([-0.47, 0.26, 0.06])
BOX = task.BoxRegion((-0.05, 0.48), 0.0, (0.26, 0.26), 0.008, 0.108)
CUBES = np.array([[-0.30, 0.20, 0.0225], [-0.20, 0.00, 0.0225], [-0.05, -0.15, 0.0225]])
FAR_TOOL = np.array([0.12, -0.13, 0.42])


def robot(phase=task.IDLE, cube=-1, held=-1):
    return np.array([phase, cube, 0.0, 1.0 if phase == task.IDLE else 0.0, held, 0.0])


def core(seed=0, **kw):
    return SimulatedHumanCore(HOME, BOX, 0.045, len(CUBES), seed, HumanBehaviour(**kw))


def run_core(c, x, t0, t1, status=None, cubes=CUBES, attached=-1, tool=FAR_TOOL, dt=0.01):
    status = robot() if status is None else status
    for t in np.arange(t0, t1, dt):
        x = c.step(x, float(t), status, cubes, attached, tool)
    return x


def test_committed_cube_is_the_gazed_cube_and_the_reach_aims_at_it():
    c = core(gaze=GazeBehaviour.ideal())  # the target fixation only
    x = c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL)
    assert mode_name(x) == "fixate"
    cube = c.committed_cube(x)
    assert 0 <= cube < len(CUBES)
    fixation = x[7:10]  # the fixation point: the committed cube
    np.testing.assert_allclose(fixation, CUBES[cube])
    lead = x[13]
    assert 0.4 <= lead <= 0.7  # gaze leads the hand by the drawn time
    x = run_core(c, x, 0.01, lead - 0.02)
    assert c.mode(x) == M_FIXATE  # the hand has not moved yet
    np.testing.assert_allclose(c.reference(x, lead - 0.02)[0], HOME, atol=1e-9)
    x = run_core(c, x, lead - 0.01, lead + 0.02)
    assert c.mode(x) == M_REACH
    reach, _ = c.reach_of(x)
    np.testing.assert_allclose(reach.aim, CUBES[cube])
    assert c.committed_cube(x) == cube and c.status(x)[task.STATUS_PHASE] == task.REACH


def test_realistic_gaze_glances_at_other_cubes_before_the_target_then_the_hand_follows():
    glancing = GazeBehaviour(decision_rate=1.0, no_fixation_rate=0.0, robot_glance_rate=0.0)
    leads, first_points = [], []
    for seed in range(12):
        c = core(seed, gaze=glancing)
        x = c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL)
        cube, lead = c.committed_cube(x), x[13]
        first_points.append(x[7:10].copy())
        assert not np.allclose(x[7:10], CUBES[cube])  # a decision glance at another cube first
        seen = []
        t = 0.0
        while c.mode(x) != M_REACH:
            t += 0.01
            x = c.step(x, t, robot(), CUBES, -1, FAR_TOOL)
            seen.append(x[7:10].copy())
        assert t == pytest.approx(lead, abs=0.011)  # the hand starts when the schedule says
        np.testing.assert_allclose(seen[-1], CUBES[cube])  # on the target as the hand moves
        leads.append(lead)
    # One to three glances of 0.15-0.35 s, then the target 0.4-0.7 s before the onset.
    assert 0.55 <= min(leads) and max(leads) <= 0.7 + 3 * 0.35 + 1e-9
    assert all(any(np.allclose(p, q) for q in CUBES) for p in first_points)


def _through_the_retreat(c, cube=0, dt=0.01):
    """From holding ``cube`` through transport, release and retreat to the next reach: the
    retreat's end time, the time gaze left for the next cube (None: at the retreat's end), and
    the next reach's start time."""
    x, t = _holding(c, cube)
    cubes = CUBES.copy()
    retreat_end = left_at = None
    while True:
        t += dt
        mode = c.mode(x)
        attached = cube if mode in (M_GRASP, M_TRANSPORT) else -1
        if mode == M_RELEASE:
            cubes[cube] = [*BOX.center[:2], 0.03]  # the cube lies in the box
        before = x[7:10].copy()
        x = c.step(x, t, robot(), cubes, attached, FAR_TOOL)
        if mode == M_RETREAT and left_at is None and not np.allclose(x[7:10], before):
            if any(np.allclose(x[7:10], q) for q in CUBES[1:]):
                left_at = t
        if mode == M_RETREAT and c.mode(x) != M_RETREAT:
            retreat_end = t
        if c.mode(x) == M_REACH:
            return x, retreat_end, left_at, t
        assert t < 10.0


def test_gaze_leaves_for_the_next_cube_before_the_retreat_ends_and_the_reach_follows_it():
    glancing = GazeBehaviour(decision_rate=1.0, no_fixation_rate=0.0, look_ahead_rate=0.0)
    for seed in range(6):
        c = core(seed, gaze=glancing, next_lead=0.6)
        x, end, left, start = _through_the_retreat(c)
        assert left == pytest.approx(end - 0.6, abs=0.011)  # 0.6 s before the retreat ends
        # the hand leaves once the look's lead (glances and target) has passed since then
        assert start == pytest.approx(max(end + 0.01, left + x[13]), abs=0.011)
        assert c.committed_cube(x) in (1, 2)
    # with no lead the person chooses at home: the whole look is a still pause
    c = core(0, gaze=glancing, next_lead=0.0)
    x, end, left, start = _through_the_retreat(c)
    assert left is None and start == pytest.approx(end + 0.01 + x[13], abs=0.021)


def test_choices_are_seeded_and_prefer_near_cubes():
    picks = [c.committed_cube(c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL))
             for c in (core(seed) for seed in range(40))]  # fmt: skip
    assert picks == [
        c.committed_cube(c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL))
        for c in (core(seed) for seed in range(40))
    ]
    counts = np.bincount(picks, minlength=3)
    # Distances from home: 0.09, 0.37, 0.57 m; weights exp(-d / 0.1).
    assert counts[0] > counts[1] >= counts[2]


@pytest.mark.parametrize(
    "status, tool, excluded",
    [
        (robot(task.REACH, cube=0), FAR_TOOL, 0),  # the robot approaches cube 0
        (robot(task.TRANSPORT, held=0), FAR_TOOL, 0),  # the robot holds cube 0
        (robot(), CUBES[0] + [0.0, 0.0, 0.15], 0),  # its tool 15 cm above cube 0
    ],
)
def test_never_commits_to_a_cube_the_robot_holds_approaches_or_is_near(status, tool, excluded):
    for seed in range(20):
        c = core(seed)
        x = c.step(c.initial_state(), 0.0, status, CUBES, -1, tool)
        assert c.committed_cube(x) not in (excluded, -1)


def test_waits_when_nothing_may_be_taken():
    cubes = CUBES[:1]
    c = SimulatedHumanCore(HOME, BOX, 0.045, 1, 0)
    x = run_core(c, c.initial_state(), 0.0, 1.0, robot(task.REACH, cube=0), cubes)
    assert c.mode(x) == M_IDLE and c.status(x)[task.STATUS_DONE] == 1.0


def _holding(c, cube=0):
    """A state in the grasp phase, the hand on ``cube`` (the attachment holds it)."""
    x = c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL)
    x[3] = cube  # _CUBE
    t = 0.0
    while c.mode(x) != M_GRASP:  # fixate, reach, reach's end
        t += 0.01
        x = c.step(x, t, robot(), CUBES, -1, FAR_TOOL)
        assert t < 3.0
    return x, t


def test_waits_holding_its_cube_while_the_robot_occupies_the_box():
    c = core()
    x, t = _holding(c)
    cube = int(x[3])
    busy = robot(task.RELEASE, cube=1, held=1)
    x = run_core(c, x, t, t + 0.9, busy, attached=cube)
    assert c.mode(x) == M_GRASP and c.status(x)[task.STATUS_WAITING] == 1.0
    # The robot's tool inside the box zone (retreating) still blocks it.
    in_box = np.array([-0.05, 0.48, 0.15])
    x = run_core(c, x, t + 0.9, t + 1.5, robot(task.RETREAT), attached=cube, tool=in_box)
    assert c.mode(x) == M_GRASP
    x = run_core(c, x, t + 1.5, t + 1.52, robot(), attached=cube)
    assert c.mode(x) == M_TRANSPORT and c.status(x)[task.STATUS_WAITING] == 0.0
    # It lets go low over a free slot of the box, clear of the rim on the way.
    reach, _ = c.reach_of(x)
    assert BOX.contains(reach.aim[None])[0] and reach.aim[2] < 0.06
    path, _ = reach.path(np.linspace(0, 1, 401))
    extent = np.abs(BOX.to_box_frame(path[:, :2])).max(axis=1)
    # The held cube's footprint overlaps a wall: its bottom is above the rim.
    over_wall = (extent < 0.13 + 0.008 + 0.0225) & (extent > 0.13 - 0.0225)
    assert over_wall.any() and np.all(path[over_wall, 2] - 0.0225 > BOX.rim_z)


def test_retargets_when_the_robot_takes_its_cube():
    c = core()
    x = c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL)
    first = c.committed_cube(x)
    x = run_core(c, x, 0.01, 0.9)  # into the reach
    assert c.mode(x) == M_REACH
    p_before, _ = c.reference(x, 0.9)
    x = c.step(x, 0.9, robot(task.REACH, cube=first), CUBES, -1, FAR_TOOL)
    assert x[11] == 1  # _RETARGETS
    second = c.committed_cube(x)
    assert second not in (first, -1) and c.mode(x) == M_REACH
    reach, t0 = c.reach_of(x)
    np.testing.assert_allclose(reach.start, p_before, atol=1e-9)
    np.testing.assert_allclose(reach.aim, CUBES[second])
    assert t0 == pytest.approx(0.9)


def _reach_start(c, x):
    """Steps ``x`` (just committed at t = 0) into its reach; returns (x, the reach's start)."""
    t = 0.01
    while c.mode(x) != M_REACH:
        x = c.step(x, t, robot(), CUBES, -1, FAR_TOOL)
        t = round(t + 0.01, 9)
    return x, t - 0.01


def test_mind_change_mid_reach_moves_gaze_and_hand_to_another_cube_and_is_counted():
    c = core(gaze=GazeBehaviour.ideal(), mind_change_rate=1.0, mind_change_fraction=(0.5, 0.5))
    x = c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL)
    first = c.committed_cube(x)
    x, t_start = _reach_start(c, x)
    duration = c.reach_of(x)[0].duration
    t_change = c.mind_change_time(x)
    assert t_change == pytest.approx(t_start + 0.5 * duration)  # half-way, as the range says
    t = t_start + 0.01
    while t < t_change - 1e-9:
        x = c.step(x, t, robot(), CUBES, -1, FAR_TOOL)
        t = round(t + 0.01, 9)
    assert c.committed_cube(x) == first and c.mind_changes(x) == 0
    p_before, _ = c.reference(x, t)
    fixations = x[6]
    x = c.step(x, t, robot(), CUBES, -1, FAR_TOOL)
    second = c.committed_cube(x)
    assert second not in (first, -1) and c.mode(x) == M_REACH
    assert c.mind_changes(x) == 1 and c.retargets(x) == 0  # not a conflict re-target
    np.testing.assert_allclose(x[7:10], CUBES[second])  # the gaze is on the new cube at once
    assert x[6] == fixations + 1
    reach, t0 = c.reach_of(x)
    np.testing.assert_allclose(reach.start, p_before, atol=1e-9)  # from where the hand is
    np.testing.assert_allclose(reach.aim, CUBES[second])
    assert t0 == pytest.approx(t) and c.mind_change_time(x) == -1.0
    # The new reach ends in a grasp of the new cube; no second change in the same reach.
    x = run_core(c, x, t + 0.01, t + reach.duration + 0.05)
    assert c.mode(x) == M_GRASP and x[4] == second and c.mind_changes(x) == 1


def test_mind_change_rate_is_the_share_of_reaches_and_zero_draws_nothing():
    changed = 0
    for seed in range(40):
        c = core(seed, gaze=GazeBehaviour.ideal(), mind_change_rate=0.3)
        x = c.step(c.initial_state(), 0.0, robot(), CUBES, -1, FAR_TOOL)
        x, t_start = _reach_start(c, x)
        t_change = c.mind_change_time(x)
        if t_change >= 0:
            changed += 1
            duration = c.reach_of(x)[0].duration
            assert 0.2 * duration - 1e-9 <= t_change - t_start <= 0.8 * duration + 1e-9
    # 40 reaches at 30 %: 12 expected; the binomial's 99.9 % range is 4-22.
    assert 4 <= changed <= 22
    # Rate 0: the same run as a person without the field, draw for draw.
    a, b = core(5), core(5, mind_change_rate=0.0)
    xa = run_core(a, a.initial_state(), 0.0, 4.0)
    xb = run_core(b, b.initial_state(), 0.0, 4.0)
    np.testing.assert_array_equal(xa, xb)
    assert a.mind_change_time(xa) == -1.0 and a.mind_changes(xa) == 0


def test_no_mind_change_without_another_cube_to_take():
    one = CUBES[:1]
    c = SimulatedHumanCore(
        HOME, BOX, 0.045, 1, 0, HumanBehaviour(gaze=GazeBehaviour.ideal(), mind_change_rate=1.0)
    )
    x = c.step(c.initial_state(), 0.0, robot(), one, -1, FAR_TOOL)
    x = run_core(c, x, 0.01, 3.0, cubes=one)
    assert c.mind_changes(x) == 0 and c.mode(x) == M_GRASP and x[4] == 0


def test_leaf_system_reports_mind_changes_and_retargets():
    c = core(gaze=GazeBehaviour.ideal(), mind_change_rate=1.0, mind_change_fraction=(0.3, 0.3))
    human = SimulatedHuman(c)
    ctx = human.CreateDefaultContext()
    human.GetInputPort("robot_status").FixValue(ctx, robot())
    human.GetInputPort("cube_poses").FixValue(ctx, np.hstack([CUBES, np.zeros((3, 1))]).ravel())
    human.GetInputPort("human_attached").FixValue(ctx, [-1.0])
    human.GetInputPort("robot_tool_position").FixValue(ctx, FAR_TOOL)
    sim = Simulator(human, ctx)
    sim.Initialize()
    assert human.GetOutputPort("mind_changes").Eval(ctx)[0] == 0
    sim.AdvanceTo(1.5)  # the ideal gaze leads by at most 0.7 s; the change 30 % into the reach
    assert human.GetOutputPort("mind_changes").Eval(ctx)[0] == 1
    assert human.counts(ctx) == (0, 1)


def test_given_up_cubes_are_tried_again_only_when_nothing_else_is_left_and_the_robot_idles():
    c = core()
    x = c.initial_state()
    x[c._sched - c.n : c._sched] = [1.0, 0.0, 0.0]  # cube 0 given up
    assert list(c.available(x, robot(), CUBES, FAR_TOOL)) == [False, True, True]
    in_box = CUBES.copy()
    in_box[1:] = [[-0.05, 0.48, 0.03], [-0.02, 0.45, 0.03]]  # cubes 1 and 2 in the box
    # Only the given-up cube is left: tried again while the robot idles holding nothing ...
    assert list(c.available(x, robot(), in_box, FAR_TOOL)) == [True, False, False]
    # ... not while it moves or holds a cube.
    assert not c.available(x, robot(task.REACH, cube=1), in_box, FAR_TOOL).any()
    assert not c.available(x, robot(task.IDLE, held=1), in_box, FAR_TOOL).any()


def test_leaf_system_two_contexts_and_reinitialisation():
    c = core()
    builder = DiagramBuilder()
    human = builder.AddSystem(SimulatedHuman(c))
    for name in ("robot_status", "cube_poses", "human_attached", "robot_tool_position"):
        builder.ExportInput(human.GetInputPort(name), name)
    diagram = builder.Build()
    poses = np.hstack([CUBES, np.zeros((3, 1))]).ravel()

    def run(t):
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        diagram.GetInputPort("robot_status").FixValue(ctx, robot())
        diagram.GetInputPort("cube_poses").FixValue(ctx, poses)
        diagram.GetInputPort("human_attached").FixValue(ctx, [-1.0])
        diagram.GetInputPort("robot_tool_position").FixValue(ctx, FAR_TOOL)
        sim.Initialize()
        sim.AdvanceTo(t)
        sub = human.GetMyContextFromRoot(ctx)
        return sim, sub, human.GetOutputPort("hand_reference").Eval(sub).copy()

    sim_a, ctx_a, ref_a = run(1.0)
    _, ctx_b, ref_b = run(1.0)
    np.testing.assert_allclose(ref_a, ref_b)
    assert np.linalg.norm(ref_a - HOME) > 0.01  # it has started reaching
    sim_a.get_mutable_context().SetTime(0.0)
    sim_a.Initialize()
    np.testing.assert_allclose(human.GetOutputPort("hand_reference").Eval(ctx_a), HOME, atol=1e-9)


# ---------------------------------------------------------------- closed loop on the plant


def _solo_run(seed):
    """A solo_human run of the 6-cube scene sampled at 30 Hz."""
    scenario = load_scenario("scenarios/test_solo_human_6.yaml", [f"seed={seed}"])
    built = MakeCollaborationDiagram(scenario)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    human, plant = built.human.human, built.plant
    h_ctx, p_ctx = human.GetMyContextFromRoot(ctx), plant.GetMyContextFromRoot(ctx)
    hand = plant.GetFrameByName("hand", built.scene.human)
    logger = built.logger
    l_ctx = logger.GetMyContextFromRoot(ctx)
    mocap = built.perception.hand_position
    mocap_ctx = mocap.get_system().GetMyContextFromRoot(ctx)
    errors, modes, frames = [], [], []
    k = 0
    while not logger.finished(l_ctx) and ctx.get_time() < scenario.duration:
        k += 1
        sim.AdvanceTo(k / OBSERVATION_RATE)
        ref = human.GetOutputPort("hand_reference").Eval(h_ctx)
        errors.append(np.linalg.norm(ref - hand.CalcPoseInWorld(p_ctx).translation()))
        modes.append(mode_name(h_ctx.get_discrete_state(0).get_value()))
        frames.append(mocap.Eval(mocap_ctx).copy())
    log = logger.read(l_ctx)
    segmenter = human_side.segmenter_for(scenario)
    phases, starts = segmenter.run(np.array(frames))
    estimate = [[p, s, 0.0] for p, s in zip(phases, starts, strict=True)]
    return log, np.array(errors), np.array(modes), estimate


@pytest.fixture(scope="module")
def solo_runs():
    return [_solo_run(seed) for seed in (0, 1)]


@pytest.mark.slow
def test_solo_human_packs_every_cube_and_tracks_its_reference(solo_runs):
    for log, errors, modes, _ in solo_runs:
        assert log.finished and log.cubes_in_box == 6
        cycles = [row for row in log.phases["human"] if row[0] == "transport"]
        assert len(cycles) == 6  # one transport per cube: none fell out of the box
        assert errors[modes == "reach"].max() < 0.01  # within 1 cm while reaching
        # Carrying (the steep rim-clearing moves, the cube's weight on the hand) lags more.
        assert np.quantile(errors, 0.95) < 0.01 and errors.max() < 0.03


@pytest.mark.slow
def test_segmenter_recovers_the_phase_boundaries(solo_runs):
    all_errors = []
    for log, _, _, estimate in solo_runs:
        truth = [[row[0], row[1], row[2]] for row in log.phases["human"]]
        all_errors.extend(transition_errors(truth, estimate))
    all_errors = np.array(all_errors)
    assert len(all_errors) >= 2 * 6 * 5
    assert np.mean(all_errors <= 0.2) >= 0.95, np.round(np.sort(all_errors)[-10:], 3)


def test_segmenter_for_the_scenario_sees_the_box_slots():
    scenario = load_scenario("scenarios/solo_human.yaml")
    seg = human_side.segmenter_for(scenario)
    box = adapters.box_region(scenario)
    slots = box.slots(scenario.scene.cube_size, 16) + [0, 0, 0.015]
    assert np.all(np.linalg.norm(slots - seg.release_point, axis=1) < seg.params.release_radius)
    np.testing.assert_allclose(seg.home, human_side.home_hand_position(scenario))


def test_idle_with_nothing_to_take_it_draws_its_hand_back_then_reaches_from_there():
    withdraw = HOME + np.array([-0.12, 0.0, 0.10])
    c = SimulatedHumanCore(
        HOME, BOX, 0.045, len(CUBES), 0, HumanBehaviour(), withdraw_point=withdraw
    )
    held = robot(task.GRASP, 0, held=0)  # the robot holds cube 0
    near_tool = CUBES[1] + [0.0, 0.0, 0.05]  # and its tool is over cube 1
    blocked = CUBES.copy()
    blocked[2] = [*BOX.center[:2], 0.03]  # cube 2 is in the box
    x = run_core(c, c.initial_state(), 0.0, 0.9, held, blocked, tool=near_tool)
    np.testing.assert_allclose(c.reference(x, 0.9)[0], HOME, atol=1e-9)  # waits at home first
    x = run_core(c, x, 0.9, 3.0, held, blocked, tool=near_tool)
    assert c.mode(x) == M_IDLE
    drawn_back = c.reference(x, 3.0)[0]
    assert np.linalg.norm(drawn_back - withdraw) < 0.02  # the movement's end scatter
    x = run_core(c, x, 3.0, 3.01, robot(), blocked, tool=FAR_TOOL)  # the robot has left
    assert c.mode(x) == M_FIXATE and c.committed_cube(x) in (0, 1)
    t = 3.01
    while c.mode(x) == M_FIXATE:
        x, t = c.step(x, t, robot(), blocked, -1, FAR_TOOL), t + 0.01
        assert t < 6.0
    reach, _ = c.reach_of(x)
    np.testing.assert_allclose(reach.start, drawn_back, atol=1e-6)  # from where the hand is
