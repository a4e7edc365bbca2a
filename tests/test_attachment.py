"""The compliant attachment: the wrench law in numbers, and a cube carried by the human's hand."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import Simulator

from diagrams import layout
from diagrams.collaboration import MakeCollaborationDiagram
from diagrams.scenario import Scripted, load_scenario
from models import human_model
from systems.attachment import GRAVITY, attachment_wrench
from tests.scripts import human_carry_waypoints

REPO = Path(__file__).resolve().parents[1]


def _still():
    return SpatialVelocity(np.zeros(3), np.zeros(3))


def test_wrench_at_the_latched_pose_only_cancels_gravity():
    X_WH = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.1, 0.2, 0.3])
    X_HC = RigidTransform(RotationMatrix.MakeXRotation(0.2), [0.0, 0.0, 0.05])
    force, torque = attachment_wrench(
        X_WH, _still(), X_WH @ X_HC, _still(), X_HC, mass=0.1, inertia=1e-4, omega=50.0
    )
    np.testing.assert_allclose(force, -0.1 * GRAVITY, atol=1e-12)
    np.testing.assert_allclose(torque, np.zeros(3), atol=1e-12)


def test_wrench_pulls_a_displaced_cube_back_with_stiffness_m_omega_squared():
    X_WH = RigidTransform([0.0, 0.0, 0.5])
    X_HC = RigidTransform()
    displaced = RigidTransform(RotationMatrix.MakeZRotation(0.1), [0.01, 0.0, 0.5])
    force, torque = attachment_wrench(
        X_WH, _still(), displaced, _still(), X_HC, mass=0.1, inertia=1e-4, omega=50.0
    )
    assert force[0] == pytest.approx(-0.1 * 50.0**2 * 0.01)
    assert force[2] == pytest.approx(0.1 * 9.81)
    assert torque[2] == pytest.approx(-1e-4 * 50.0**2 * 0.1)


def test_wrench_damps_relative_velocity_critically():
    X = RigidTransform()
    moving = SpatialVelocity(np.zeros(3), np.array([0.2, 0.0, 0.0]))
    force, _ = attachment_wrench(X, _still(), X, moving, X, mass=0.1, inertia=1e-4, omega=50.0)
    assert force[0] == pytest.approx(-2.0 * 0.1 * 50.0 * 0.2)


@pytest.fixture(scope="module")
def carry_run():
    """The human's hand picks cube 0 of test_small, lifts it, and drops it into the box."""
    scenario = load_scenario(REPO / "scenarios/test_small.yaml")
    waypoints = human_carry_waypoints(scenario)
    scenario.supervisor.method = Scripted(
        human_waypoints=waypoints, grasps=[[1.7, 1, 0], [4.4, 1, -1]]
    )
    built = MakeCollaborationDiagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    plant = built.plant
    plant_context = plant.GetMyContextFromRoot(context)
    hand = plant.GetFrameByName(human_model.HAND_FRAME, built.scene.human)
    body = built.scene.cube_bodies[0]
    attached_port = built.attachment.get_attached_output_port("human")
    log = []
    simulator.Initialize()
    for t in np.arange(0.05, 7.0, 0.05):
        simulator.AdvanceTo(t)
        X_WH = hand.CalcPoseInWorld(plant_context)
        X_WC = plant.EvalBodyPoseInWorld(plant_context, body)
        V = plant.EvalBodySpatialVelocityInWorld(plant_context, body)
        attached = attached_port.Eval(built.attachment.GetMyContextFromRoot(context))[0]
        log.append((t, X_WH, X_WC, np.linalg.norm(V.translational()), attached))
    return scenario, log


def test_hand_grasps_only_after_the_command_and_releases_on_command(carry_run):
    _, log = carry_run
    attached = {round(t, 2): a for t, _, _, _, a in log}
    assert attached[1.5] == -1
    assert attached[2.0] == 0
    assert attached[4.0] == 0
    assert attached[4.6] == -1


def test_attached_cube_follows_the_moving_hand_within_5mm(carry_run):
    _, log = carry_run
    held = [(X_WH, X_WC) for t, X_WH, X_WC, _, a in log if a == 0 and 1.8 <= t <= 4.35]
    X_HC0 = held[0][0].inverse() @ held[0][1]
    deviation = [
        np.linalg.norm((X_WH @ X_HC0).translation() - X_WC.translation()) for X_WH, X_WC in held
    ]
    hand_travel = np.linalg.norm(held[-1][0].translation() - held[0][0].translation())
    assert hand_travel > 0.3  # the hand really moved
    assert max(deviation) < 0.005


def test_released_cube_settles_inside_the_box(carry_run):
    scenario, log = carry_run
    _, _, X_WC, speed, attached = log[-1]
    assert attached == -1
    footprint = layout.box_footprint(scenario.scene)
    assert layout.point_in_convex(footprint, X_WC.translation()[:2])[0]
    assert X_WC.translation()[2] < scenario.scene.box_inner_size[2]
    assert speed < 0.01


def test_square_rotation_turns_a_cube_upright_to_the_nearest_quarter_turn_of_the_box():
    from pydrake.math import RollPitchYaw, RotationMatrix

    from systems.attachment import square_rotation

    for yaw, box, expected in [
        (0.5, 0.0, 0.0),
        (1.0, 0.0, np.pi / 2),
        (-2.0, 0.3, 0.3 - np.pi / 2),
    ]:
        tilted = RotationMatrix(RollPitchYaw(0.2, -0.1, yaw))
        R = square_rotation(tilted, box).matrix()
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12)  # upright
        np.testing.assert_allclose(np.arctan2(R[1, 0], R[0, 0]), expected, atol=1e-12)
