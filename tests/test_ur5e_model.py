"""Tests of the UR5e / soft gripper models and the tool-down IK helper."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from models import ur5e_model as m

CUBE_LO = np.array([-0.40, -0.15, 0.0])
CUBE_HI = np.array([0.05, 0.50, 0.05])
RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])


def _load(plant: MultibodyPlant, url: str):
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(m.PACKAGE_XML_PATH))
    (instance,) = parser.AddModels(url=url)
    return instance


@pytest.fixture(scope="module")
def arm_plant():
    plant = MultibodyPlant(0.0)
    arm = _load(plant, m.UR5E_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", arm))
    plant.Finalize()
    return plant, arm, plant.CreateDefaultContext()


@pytest.fixture(scope="module")
def scene_plant():
    """UR5e + gripper mounted as documented (base_link at default_X_W_base())."""
    plant = MultibodyPlant(0.0)
    arm, gripper = m.add_ur5e_with_gripper(plant, m.default_X_W_base())
    plant.Finalize()
    return plant, arm, gripper, plant.CreateDefaultContext()


def test_committed_urdfs_match_generator():
    assert m.UR5E_URDF_PATH.read_text() == m.ur5e_urdf()
    assert m.GRIPPER_URDF_PATH.read_text() == m.gripper_urdf()


def test_dh_forward_kinematics_known_poses():
    # q = 0: flange at (a2 + a3, -(d4 + d6), d1 - d5) in the DH base, tool z along -y.
    T = m.dh_forward_kinematics(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)
    # Arm straight up: shoulder_lift = -pi/2, wrist_1 = -pi/2.
    T = m.dh_forward_kinematics([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0])
    np.testing.assert_allclose(
        T[:3, 3], [0.0, -(0.1333 + 0.0996), 0.1625 + 0.425 + 0.3922 + 0.0997], atol=1e-12
    )


def test_drake_fk_equals_dh(arm_plant):
    plant, arm, context = arm_plant
    base = plant.GetFrameByName("base_link", arm)
    tool0 = plant.GetFrameByName("tool0", arm)
    lower = np.array(m.UR5E_POSITION_LOWER)
    upper = np.array(m.UR5E_POSITION_UPPER)
    rng = np.random.default_rng(20240607)
    worst_p = worst_r = 0.0
    for _ in range(100):
        q = rng.uniform(lower, upper)
        plant.SetPositions(context, arm, q)
        X = plant.CalcRelativeTransform(context, base, tool0).GetAsMatrix4()
        expected = RZ_PI @ m.dh_forward_kinematics(q)
        worst_p = max(worst_p, np.abs(X[:3, 3] - expected[:3, 3]).max())
        worst_r = max(worst_r, np.abs(X[:3, :3] - expected[:3, :3]).max())
    assert worst_p < 1e-9
    assert worst_r < 1e-9


def test_joint_names_and_limits(arm_plant):
    plant, arm, _ = arm_plant
    assert plant.num_positions() == 6
    joints = [
        plant.get_joint(j) for j in plant.GetJointIndices(arm) if plant.get_joint(j).num_positions()
    ]
    assert tuple(j.name() for j in joints) == m.UR5E_JOINTS
    lower = [j.position_lower_limits()[0] for j in joints]
    upper = [j.position_upper_limits()[0] for j in joints]
    vel = [j.velocity_upper_limits()[0] for j in joints]
    two_pi = 2 * math.pi
    np.testing.assert_allclose(
        lower, [-two_pi] * 2 + [-math.pi] + [-two_pi] * 3, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(upper, [two_pi] * 2 + [math.pi] + [two_pi] * 3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vel, [math.radians(180.0)] * 6, rtol=0, atol=1e-12)
    np.testing.assert_allclose([-j.velocity_lower_limits()[0] for j in joints], vel, atol=1e-12)


def test_actuators_efforts_and_gains(arm_plant):
    plant, arm, _ = arm_plant
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(arm)]
    assert [a.joint().name() for a in actuators] == list(m.UR5E_JOINTS)
    np.testing.assert_allclose(
        [a.effort_limit() for a in actuators], [150, 150, 150, 28, 28, 28], atol=1e-12
    )
    for actuator, (kp, kd) in zip(actuators, m.UR5E_PD_GAINS, strict=True):
        assert actuator.get_controller_gains().p == pytest.approx(kp)
        assert actuator.get_controller_gains().d == pytest.approx(kd)


def test_link_masses(arm_plant):
    plant, arm, _ = arm_plant
    masses = [plant.GetBodyByName(link, arm).default_mass() for link in m.UR5E_LINKS]
    np.testing.assert_allclose(masses, [3.761, 8.058, 2.846, 1.37, 1.3, 0.365], atol=1e-12)
    gplant = MultibodyPlant(0.0)
    gripper = _load(gplant, m.GRIPPER_URL)
    gplant.Finalize()
    assert gplant.GetBodyByName("gripper_base", gripper).default_mass() == pytest.approx(0.4)
    for link in m.UR5E_LINKS:
        inertia = plant.GetBodyByName(link, arm).default_spatial_inertia()
        assert inertia.IsPhysicallyValid()


def test_gripper_tcp_on_tool_axis(scene_plant):
    plant, arm, gripper, context = scene_plant
    tcp = plant.GetFrameByName("tcp", gripper)
    assert tcp.body().name() == "gripper_base"
    tool0 = plant.GetFrameByName("tool0", arm)
    rng = np.random.default_rng(3)
    for _ in range(5):
        plant.SetPositions(context, arm, rng.uniform(-3, 3, 6))
        X = plant.CalcRelativeTransform(context, tool0, tcp)
        np.testing.assert_allclose(X.translation(), [0.0, 0.0, m.TCP_OFFSET], atol=1e-12)
        np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-12)
    assert m.TCP_OFFSET == pytest.approx(0.14)


def _box_distance(p):
    return float(np.linalg.norm(p - np.clip(p, CUBE_LO, CUBE_HI)))


def test_home_posture_tool_down_and_clear(scene_plant):
    plant, arm, gripper, context = scene_plant
    assert m.default_X_W_base().IsExactlyEqualTo(
        RigidTransform(RotationMatrix.MakeZRotation(np.pi), [0.33, 0.0, 0.0])
    )
    plant.SetPositions(context, arm, m.HOME_POSTURE)
    X_W_tcp = plant.GetFrameByName("tcp", gripper).CalcPoseInWorld(context)
    p = X_W_tcp.translation()
    z_tool = X_W_tcp.rotation().matrix()[:, 2]
    assert z_tool @ np.array([0.0, 0.0, -1.0]) > math.cos(1e-6)
    assert p[2] >= 0.26  # fingertips (1 cm below the tcp) at least 0.25 m above the table
    assert _box_distance(p) >= 0.15
    # Above the robot's own side of the table, not above the cube region.
    assert p[0] > CUBE_HI[0] + 0.05
    # Elbow up: the elbow is higher than the shoulder.
    elbow = plant.GetFrameByName("forearm_link", arm).CalcPoseInWorld(context).translation()
    shoulder = plant.GetFrameByName("upper_arm_link", arm).CalcPoseInWorld(context).translation()
    assert elbow[2] > shoulder[2] + 0.25
    lower, upper = np.array(m.UR5E_POSITION_LOWER), np.array(m.UR5E_POSITION_UPPER)
    assert np.all(m.HOME_POSTURE > lower) and np.all(m.HOME_POSTURE < upper)


@pytest.mark.parametrize("target", [(-0.3, 0.3, 0.0225), (0.0, 0.0, 0.10)])
def test_tool_down_ik_reaches(target, scene_plant):
    plant, arm, gripper, context = scene_plant
    ok, q, err = m.ur5e_tool_down_ik(target, m.default_X_W_base())
    assert ok
    assert q.shape == (6,)
    plant.SetPositions(context, arm, q)
    X = plant.GetFrameByName("tcp", gripper).CalcPoseInWorld(context)
    achieved = float(np.linalg.norm(X.translation() - np.array(target)))
    assert achieved <= 0.002
    assert err == pytest.approx(achieved, abs=1e-9)
    tilt = math.acos(float(np.clip(-X.rotation().matrix()[2, 2], -1.0, 1.0)))
    assert tilt <= 0.02 + 1e-6
    assert np.all(q >= np.array(m.UR5E_POSITION_LOWER)) and np.all(
        q <= np.array(m.UR5E_POSITION_UPPER)
    )


def test_tool_down_ik_fails_out_of_reach():
    X_W_base = m.default_X_W_base()
    target = np.array([0.33 - 1.5, 0.0, 0.10])  # 1.5 m from the base axis
    ok, q, err = m.ur5e_tool_down_ik(target, X_W_base)
    assert not ok
    assert err > 0.3
    assert q.shape == (6,)


def test_tool_down_ik_reaches_a_hundred_random_targets_over_the_cube_region():
    # Its speed is a figure of benchmarks/bench_ik.py, not asserted here.
    X_W_base = m.default_X_W_base()
    rng = np.random.default_rng(7)
    targets = rng.uniform(CUBE_LO + [0, 0, 0.0225], CUBE_HI + [0, 0, 0.05], size=(100, 3))
    results = [m.ur5e_tool_down_ik(t, X_W_base) for t in targets]
    assert sum(r[0] for r in results) == 100
    assert max(r[2] for r in results) <= 0.002


def _sap_arm(desired_source):
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=0.005, discrete_contact_approximation="sap")
    plant, _ = AddMultibodyPlant(config, builder)
    arm, gripper = m.add_ur5e_with_gripper(plant)
    plant.Finalize()
    source = builder.AddSystem(desired_source)
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(arm))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    return plant, arm, gripper, simulator, context


@pytest.mark.parametrize(
    "q0",
    [m.HOME_POSTURE, np.array([0.0, 0.0, 0.0, -math.pi / 2, -math.pi / 2, 0.0])],
    ids=["home", "stretched"],
)
def test_pd_gains_hold_under_gravity(q0):
    source = ConstantVectorSource(np.concatenate([q0, np.zeros(6)]))
    plant, arm, _, simulator, context = _sap_arm(source)
    plant.SetPositions(context, arm, q0)
    tool0 = plant.GetFrameByName("tool0", arm)
    p0 = tool0.CalcPoseInWorld(context).translation()
    worst = 0.0
    for k in range(1, 21):
        simulator.AdvanceTo(0.05 * k + 0.0025)
        worst = max(worst, np.linalg.norm(tool0.CalcPoseInWorld(context).translation() - p0))
    assert worst < 0.001
    assert np.linalg.norm(plant.GetVelocities(context, arm)) < 1e-3


def test_pd_gains_track_smooth_trajectory():
    X_W_base = m.default_X_W_base()
    ok, q_pick, _ = m.ur5e_tool_down_ik((-0.3, 0.3, 0.0225), X_W_base)
    assert ok
    traj = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        [0.0, 1.0], np.column_stack([m.HOME_POSTURE, q_pick]), np.zeros(6), np.zeros(6)
    )
    plant, arm, gripper, simulator, context = _sap_arm(TrajectorySource(traj, 1))
    plant.SetPositions(context, arm, m.HOME_POSTURE)
    dt = 0.005
    worst = 0.0
    for k in range(1, 240):
        # Sample between updates: the state then belongs to time k * dt.
        simulator.AdvanceTo((k + 0.5) * dt)
        worst = max(
            worst, np.abs(plant.GetPositions(context, arm) - traj.value(k * dt)[:, 0]).max()
        )
    assert worst < 2e-3  # rad
    X = plant.GetFrameByName("tcp", gripper).CalcPoseInWorld(context)
    assert np.linalg.norm(X.translation() - np.array([-0.3, 0.3, 0.0225])) < 0.003
