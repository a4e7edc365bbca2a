"""SpatialForceAttachment and HandReference on fixed-input Contexts: ports, the grasp latch, the
wrench it outputs, and the reference at given times."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from systems.attachment import GRAVITY, SpatialForceAttachment
from systems.hand_reference import HandReference
from systems.human_arm_generator import reference

CUBE_MASS = 0.07


def _plant(time_step: float = 0.01):
    """A world, a free 'hand' body (index 1) and a free cube (index 2)."""
    plant = MultibodyPlant(time_step)
    inertia = SpatialInertia(CUBE_MASS, np.zeros(3), UnitInertia.SolidCube(0.045))
    hand = plant.AddRigidBody(
        "hand", SpatialInertia(0.5, np.zeros(3), UnitInertia.SolidSphere(0.05))
    )
    cube = plant.AddRigidBody("cube", inertia)
    plant.Finalize()
    return plant, hand, cube


def _context(system, hand_xyz, cube_xyz, command: int):
    context = system.CreateDefaultContext()
    poses = [RigidTransform(), RigidTransform(hand_xyz), RigidTransform(cube_xyz)]
    system.GetInputPort("body_poses").FixValue(context, poses)
    system.GetInputPort("body_spatial_velocities").FixValue(
        context, [SpatialVelocity(np.zeros(3), np.zeros(3))] * 3
    )
    system.get_grasp_input_port("h").FixValue(context, [float(command)])
    return context


def _latched(system, context):
    """The context after one grasp-latch update."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).value())
    return context


@pytest.fixture(scope="module")
def attachment():
    plant, hand, cube = _plant()
    return SpatialForceAttachment(plant, {"h": hand.body_frame()}, [cube])


def test_attachment_ports_and_the_plants_step():
    plant, hand, cube = _plant(0.01)
    system = SpatialForceAttachment(plant, {"h": hand.body_frame()}, [cube])
    names = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    assert names == ["body_poses", "body_spatial_velocities", "h_grasp"]
    assert system.get_attached_output_port("h").size() == 1
    # The latch runs at the plant's own step when none is given.
    assert system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.01
    with pytest.raises(ValueError, match="discrete plant step"):
        continuous, h, c = _plant(0.0)
        SpatialForceAttachment(continuous, {"h": h.body_frame()}, [c])


def test_a_grasp_within_reach_latches_and_holds_the_cube_against_gravity(attachment):
    context = _context(attachment, [0.1, 0.2, 0.3], [0.1, 0.2, 0.32], command=0)
    assert attachment.get_attached_output_port("h").Eval(context)[0] == -1
    assert attachment.GetOutputPort("spatial_forces").Eval(context) == []
    _latched(attachment, context)
    assert attachment.get_attached_output_port("h").Eval(context)[0] == 0
    on_cube, on_hand = attachment.GetOutputPort("spatial_forces").Eval(context)
    assert int(on_cube.body_index) == 2 and int(on_hand.body_index) == 1
    # At the latched pose and at rest the spring only cancels the cube's weight.
    np.testing.assert_allclose(on_cube.F_Bq_W.translational(), -CUBE_MASS * GRAVITY, atol=1e-12)
    np.testing.assert_allclose(on_cube.F_Bq_W.rotational(), np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(on_hand.F_Bq_W.translational(), CUBE_MASS * GRAVITY, atol=1e-12)
    np.testing.assert_allclose(on_hand.p_BoBq_B, [0.0, 0.0, 0.02], atol=1e-12)


def test_a_displaced_cube_is_pulled_back_with_m_omega_squared(attachment):
    context = _latched(attachment, _context(attachment, [0, 0, 0.3], [0, 0, 0.3], command=0))
    # The hand moves 1 cm along x; omega = min(60, 0.3 / 0.01) = 30 rad/s.
    attachment.GetInputPort("body_poses").FixValue(
        context, [RigidTransform(), RigidTransform([0.01, 0, 0.3]), RigidTransform([0, 0, 0.3])]
    )
    (on_cube, _) = attachment.GetOutputPort("spatial_forces").Eval(context)
    expected = CUBE_MASS * 30.0**2 * np.array([0.01, 0, 0]) - CUBE_MASS * GRAVITY
    np.testing.assert_allclose(on_cube.F_Bq_W.translational(), expected, rtol=1e-12)


def test_a_grasp_out_of_reach_or_of_no_cube_is_ignored_and_a_release_lets_go(attachment):
    far = _latched(attachment, _context(attachment, [0, 0, 0.3], [0.05, 0, 0.3], command=0))
    assert attachment.get_attached_output_port("h").Eval(far)[0] == -1  # 5 cm > 3 cm capture
    none = _latched(attachment, _context(attachment, [0, 0, 0.3], [0, 0, 0.3], command=3))
    assert attachment.get_attached_output_port("h").Eval(none)[0] == -1  # no cube 3
    held = _latched(attachment, _context(attachment, [0, 0, 0.3], [0, 0, 0.3], command=0))
    attachment.get_grasp_input_port("h").FixValue(held, [-1.0])
    _latched(attachment, held)
    assert attachment.get_attached_output_port("h").Eval(held)[0] == -1
    assert attachment.GetOutputPort("spatial_forces").Eval(held) == []


@pytest.mark.parametrize("kind", ["human_like", "min_jerk", "step"])
def test_hand_reference_outputs_the_reference_at_the_context_time(kind):
    start, target = np.array([0.1, 0.2, 0.9]), np.array([0.4, -0.1, 0.95])
    system = HandReference(start, target, duration=0.8, kind=kind)
    assert system.GetOutputPort("hand_reference").size() == 3
    assert system.GetOutputPort("hand_reference_velocity").size() == 3
    context = system.CreateDefaultContext()
    for t in (0.0, 0.25, 0.4, 1.0):
        context.SetTime(t)
        x, v = reference(kind, start, target, 0.8, [t])
        np.testing.assert_array_equal(system.GetOutputPort("hand_reference").Eval(context), x[0])
        np.testing.assert_array_equal(
            system.GetOutputPort("hand_reference_velocity").Eval(context), v[0]
        )
    context.SetTime(1.0)  # past the duration: at the target, at rest
    np.testing.assert_allclose(system.GetOutputPort("hand_reference").Eval(context), target)
    np.testing.assert_allclose(
        system.GetOutputPort("hand_reference_velocity").Eval(context), 0.0, atol=1e-12
    )
    context.SetTime(0.0)
    expected = target if kind == "step" else start
    np.testing.assert_allclose(system.GetOutputPort("hand_reference").Eval(context), expected)


def test_hand_reference_midway_is_between_start_and_target_and_moving():
    start, target = np.zeros(3), np.array([0.3, 0.0, 0.0])
    system = HandReference(start, target, duration=1.0, kind="min_jerk")
    context = system.CreateDefaultContext()
    context.SetTime(0.5)
    np.testing.assert_allclose(system.GetOutputPort("hand_reference").Eval(context), [0.15, 0, 0])
    # Minimum jerk's peak speed: 1.875 d / T.
    np.testing.assert_allclose(
        system.GetOutputPort("hand_reference_velocity").Eval(context), [0.5625, 0, 0]
    )


def test_hand_reference_refuses_an_unknown_kind():
    with pytest.raises(ValueError, match="reference must be one of"):
        HandReference(np.zeros(3), np.ones(3), kind="spline")
