"""Tests of the parametric human model (models/human_model.py)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from models import human_model as hm

TABLE_TOP = 0.90
HEIGHT_FRACTIONS = {
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108,
    "shoulder_width": 0.259,
    "shoulder_height": 0.818,
    "eye_height": 0.936,
    "hip_height": 0.530,
}


def _plant_from_string(height: float, X_W_base: RigidTransform | None = None):
    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModelsFromString(hm.human_urdf(height), "urdf")
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName("human_base", instance),
        X_W_base if X_W_base is not None else RigidTransform(),
    )
    plant.Finalize()
    return plant, instance


def _package_plant(time_step: float = 0.0):
    """The committed URDF, loaded the way the scene loads it (package URL)."""
    plant = MultibodyPlant(time_step)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(hm.PACKAGE_XML))
    (instance,) = parser.AddModels(url="package://hrc_models/human.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("human_base", instance))
    plant.Finalize()
    return plant, instance


def _measured_lengths(height: float, q=None) -> dict[str, float]:
    """Segment lengths measured by forward kinematics on the plant's joint frames."""
    plant, _ = _plant_from_string(height)
    context = plant.CreateDefaultContext()
    # Distances between joint frames do not depend on the posture: measure at a bent one.
    q_bent = np.array([0.2, 0.1, 0.7, 0.3, -0.4, 1.1, 0.5, 0.3, -0.2]) if q is None else q
    plant.SetPositions(context, q_bent)

    def p(joint_name: str) -> np.ndarray:
        frame = plant.GetJointByName(joint_name).frame_on_child()
        return frame.CalcPoseInWorld(context).translation()

    hand = plant.GetFrameByName("hand").CalcPoseInWorld(context).translation()
    out = {
        "upper_arm": np.linalg.norm(p("elbow_flexion") - p("shoulder_flexion")),
        "forearm": np.linalg.norm(p("wrist_flexion") - p("elbow_flexion")),
        "half_hand": np.linalg.norm(hand - p("wrist_deviation")),
    }
    plant.SetPositions(context, np.zeros(9))
    out["shoulder_height"] = p("shoulder_flexion")[2]
    out["shoulder_width"] = 2 * p("shoulder_flexion")[1]
    out["hip_height"] = p("torso_tilt")[2]
    out["eye_height"] = (
        plant.GetFrameByName("gaze_origin").CalcPoseInWorld(context).translation()[2]
    )
    return {k: float(v) for k, v in out.items()}


def test_committed_urdf_matches_generator():
    committed = hm.URDF_PATH.read_text()
    assert committed == hm.human_urdf(1.69)
    assert hm.human_urdf() == hm.human_urdf(hm.DEFAULT_HEIGHT)
    assert hm.DEFAULT_HEIGHT == 1.69


def test_parses_with_nine_actuated_revolute_joints_and_limits():
    plant, instance = _package_plant()
    assert plant.GetModelInstanceName(instance) == "human"
    joints = [plant.get_joint(i) for i in plant.GetJointIndices(instance)]
    revolute = [j for j in joints if isinstance(j, RevoluteJoint)]
    assert tuple(j.name() for j in revolute) == hm.HUMAN_JOINTS
    assert len(hm.HUMAN_JOINTS) == 9
    assert plant.num_positions() == 9 and plant.num_velocities() == 9
    assert plant.num_actuators() == 9

    actuated = {plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()}
    assert actuated == set(hm.HUMAN_JOINTS)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        assert actuator.has_controller(), actuator.name()
        assert actuator.get_controller_gains().p > 0
        assert actuator.get_controller_gains().d > 0
        assert actuator.effort_limit() > 0

    expected = {
        "torso_pan": (-0.32, 0.32, 1.57),
        "torso_tilt": (-0.12, 0.32, 1.57),
        "shoulder_flexion": (-1.047, 3.14, 2.5),
        "shoulder_abduction": (-0.52, 3.14, 2.5),
        "shoulder_rotation": (-1.57, 1.57, 2.5),
        "elbow_flexion": (0.0, 2.618, 2.5),
        "forearm_pronation": (-1.396, 1.396, 2.5),
        "wrist_flexion": (-1.222, 1.396, 2.5),
        "wrist_deviation": (-0.524, 0.349, 2.5),
    }
    for name, (lo, hi, vmax) in expected.items():
        joint = plant.GetJointByName(name)
        assert joint.position_lower_limits()[0] == pytest.approx(lo, abs=1e-9), name
        assert joint.position_upper_limits()[0] == pytest.approx(hi, abs=1e-9), name
        assert joint.velocity_upper_limits()[0] == pytest.approx(vmax, abs=1e-9), name
        assert joint.velocity_lower_limits()[0] == pytest.approx(-vmax, abs=1e-9), name

    for frame in ("hand", "gaze_origin", "human_base", "trunk", "head"):
        assert plant.HasFrameNamed(frame, instance), frame


def test_discrete_plant_has_desired_state_port():
    plant, instance = _package_plant(time_step=0.005)
    assert plant.get_desired_state_input_port(instance).size() == 18


def test_segment_lengths_function():
    seg = hm.segment_lengths(1.69)
    for key, fraction in HEIGHT_FRACTIONS.items():
        assert seg[key] == pytest.approx(fraction * 1.69, rel=1e-12), key


@pytest.mark.parametrize("height", [1.69, 1.62])
def test_measured_segment_lengths_match_height_fractions(height):
    m = _measured_lengths(height)
    f = HEIGHT_FRACTIONS
    assert m["upper_arm"] == pytest.approx(f["upper_arm"] * height, rel=0.01)
    assert m["forearm"] == pytest.approx(f["forearm"] * height, rel=0.01)
    assert m["half_hand"] == pytest.approx(0.5 * f["hand"] * height, rel=0.01)
    assert m["shoulder_height"] == pytest.approx(f["shoulder_height"] * height, rel=0.01)
    assert m["shoulder_width"] == pytest.approx(f["shoulder_width"] * height, rel=0.01)
    assert m["hip_height"] == pytest.approx(f["hip_height"] * height, rel=0.01)
    assert m["eye_height"] == pytest.approx(f["eye_height"] * height, rel=0.01)


def test_lengths_scale_with_height():
    a = _measured_lengths(1.69)
    b = _measured_lengths(1.62)
    for key in a:
        assert b[key] / a[key] == pytest.approx(1.62 / 1.69, rel=1e-4), key
    # Mass grows with H^2 (constant BMI).
    pa, _ = _plant_from_string(1.69)
    pb, _ = _plant_from_string(1.62)
    ma = pa.CalcTotalMass(pa.CreateDefaultContext())
    mb = pb.CalcTotalMass(pb.CreateDefaultContext())
    assert ma == pytest.approx(24.0 * 1.69**2, rel=0.01)
    assert mb / ma == pytest.approx((1.62 / 1.69) ** 2, rel=0.01)


def test_zero_posture_and_joint_signs():
    plant, _ = _plant_from_string(1.69)
    context = plant.CreateDefaultContext()
    seg = hm.segment_lengths(1.69)
    hand = plant.GetFrameByName("hand")
    gaze = plant.GetFrameByName("gaze_origin")

    def hand_at(**angles):
        q = np.zeros(9)
        for name, value in angles.items():
            q[hm.HUMAN_JOINTS.index(name)] = value
        plant.SetPositions(context, q)
        return hand.CalcPoseInWorld(context)

    # Arm hanging straight down below the shoulder; hand axes = base axes (palm toward -y).
    X = hand_at()
    reach = seg["upper_arm"] + seg["forearm"] + seg["hand"] / 2
    np.testing.assert_allclose(
        X.translation(),
        [0.0, seg["shoulder_width"] / 2, seg["shoulder_height"] - reach],
        atol=1e-9,
    )
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-9)
    X_gaze = gaze.CalcPoseInWorld(context)
    assert 0.02 < X_gaze.translation()[0] < 0.10
    np.testing.assert_allclose(X_gaze.rotation().col(0), [1, 0, 0], atol=1e-9)

    p0 = hand_at().translation()
    assert hand_at(shoulder_flexion=0.5).translation()[0] > p0[0] + 0.1  # forward
    assert hand_at(shoulder_abduction=0.5).translation()[1] > p0[1] + 0.1  # out to the left
    assert hand_at(elbow_flexion=1.0).translation()[0] > p0[0] + 0.1  # forearm forward
    # Torso: tilt leans the shoulder forward, pan (to the left) moves the left shoulder back.
    shoulder = plant.GetJointByName("shoulder_flexion").frame_on_child()
    hand_at(torso_tilt=0.3)
    assert shoulder.CalcPoseInWorld(context).translation()[0] > 0.1
    hand_at(torso_pan=0.3)
    assert shoulder.CalcPoseInWorld(context).translation()[0] < -0.03
    # Palm-ward wrist flexion moves the fingers toward -y; radial deviation toward the thumb (+x).
    assert hand_at(wrist_flexion=0.5).translation()[1] < p0[1] - 0.03
    assert hand_at(wrist_deviation=0.3).translation()[0] > p0[0] + 0.02
    # Pronation with the elbow at 90 deg turns the palm (hand -y axis) from medial to down.
    R = hand_at(elbow_flexion=np.pi / 2, forearm_pronation=np.pi / 2 - 1e-3).rotation()
    palm_normal = -R.col(1)
    assert palm_normal[2] < -0.99


def test_home_posture_within_limits_and_places_hand():
    assert len(hm.HOME_POSTURE) == 9 and len(hm.RELAXED_POSTURE) == 9
    plant, _ = _package_plant()
    q = np.array(hm.HOME_POSTURE)
    assert np.all(q >= plant.GetPositionLowerLimits())
    assert np.all(q <= plant.GetPositionUpperLimits())
    assert np.all(np.array(hm.RELAXED_POSTURE) >= plant.GetPositionLowerLimits())
    assert np.all(np.array(hm.RELAXED_POSTURE) <= plant.GetPositionUpperLimits())
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    p = plant.GetFrameByName("hand").CalcPoseInWorld(context).translation()
    # The documented home hand: base (0.130, 0.260, 0.960), just off the table's near edge (base
    # x = 0.15 for the default placement) beside the trunk box (front x = 0.101, |y| <= 0.144).
    np.testing.assert_allclose(p, [0.130, 0.260, 0.960], atol=0.002)
    assert p[0] < 0.15 and p[1] > 0.144 + 0.05
    assert 0.03 <= p[2] - TABLE_TOP <= 0.09
    np.testing.assert_allclose(hm.hand_position(q), p, atol=1e-12)
    # The nullspace target stays the earlier home: the hand over the table at (0.25, 0.20, 1.026).
    np.testing.assert_allclose(
        hm.hand_position(hm.RELAXED_POSTURE), [0.250, 0.201, 1.026], atol=0.002
    )


# (posture, bound on the hand's drift in m): home, and a loaded reach (arm forward and
# horizontal, trunk leaning forward and turned) where gravity loads tilt and shoulder most.
HOLD_CASES = [
    (hm.HOME_POSTURE, 0.002),
    ((0.3, 0.25, 1.4, 0.1, 0.0, 0.2, 1.2, 0.3, 0.0), 0.004),
    ((0.0, 0.0, 1.57, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.004),
]


@pytest.mark.parametrize("posture, bound", HOLD_CASES)
def test_pd_gains_hold_posture_under_gravity(posture, bound):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=0.005, discrete_contact_approximation="sap"), builder
    )
    (instance,) = Parser(plant).AddModelsFromString(hm.human_urdf(1.69), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("human_base", instance))
    plant.Finalize()
    q = np.array(posture)
    source = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(9)])))
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(instance))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, q)
    hand = plant.GetFrameByName("hand")
    p0 = hand.CalcPoseInWorld(plant_context).translation().copy()
    worst = 0.0
    for t in np.arange(0.1, 1.0 + 1e-9, 0.1):
        simulator.AdvanceTo(t)
        worst = max(worst, np.linalg.norm(hand.CalcPoseInWorld(plant_context).translation() - p0))
    assert worst < bound
    assert np.abs(plant.GetVelocities(plant_context)).max() < 1e-3


def _independent_hand(q, X_W_base):
    plant, _ = _plant_from_string(1.69, X_W_base)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return plant.GetFrameByName("hand").CalcPoseInWorld(context).translation()


def test_ik_reaches_table_target_in_front_of_shoulder():
    seg = hm.segment_lengths(1.69)
    X_W_base = RigidTransform(RollPitchYaw(0, 0, np.pi), [1.5, 0.4, 0.0])
    p_base = np.array([0.40, seg["shoulder_width"] / 2, TABLE_TOP + 0.025])
    target = X_W_base.multiply(p_base)
    ok, q, err = hm.human_hand_ik(target, X_W_base)
    assert ok
    assert q.shape == (9,)
    assert err < 0.005
    plant, _ = _plant_from_string(1.69)
    assert np.all(q >= plant.GetPositionLowerLimits() - 1e-9)
    assert np.all(q <= plant.GetPositionUpperLimits() + 1e-9)
    assert np.linalg.norm(_independent_hand(q, X_W_base) - target) < 0.005


def test_ik_reports_failure_for_unreachable_target():
    seg = hm.segment_lengths(1.69)
    X_W_base = RigidTransform()
    target = np.array([2.0, seg["shoulder_width"] / 2, seg["shoulder_height"]])
    ok, q, err = hm.human_hand_ik(target, X_W_base)
    assert not ok
    assert err > 1.0
    assert np.linalg.norm(_independent_hand(q, X_W_base) - target) == pytest.approx(err, abs=1e-6)


def test_ik_reaches_fifty_random_targets_in_front_of_the_person():
    # Its speed is a figure of benchmarks/bench_ik.py, not asserted here.
    rng = np.random.default_rng(1)
    X_W_base = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.2, -0.1, 0.0])
    n_ok = 0
    for _ in range(50):
        p = [rng.uniform(0.25, 0.5), rng.uniform(0.0, 0.4), rng.uniform(0.93, 1.05)]
        ok, _, err = hm.human_hand_ik(X_W_base.multiply(p), X_W_base)
        n_ok += ok and err < 0.005
    assert n_ok == 50
