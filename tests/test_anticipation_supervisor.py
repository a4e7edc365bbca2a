"""The turn-taking and intent supervisors on fixed-input Contexts with handcrafted posteriors and
phases (start, wait, choose the farthest candidate, fall back, hold the transport, abort), and
one closed loop with the real robot controller: PICK, wait holding, PICK_AND_PLACE."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from diagrams import adapters
from diagrams.layout import robot_base_pose
from diagrams.scenario import load_scenario
from systems import packing_task as task
from systems.anticipation_supervisor import (
    AnticipationSupervisor,
    Observation,
    SupervisorCore,
    SupervisorParams,
    candidates,
    choose_farthest,
    choose_path_clearance,
    risk,
    segment_distances,
    valid_probabilities,
)
from systems.rates import CONTROL_PERIOD
from systems.ur5e_differential_ik import Ur5eDifferentialIk

REPO = Path(__file__).resolve().parents[1]
BOX = task.BoxRegion(
    center=(-0.05, 0.48), yaw=0.0, inner_size=(0.26, 0.26), floor_z=0.008, rim_z=0.108
)
BASE = np.array([0.33, 0.0])
Z = 0.0225  # a resting 4.5 cm cube's centre
# c0 nearest the base; c1 the human's likely target; c4 its neighbour (8 cm); c2 and c3 away.
XY = np.array([[0.00, 0.00], [-0.30, 0.00], [-0.30, -0.20], [-0.05, -0.20], [-0.22, 0.00]])
POSITIONS = np.column_stack([XY, np.full(len(XY), Z)])
N = len(XY)
# The human reaches for c1: c0, c2, c3 are safe, c3 the farthest from c1 (0.32 m vs 0.30, 0.20).
FOCUSED = np.array([0.01, 0.90, 0.01, 0.01, 0.02, 0.05])
FLAT = np.array([0.19, 0.19, 0.19, 0.19, 0.19, 0.05])
PERIOD = CONTROL_PERIOD


def _reaching(cube, held=-1.0):
    return np.array([task.REACH, cube, 0.0, 0.0, held, 0.0])


def _holding(cube):
    return np.array([task.TRANSPORT, cube, 0.0, 0.0, cube, 1.0])


def _moving(cube, phase=task.TRANSPORT):
    return np.array([phase, cube, 0.0, 0.0, cube, 0.0])


class Harness:
    """One supervisor and Context with fixed inputs; ``tick`` runs one periodic update."""

    def __init__(self, method="intent", context=None, system=None, **params):
        prm = SupervisorParams(method=method, **params)
        self.sys = system or AnticipationSupervisor(prm, N, BOX, BASE, PERIOD)
        self.ctx = context or self.sys.CreateDefaultContext()
        self.t = 0.0
        self.set(
            probabilities=FLAT,
            phase=task.IDLE,
            phase_start=0.0,
            positions=POSITIONS,
            hand=np.full(3, np.nan),
            status=task.idle_status(),
        )

    def set(self, **inputs):
        names = {
            "probabilities": "object_probabilities",
            "phase": "human_phase",
            "phase_start": "human_phase_start",
            "positions": "object_positions",
            "hand": "hand_position",
            "status": "robot_status",
            "confidence": "object_confidence",
            "scale": "speed_scale",
        }
        for key, value in inputs.items():
            self.sys.GetInputPort(names[key]).FixValue(
                self.ctx, np.atleast_1d(np.asarray(value, dtype=float)).ravel()
            )

    def tick(self, n=1):
        for _ in range(n):
            self.t = round(self.t + PERIOD, 9)
            self.ctx.SetTime(self.t)
            values = self.sys.EvalUniquePeriodicDiscreteUpdate(self.ctx)
            self.ctx.SetDiscreteState(values.get_vector(0).CopyToVector())
        return self.command()

    def command(self):
        a, c = self.sys.GetOutputPort("task_command").Eval(self.ctx)
        return int(a), int(c)

    def chosen(self):
        return int(self.sys.GetOutputPort("chosen_cube").Eval(self.ctx)[0])


# ------------------------------------------------------------------------- the plain core


def test_risk_sums_the_probability_of_neighbours_within_the_conflict_distance():
    valid = np.ones(N, bool)
    r = risk(FOCUSED[:N], POSITIONS, valid, 0.10)
    np.testing.assert_allclose(r, [0.01, 0.92, 0.01, 0.01, 0.92])
    # A cube whose position is unknown counts for itself only.
    valid[4] = False
    r = risk(FOCUSED[:N], POSITIONS, valid, 0.10)
    np.testing.assert_allclose(r[[1, 4]], [0.90, 0.02])
    # Wider: c0 now shares the mass of c3 (0.21 m away) and c4 (0.22 m), not c1's (0.30 m).
    r = risk(FOCUSED[:N], POSITIONS, np.ones(N, bool), 0.25)
    assert r[0] == pytest.approx(0.01 + 0.01 + 0.02)


def test_farthest_candidate_from_the_likely_cubes_and_nearest_the_base_when_none_is_likely():
    valid = np.ones(N, bool)
    safe = np.array([True, False, True, True, False])
    assert choose_farthest(safe, FOCUSED[:N], POSITIONS, valid, BASE, 0.2) == 3
    assert choose_farthest(safe, FLAT[:N], POSITIONS, valid, BASE, 0.2) == 0


def test_probabilities_that_are_not_a_distribution_count_as_no_posterior():
    assert valid_probabilities(FOCUSED, N) is not None
    assert valid_probabilities(np.zeros(N + 1), N) is None
    assert valid_probabilities(np.full(N + 1, np.nan), N) is None
    with pytest.raises(ValueError, match="object_probabilities has 5 entries, expected 6"):
        valid_probabilities(np.ones(N), N)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="method: expected one of"):
        SupervisorParams(method="intnet")
    with pytest.raises(ValueError, match="threshold <= likely_threshold"):
        SupervisorParams(threshold=0.5, likely_threshold=0.2)
    with pytest.raises(ValueError, match="max_attempts must be at least 1"):
        SupervisorParams(max_attempts=0)
    with pytest.raises(ValueError, match="yield_after must be positive"):
        SupervisorParams(yield_after=0.0)


def _observation(**kw):
    base = dict(
        t=0.0,
        probabilities=FOCUSED[:N],
        human_phase=task.REACH,
        human_phase_start=0.0,
        positions=POSITIONS,
        valid=np.ones(N, bool),
        in_box=np.zeros(N, bool),
        hand=np.full(3, np.nan),
        robot_status=task.idle_status(),
    )
    base.update(kw)
    return Observation(**base)


def test_candidates_exclude_the_box_lifted_cubes_the_hand_and_used_up_attempts():
    prm = SupervisorParams()
    attempts = np.zeros(N)
    assert candidates(_observation(), attempts, prm).all()
    lifted = POSITIONS.copy()
    lifted[2, 2] = Z + 0.03
    in_box = np.zeros(N, bool)
    in_box[0] = True
    attempts[4] = prm.max_attempts
    hand = np.array([-0.05, -0.13, 0.2])  # 7 cm from c3 in the table plane, high above it
    obs = _observation(positions=lifted, in_box=in_box, hand=hand)
    assert candidates(obs, attempts, prm).tolist() == [False, True, False, False, False]


def test_a_cube_is_given_up_after_max_attempts():
    core = SupervisorCore(N, BASE, SupervisorParams(max_attempts=2))
    x = core.initial_state()
    x[4 + 3] = 2  # c3, the best choice, was commanded twice already
    x = core.step(x, _observation())
    assert core.command(x).tolist() == [task.PICK, 0]  # c0: the next farthest from c1


# --------------------------------------------------------------------------- turn-taking


def test_turn_taking_waits_during_the_human_reach_and_starts_at_its_retreat():
    h = Harness("turn_taking")
    h.set(phase=task.REACH, probabilities=FOCUSED)
    for phase in (task.REACH, task.GRASP, task.TRANSPORT, task.RELEASE):
        h.set(phase=phase)
        assert h.tick(5) == (task.NONE, -1)
    h.set(phase=task.RETREAT, phase_start=0.2)
    assert h.tick() == (task.PICK_AND_PLACE, 0)  # nearest the base
    assert h.chosen() == 0
    # It waits for the robot to accept and finish before it chooses again.
    h.set(status=_reaching(0))
    assert h.tick(3) == (task.PICK_AND_PLACE, 0)
    h.set(status=task.idle_status())
    assert h.tick() == (task.NONE, -1)
    assert h.chosen() == -1
    assert h.tick() == (task.PICK_AND_PLACE, 0)  # the cube was not packed: again
    assert h.sys.attempts(h.ctx)[0] == 2


def test_turn_taking_starts_once_the_human_has_waited_idle_at_home():
    h = Harness("turn_taking")  # the human idle since t = 0; patience 1 s
    assert h.tick(99) == (task.NONE, -1)  # a gaze lead before a reach is not a wait
    assert h.tick() == (task.PICK_AND_PLACE, 0)


# --------------------------------------------------------------------------------- intent


def test_intent_starts_during_the_reach_with_the_candidate_farthest_from_the_target():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED)
    assert h.tick() == (task.PICK, 3)
    assert h.sys.mode(h.ctx) == "reach" and h.chosen() == 3


def test_intent_waits_during_the_reach_while_every_candidate_is_risky():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FLAT)
    assert h.tick(20) == (task.NONE, -1)
    # The posterior sharpens on c1: now it goes.
    h.set(probabilities=FOCUSED)
    assert h.tick() == (task.PICK, 3)


def test_intent_waits_during_the_reach_without_a_valid_posterior():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=np.full(N + 1, np.nan))
    assert h.tick(10) == (task.NONE, -1)
    h.set(phase=task.RETREAT)
    assert h.tick() == (task.PICK, 0)  # the turn-taking trigger and choice


def test_intent_reaches_but_never_places_while_the_human_grasps_transports_or_releases():
    for phase in (task.GRASP, task.TRANSPORT, task.RELEASE):
        h = Harness("intent")
        # The hand at c0 (nearest the base): the robot reaches for the next nearest, c3 ...
        h.set(probabilities=FOCUSED, phase=phase, hand=POSITIONS[0])
        action, cube = h.tick()
        assert action == task.PICK and cube != 0
        nearest = np.argsort(np.linalg.norm(POSITIONS[:, :2] - BASE, axis=1))
        assert cube == next(c for c in nearest if c != 0)
        # ... and holds it while the person is busy at the box.
        h.set(status=_reaching(cube))
        h.tick()
        h.set(status=_holding(cube))
        assert h.tick(5) == (task.PICK, cube)


def test_intent_while_the_human_is_busy_leaves_a_cube_its_last_reach_made_likely():
    # A grasp read 20 cm short of c0 (nearest the base), whose reach the posterior put on c0:
    # the robot takes the next nearest, and waits when every candidate is likely.
    p = np.array([0.85, 0.02, 0.01, 0.02, 0.05, 0.05])
    h = Harness("intent")
    h.set(probabilities=p, phase=task.GRASP, hand=np.array([-0.20, 0.0, Z]))
    nearest = np.argsort(np.linalg.norm(POSITIONS[:, :2] - BASE, axis=1))
    assert nearest[0] == 0
    assert h.tick() == (task.PICK, nearest[1])
    # The cube's own probability counts, not its neighbours': c0 and c3 (the two nearest the
    # base) are likely; c4, next, shares 0.3 with c1 8 cm away, neither above 0.2: c4 is taken.
    h = Harness("intent")
    shared = np.array([0.4, 0.15, 0.05, 0.25, 0.15, 0.0])
    h.set(probabilities=shared, phase=task.TRANSPORT, hand=np.array([-0.6, 0.4, 0.3]))
    assert list(nearest[:3]) == [0, 3, 4]
    assert h.tick() == (task.PICK, 4)
    h = Harness("intent")
    four = np.array([0.25, 0.25, 0.25, 0.25, 0.0, 0.0])  # c4 under the hand, the rest likely
    h.set(probabilities=four, phase=task.TRANSPORT, hand=POSITIONS[4])
    assert h.tick(5) == (task.NONE, -1)


def test_intent_falls_back_at_idle_and_retreat_preferring_safe_cubes():
    # c0, nearest the base, is the human's likely target: the fallback takes safe c2 (farthest).
    p = np.array([0.85, 0.02, 0.01, 0.02, 0.05, 0.05])
    h = Harness("intent")
    h.set(phase=task.RETREAT, probabilities=p)
    assert h.tick() == (task.PICK, 2)
    # No safe cube but some not likely: the lowest risk of those (c2 and c3 tie; c3 nearer).
    p = np.array([0.30, 0.18, 0.10, 0.10, 0.17, 0.15])
    h = Harness("intent")
    h.set(phase=task.IDLE, probabilities=p)
    assert h.tick() == (task.PICK, 3)


def test_intent_at_idle_waits_on_likely_cubes_until_its_patience_runs_out():
    p = np.array([0.22, 0.22, 0.22, 0.22, 0.07, 0.05])  # every risk above 0.2
    h = Harness("intent", idle_patience=0.5)
    h.set(phase=task.IDLE, phase_start=0.0, probabilities=p)
    assert h.tick(40) == (task.NONE, -1)  # t = 0.4 s
    h.set(phase=task.RETREAT)
    assert h.tick(20) == (task.NONE, -1)  # a retreat never runs out of patience
    h.set(phase=task.IDLE, phase_start=0.6)
    assert h.tick(49) == (task.NONE, -1)  # t = 1.09 s: idle for 0.49 s
    assert h.tick() == (task.PICK, 0)


def test_intent_holds_the_transport_while_the_human_grasps_transports_or_releases():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED)
    assert h.tick() == (task.PICK, 3)
    h.set(status=_reaching(3))
    h.tick(3)
    h.set(status=_moving(3, task.GRASP), phase=task.GRASP)
    h.tick(3)
    h.set(status=_holding(3))
    for phase in (task.GRASP, task.TRANSPORT, task.RELEASE):
        h.set(phase=phase, probabilities=np.eye(N + 1)[-1])
        assert h.tick(10) == (task.PICK, 3)
        assert h.sys.mode(h.ctx) == "hold"
    h.set(phase=task.RETREAT)
    assert h.tick() == (task.PICK_AND_PLACE, 3)
    # Once released it carries on whatever the human does; done: NONE, then a new choice.
    h.set(status=_moving(3), phase=task.TRANSPORT)
    assert h.tick(10) == (task.PICK_AND_PLACE, 3)
    h.set(status=task.idle_status(), phase=task.IDLE, probabilities=FOCUSED)
    assert h.tick() == (task.NONE, -1)
    assert h.tick()[0] == task.PICK


def test_intent_releases_at_once_when_the_robot_holds_while_the_human_is_at_home():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED)
    h.tick()
    h.set(status=_reaching(3))
    h.tick()
    h.set(status=_holding(3), phase=task.IDLE)
    assert h.tick() == (task.PICK_AND_PLACE, 3)


def test_intent_aborts_when_its_cube_becomes_likely_before_the_grasp_and_chooses_again():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED)
    assert h.tick() == (task.PICK, 3)
    h.set(status=_reaching(3))
    assert h.tick(5) == (task.PICK, 3)
    turned = np.array([0.01, 0.40, 0.01, 0.45, 0.08, 0.05])  # the human turned to c3
    h.set(probabilities=turned)
    assert h.tick() == (task.ABORT, 3)
    assert h.sys.mode(h.ctx) == "abort"
    h.set(status=_moving(3, task.RETREAT))
    assert h.tick(5) == (task.ABORT, 3)
    h.set(status=task.idle_status())
    assert h.tick() == (task.NONE, -1)
    assert h.tick() == (task.PICK, 0)  # safe: c0 (0.21 m from c3) and c2 (0.20 m from c1)
    assert h.sys.attempts(h.ctx).tolist() == [1, 0, 0, 1, 0]


def test_no_abort_once_the_grasp_has_closed_and_a_late_abort_turns_into_a_hold():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED)
    h.tick()
    h.set(status=_reaching(3))
    h.tick()
    turned = np.array([0.01, 0.40, 0.01, 0.45, 0.08, 0.05])
    h.set(status=np.array([task.GRASP, 3, 0.0, 0.0, 3, 0.0]), probabilities=turned)
    assert h.tick(3) == (task.PICK, 3)  # it holds the cube already
    # An abort the robot ignored (the grasp closed meanwhile): the robot waits holding.
    h2 = Harness("intent")
    h2.set(phase=task.REACH, probabilities=FOCUSED)
    h2.tick()
    h2.set(status=_reaching(3))
    h2.tick()
    h2.set(probabilities=turned)
    assert h2.tick() == (task.ABORT, 3)
    h2.set(status=_holding(3), phase=task.GRASP)
    assert h2.tick() == (task.PICK, 3)
    h2.set(phase=task.RETREAT)
    assert h2.tick() == (task.PICK_AND_PLACE, 3)


def test_never_a_cube_near_the_measured_hand_in_the_box_or_lifted():
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED, hand=[-0.04, -0.18, 0.05])  # at c3
    assert h.tick() == (task.PICK, 0)  # c3 would be first, c0 next (0.30 m from c1)
    positions = POSITIONS.copy()
    positions[3] = [-0.05, 0.48, BOX.floor_z + Z]  # c3 lies in the box
    positions[0, 2] = Z + 0.05  # c0 is lifted (held)
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED, positions=positions)
    assert h.tick() == (task.PICK, 2)
    # Low-confidence detections are not used either.
    h = Harness("intent")
    h.set(phase=task.REACH, probabilities=FOCUSED, confidence=[1, 1, 1, 0.2, 1])
    assert h.tick() == (task.PICK, 0)


def test_every_cube_in_the_box_means_none_for_good():
    positions = np.tile([-0.05, 0.48, BOX.floor_z + Z], (N, 1))
    h = Harness("turn_taking")
    h.set(positions=positions, phase=task.RETREAT)
    assert h.tick(20) == (task.NONE, -1)


# ------------------------------------------------------------------ Contexts and resetting


def test_two_contexts_are_independent_and_reinitialising_resets():
    a = Harness("intent")
    b = Harness("intent", system=a.sys)
    a.set(phase=task.REACH, probabilities=FOCUSED)
    assert a.tick() == (task.PICK, 3)
    b.set(phase=task.REACH)  # b: the human reaches, no cube is safe yet
    assert b.tick() == (task.NONE, -1)
    assert a.sys.mode(a.ctx) == "reach" and a.sys.mode(b.ctx) == "wait"
    simulator = Simulator(a.sys, a.ctx)
    simulator.Initialize()  # the initialization event resets the state
    assert a.command() == (task.NONE, -1)
    assert a.sys.attempts(a.ctx).tolist() == [0] * N
    simulator.AdvanceTo(a.t + 0.05)
    assert a.command() == (task.PICK, 3)
    assert a.sys.attempts(a.ctx).tolist() == [0, 0, 0, 1, 0]


def test_unconnected_probabilities_mean_no_posterior():
    system = AnticipationSupervisor(SupervisorParams(), N, BOX, BASE)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("human_phase").FixValue(ctx, [task.RETREAT])
    system.GetInputPort("human_phase_start").FixValue(ctx, [0.0])
    system.GetInputPort("object_positions").FixValue(ctx, POSITIONS.ravel())
    system.GetInputPort("robot_status").FixValue(ctx, task.idle_status())
    values = system.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(values.get_vector(0).CopyToVector())
    assert system.GetOutputPort("task_command").Eval(ctx).tolist() == [task.PICK, 0]


# ------------------------------------------------------------------------------ closed loop


def test_closed_loop_with_the_robot_controller_pick_wait_then_place():
    """The real controller (ideal gripper: it holds what it commands) with one cube: PICK during
    the human's reach, the robot waits holding through the human's grasp, then places."""
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    s = scenario.scene
    n = s.cube_count
    box = adapters.box_region(scenario)
    X_base = robot_base_pose(scenario)
    z = s.cube_size / 2
    poses = np.array([[x, y, z, yaw] for x, y, yaw in s.cubes])
    builder = DiagramBuilder()
    controller = builder.AddSystem(
        Ur5eDifferentialIk(X_base, scenario.robot.home_posture, box, n, s.cube_size)
    )
    supervisor = builder.AddSystem(
        AnticipationSupervisor(SupervisorParams(rest_z=z), n, box, X_base.translation()[:2])
    )

    def source(value):
        return builder.AddSystem(
            ConstantVectorSource(np.asarray(value, dtype=float))
        ).get_output_port()

    builder.Connect(source(poses.ravel()), controller.GetInputPort("cube_poses"))
    state = np.concatenate([scenario.robot.home_posture, np.zeros(6)])
    builder.Connect(source(state), controller.GetInputPort("robot_state"))
    builder.Connect(
        controller.GetOutputPort("grasp_command"), controller.GetInputPort("robot_attached")
    )
    builder.Connect(controller.GetOutputPort("status"), supervisor.GetInputPort("robot_status"))
    builder.Connect(
        supervisor.GetOutputPort("task_command"), controller.GetInputPort("task_command")
    )
    builder.Connect(source(poses[:, :3].ravel()), supervisor.GetInputPort("object_positions"))
    # The human reaches for cube 0; the others are safe.
    p = np.zeros(n + 1)
    p[0], p[-1] = 0.9, 0.1
    builder.Connect(source(p), supervisor.GetInputPort("object_probabilities"))
    builder.Connect(source([0.0]), supervisor.GetInputPort("human_phase_start"))
    builder.ExportInput(supervisor.GetInputPort("human_phase"), "human_phase")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    phase_port = diagram.get_input_port(0)
    phase_port.FixValue(root, [task.REACH])
    sup_ctx = supervisor.GetMyContextFromRoot(root)
    ctl_ctx = controller.GetMyContextFromRoot(root)
    simulator.Initialize()

    def status():
        return controller.GetOutputPort("status").Eval(ctl_ctx)

    def run_until(predicate, limit):
        while root.get_time() < limit:
            simulator.AdvanceTo(round(root.get_time() + 0.02, 9))
            if predicate():
                return
        raise AssertionError(f"not by t = {limit}: supervisor {supervisor.mode(sup_ctx)}")

    run_until(lambda: status()[task.STATUS_PHASE] == task.REACH, 0.2)
    cube = int(status()[task.STATUS_CUBE])
    assert cube != 0 and supervisor.GetOutputPort("chosen_cube").Eval(sup_ctx)[0] == cube
    phase_port.FixValue(root, [task.GRASP])  # the human grasps: the robot must wait holding
    run_until(lambda: status()[task.STATUS_WAITING] > 0.5, 4.0)
    held_from = root.get_time()
    simulator.AdvanceTo(held_from + 0.5)
    assert status()[task.STATUS_WAITING] > 0.5 and int(status()[task.STATUS_HELD]) == cube
    assert supervisor.mode(sup_ctx) == "hold"
    phase_port.FixValue(root, [task.RETREAT])
    run_until(lambda: status()[task.STATUS_PHASE] == task.RELEASE, held_from + 4.0)
    phase_port.FixValue(root, [task.TRANSPORT])
    run_until(lambda: status()[task.STATUS_DONE] > 0.5, held_from + 8.0)
    simulator.AdvanceTo(root.get_time() + 0.05)
    # While the human carries to the box the next cycle may begin with a reach, never a place.
    assert supervisor.attempts(sup_ctx).sum() == 2
    assert supervisor.GetOutputPort("task_command").Eval(sup_ctx)[0] == task.PICK


@pytest.mark.parametrize(
    ("method", "action"), [("turn_taking", task.PICK_AND_PLACE), ("intent", task.PICK)]
)
def test_a_robot_held_at_the_safety_stop_before_its_grasp_yields_its_cube(method, action):
    h = Harness(method, yield_after=0.5)
    h.set(phase=task.RETREAT, phase_start=0.0, probabilities=FLAT)
    assert h.tick() == (action, 0)
    h.set(status=_reaching(0))
    # Stopped by the monitor for 0.4 s, then moving again: no yield, the clock starts anew.
    h.set(scale=0.0)
    assert h.tick(40) == (action, 0)
    h.set(scale=0.3)
    assert h.tick() == (action, 0)
    h.set(scale=0.04)  # creeping counts as held
    assert h.tick(50) == (action, 0)  # held since the first of these ticks: 0.49 s
    assert h.tick() == (task.ABORT, 0)  # 0.5 s: give c0 up
    h.set(status=_moving(0, task.RETREAT), scale=1.0)
    assert h.tick(3) == (task.ABORT, 0)
    h.set(status=task.idle_status())
    assert h.tick() == (task.NONE, -1)
    assert h.sys.attempts(h.ctx).tolist()[0] == 1


@pytest.mark.parametrize(
    ("method", "action"), [("turn_taking", task.PICK_AND_PLACE), ("intent", task.PICK)]
)
def test_a_robot_reach_that_never_arrives_is_given_up(method, action):
    h = Harness(method, robot_reach_timeout=0.5)
    h.set(phase=task.RETREAT, phase_start=0.0, probabilities=FLAT)
    assert h.tick() == (action, 0)
    # The reach began at t = 0 and moves at full speed but never gets there.
    h.set(status=_reaching(0), scale=1.0)
    assert h.tick(48) == (action, 0)  # t = 0.49 s
    assert h.tick() == (task.ABORT, 0)  # 0.5 s in the reach: give c0 up
    assert h.sys.aborts(h.ctx) == 1
    h.set(status=task.idle_status())
    assert h.tick() == (task.NONE, -1)
    assert h.sys.attempts(h.ctx).tolist()[0] == 1
    with pytest.raises(ValueError, match="robot_reach_timeout must be positive"):
        SupervisorParams(robot_reach_timeout=0.0)


def test_no_yield_once_the_grasp_has_closed():
    h = Harness("turn_taking", yield_after=0.5)
    h.set(phase=task.RETREAT, phase_start=0.0)
    h.tick()
    h.set(status=_holding(0), scale=0.0)  # stopped while carrying: it carries on once free
    assert h.tick(100) == (task.PICK_AND_PLACE, 0)


# ------------------------------------------------------------------- box gate and aborts


def _holding_harness(strict):
    """An intent supervisor whose robot holds c3, lifted, waiting for the box."""
    h = Harness("intent", strict_box_gate=strict)
    h.set(phase=task.REACH, probabilities=FOCUSED)
    assert h.tick() == (task.PICK, 3)
    h.set(status=_reaching(3))
    h.tick()
    h.set(status=_holding(3), phase=task.GRASP)
    assert h.tick() == (task.PICK, 3) and h.sys.mode(h.ctx) == "hold"
    return h


def test_the_box_gate_of_the_core_per_human_phase():
    permissive = SupervisorCore(N, BASE, SupervisorParams())
    strict = SupervisorCore(N, BASE, SupervisorParams(strict_box_gate=True))
    phases = [task.IDLE, task.REACH, task.GRASP, task.TRANSPORT, task.RELEASE, task.RETREAT, -1]
    assert [permissive.box_open(p) for p in phases] == [1, 1, 0, 0, 0, 1, 1]
    assert [strict.box_open(p) for p in phases] == [1, 0, 0, 0, 0, 1, 0]


def test_the_permissive_gate_places_during_the_next_human_reach():
    h = _holding_harness(strict=False)
    h.set(phase=task.REACH, phase_start=h.t, probabilities=FOCUSED)
    assert h.tick() == (task.PICK_AND_PLACE, 3)


def test_the_strict_gate_waits_through_the_reach_and_places_at_the_retreat():
    h = _holding_harness(strict=True)
    for phase in (task.TRANSPORT, task.RELEASE):
        h.set(phase=phase)
        assert h.tick(10) == (task.PICK, 3)
    h.set(phase=task.REACH, phase_start=h.t, probabilities=FOCUSED)
    assert h.tick(30) == (task.PICK, 3) and h.sys.mode(h.ctx) == "hold"
    h.set(phase=task.RETREAT)
    assert h.tick() == (task.PICK_AND_PLACE, 3)
    # ... and, held again, it also goes while the human is idle at home.
    g = _holding_harness(strict=True)
    g.set(phase=task.IDLE, phase_start=g.t)
    assert g.tick() == (task.PICK_AND_PLACE, 3)


def test_aborts_are_counted_for_likely_cubes_and_yields_and_kept_per_context():
    h = Harness("intent", yield_after=0.5)
    assert h.sys.aborts(h.ctx) == 0
    h.set(phase=task.REACH, probabilities=FOCUSED)
    assert h.tick() == (task.PICK, 3)
    h.set(status=_reaching(3))
    h.tick()
    h.set(probabilities=np.array([0.01, 0.40, 0.01, 0.45, 0.08, 0.05]))
    assert h.tick() == (task.ABORT, 3)
    assert h.tick(5) == (task.ABORT, 3)  # one abort, however long it lasts
    assert h.sys.GetOutputPort("aborts").Eval(h.ctx)[0] == 1
    h.set(status=task.idle_status(), probabilities=FLAT, phase=task.RETREAT)
    h.tick()
    assert h.tick() == (task.PICK, 0)
    h.set(status=_reaching(0), scale=0.0)  # held at the safety stop: the yield is an abort too
    h.tick(50)
    assert h.tick() == (task.ABORT, 0)
    assert h.sys.aborts(h.ctx) == 2
    other = h.sys.CreateDefaultContext()
    assert h.sys.aborts(other) == 0
    h.sys.SetDefaultContext(h.ctx)
    assert h.sys.aborts(h.ctx) == 0


def test_a_reach_older_than_the_timeout_counts_as_idle_with_its_patience():
    p = np.array([0.22, 0.22, 0.22, 0.22, 0.07, 0.05])  # every risk above 0.2
    h = Harness("intent", idle_patience=0.5, reach_timeout=2.0)
    h.set(phase=task.REACH, phase_start=0.0, probabilities=p)
    # A reach waits while every cube is risky: up to 2 s as a reach, then 0.5 s of patience.
    assert h.tick(249) == (task.NONE, -1)  # t = 2.49 s
    assert h.tick() == (task.PICK, 0)  # t = 2.50 s
    core = SupervisorCore(N, BASE, SupervisorParams(reach_timeout=2.0))
    obs = h.sys.observation(h.ctx)
    assert core.human_phase(obs) == (task.IDLE, 2.0)
    # ... and a stale reach is no reason to abort.
    h.set(status=_reaching(0), probabilities=np.array([0.9, 0.02, 0.02, 0.02, 0.02, 0.02]))
    assert h.tick(10) == (task.PICK, 0)


def test_segment_distances_in_the_plane():
    a0 = np.array([[0.0, 0.0], [0.0, 0.0]])
    a1 = np.array([[1.0, 0.0], [1.0, 1.0]])
    b0 = np.array([[0.5, -1.0], [2.0, 0.5], [0.2, 0.3]])
    b1 = np.array([[0.5, 1.0], [3.0, 0.5], [0.2, 0.3]])  # the last is a point
    d = segment_distances(a0, a1, b0, b1)
    # Row 0, the x axis from 0 to 1: crossed by x = 0.5; (1, 0) to (2, 0.5) is sqrt(1.25); the
    # point (0.2, 0.3) lies 0.3 above it.
    np.testing.assert_allclose(d[0], [0.0, np.sqrt(1.25), 0.3])
    # Row 1, the diagonal to (1, 1): crossed by x = 0.5; (1, 1) to (2, 0.5) is sqrt(1.25);
    # (0.2, 0.3) is 0.1 / sqrt(2) from the diagonal.
    np.testing.assert_allclose(d[1], [0.0, np.sqrt(1.25), 0.1 / np.sqrt(2)])


def test_path_choice_keeps_the_robots_path_clear_of_the_hands():
    base = np.array([0.5, 0.0])
    # c0 and c1 both 0.3 m from the base; the hand at (-0.5, 0) reaches for c2 at (0, 0.1).
    xy = np.array([[0.2, 0.05], [0.2, -0.3], [0.0, 0.1], [0.25, 0.25]])
    positions = np.column_stack([xy, np.full(4, Z)])
    valid = np.ones(4, bool)
    p = np.array([0.0, 0.0, 1.0, 0.0])
    hand = np.array([-0.5, 0.0, 0.1])
    mask = np.array([True, True, False, True])
    # The hand's path ends at c2: the path to c0 passes 0.206 m from it, to c3 0.292 m, to c1
    # 0.424 m.
    assert choose_path_clearance(mask, p, positions, valid, base, hand) == 1
    # choose_farthest (cube to cube) agrees here; without a hand the target point is used.
    assert choose_path_clearance(mask, p, positions, valid, base, np.full(3, np.nan)) == 1
    # The hand's path from (0.2, 0.4) to c2: 0.194 m from c0's path, 0.125 m from c3's.
    assert choose_path_clearance(mask, p, positions, valid, base, [0.2, 0.4, 0.1]) == 1
    # A hand reaching for c1 from below: c0's path 0.345 m, c2's 0.353 m, c3's 0.424 m.
    p = np.array([0.0, 1.0, 0.0, 0.0])
    mask = np.array([True, False, True, True])
    assert choose_path_clearance(mask, p, positions, valid, base, [0.2, -0.8, 0.1]) == 3
    # No probability on any valid cube: nearest the base (c0, 0.304 m; c3 0.354 m).
    assert choose_path_clearance(mask, np.zeros(4), positions, valid, base, hand) == 0


def test_the_path_choice_rule_in_the_core_during_a_reach():
    h = Harness("intent", path_choice=True)
    h.set(phase=task.REACH, probabilities=FOCUSED, hand=[-0.6, 0.0, 0.1])
    # The hand comes along the x axis to c1 (-0.3, 0): the robot's path from the base (0.33, 0)
    # to the safe c3 (-0.05, -0.2) ends 0.32 m from the hand's path, to c0 0.30 m, to c2 0.20 m.
    assert h.tick() == (task.PICK, 3)
    # The hand comes up x = -0.3 from y = -0.5: the path to c3 now ends 0.25 m from it, to c0
    # 0.30 m (farthest from c1 by cube distance would still be c3).
    g = Harness("intent", path_choice=True)
    g.set(phase=task.REACH, probabilities=FOCUSED, hand=[-0.3, -0.5, 0.1])
    assert g.tick() == (task.PICK, 0)
