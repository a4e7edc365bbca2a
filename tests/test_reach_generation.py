"""The HumanArmGenerator LeafSystem and the reach Diagram: equal to the core, Context-safe."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from diagrams.reach_generation import generate_reach, make_reach_generation_diagram, simulate_reach
from models import human_model
from systems.human_arm_generator import HumanArmCore, HumanArmGenerator

HOME = np.asarray(human_model.HOME_POSTURE)


@pytest.fixture(scope="module")
def core():
    return HumanArmCore()


def test_ports_are_named_and_sized():
    g = HumanArmGenerator(max_obstacles=3)
    sizes = {g.get_input_port(i).get_name(): g.get_input_port(i).size() for i in range(5)}
    assert sizes == {
        "hand_reference": 3,
        "hand_reference_velocity": 3,
        "arm_state": 18,
        "obstacle_points": 9,
        "obstacle_mask": 3,
    }
    assert g.GetOutputPort("desired_state").size() == 18
    assert g.GetOutputPort("hand_position").size() == 3


@pytest.mark.parametrize(
    "kwargs",
    [
        {"target": (0.5, 0.2, 0.9225)},
        {"target": (0.62, 0.42, 0.9225), "duration": 0.7, "reference_kind": "step"},
        {"target": (0.45, -0.1, 0.9225), "obstacles": [(0.35, 0.05, 0.98)]},
    ],
)
def test_the_diagram_matches_the_plain_core_within_2mm_at_every_sample(core, kwargs):
    kwargs = dict(kwargs)
    target = np.asarray(kwargs.pop("target"))
    obstacles = kwargs.pop("obstacles", None)
    expected = core.reach(target, obstacles=obstacles, **kwargs).hand
    got = generate_reach(target, obstacles_W=obstacles, **kwargs)
    assert got.shape == (90, 3)
    assert np.linalg.norm(got - expected, axis=1).max() <= 0.002


def test_a_placed_person_reaches_the_same_way_in_world_coordinates(core):
    X = RigidTransform(RotationMatrix.MakeZRotation(0.4), [-0.6, 0.1, -0.9])
    target_B = np.array([0.5, 0.2, 0.9225])
    got = generate_reach(X.multiply(target_B), X_W_base=X)
    expected = core.reach(target_B).hand
    np.testing.assert_allclose(got, expected @ X.rotation().matrix().T + X.translation(), atol=1e-9)


def _fixed_generator_context(system, target, q0):
    context = system.CreateDefaultContext()
    system.GetInputPort("hand_reference").FixValue(context, target)
    system.GetInputPort("arm_state").FixValue(context, np.concatenate([q0, np.zeros(9)]))
    return context


def test_two_contexts_run_independently(core):
    system = HumanArmGenerator()
    q_a, q_b = HOME, core.start_posture(core.hand_position(HOME) + [0.05, 0.05, 0.0])
    t_a, t_b = np.array([0.55, 0.3, 0.9225]), np.array([0.4, -0.1, 0.9225])
    sim_a = Simulator(system, _fixed_generator_context(system, t_a, q_a))
    sim_b = Simulator(system, _fixed_generator_context(system, t_b, q_b))
    sim_a.Initialize()
    sim_b.Initialize()
    for t in np.arange(1, 9) * 0.25:  # interleaved
        sim_a.AdvanceTo(t)
        sim_b.AdvanceTo(t)
    hand = system.GetOutputPort("hand_position")
    solo = Simulator(system, _fixed_generator_context(system, t_a, q_a))
    solo.Initialize()
    solo.AdvanceTo(2.0)
    np.testing.assert_array_equal(hand.Eval(sim_a.get_context()), hand.Eval(solo.get_context()))
    assert np.linalg.norm(hand.Eval(sim_a.get_context()) - t_a) < 0.01
    assert np.linalg.norm(hand.Eval(sim_b.get_context()) - t_b) < 0.01


def test_reinitialising_reproduces_the_reach():
    diagram, generator, logger = make_reach_generation_diagram(np.array([0.5, 0.3, 0.9225]))
    simulator = Simulator(diagram)
    first = simulate_reach(diagram, logger, simulator)
    second = simulate_reach(diagram, logger, simulator)
    np.testing.assert_array_equal(first, second)
    # The desired state is [q_cmd, v_cmd]: within limits, and v_cmd is the last step's speed.
    state = generator.GetOutputPort("desired_state").Eval(
        generator.GetMyContextFromRoot(simulator.get_context())
    )
    lower, upper = generator.core_limits
    assert np.all(state[:9] >= lower - 1e-12) and np.all(state[:9] <= upper + 1e-12)
    assert np.all(np.abs(state[9:]) <= generator.core.speed_limits + 1e-9)


def test_initialization_starts_q_cmd_at_the_measured_arm_state(core):
    system = HumanArmGenerator()
    q0 = core.start_posture(core.hand_position(HOME) + [0.0, 0.04, 0.03])
    context = _fixed_generator_context(system, np.array([0.5, 0.2, 0.9225]), q0)
    simulator = Simulator(system, context)
    simulator.Initialize()
    np.testing.assert_allclose(system.GetOutputPort("desired_state").Eval(context)[:9], q0)
    simulator.AdvanceTo(0.5)
    moved = system.GetOutputPort("desired_state").Eval(context)[:9]
    assert np.linalg.norm(moved - q0) > 0.1
    simulator.get_mutable_context().SetTime(0.0)
    simulator.Initialize()  # starts over from the arm state, not from where it got to
    np.testing.assert_allclose(system.GetOutputPort("desired_state").Eval(context)[:9], q0)
