"""A right-handed person: the arm model is the left arm's mirror image, its reaches are the
mirror images of the left arm's, and the mirrored scene runs with the person using it."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from diagrams import layout
from diagrams.collaboration import MakeCollaborationDiagram, cube_poses
from diagrams.errors import ScenarioError
from diagrams.scenario import load_scenario
from models import human_model as hm
from systems.human_arm_generator import HumanArmCore

REPO = Path(__file__).resolve().parents[1]
FLIP = np.diag([1.0, -1.0, 1.0])  # the person's sagittal plane: base y negated
LIMITS = np.array([hm.JOINT_LIMITS[n] for n in hm.HUMAN_JOINTS])


def test_the_right_arm_puts_the_hand_at_the_mirror_image_for_the_same_joint_angles():
    rng = np.random.default_rng(3)
    for q in rng.uniform(LIMITS[:, 0], LIMITS[:, 1], size=(20, len(LIMITS))):
        left, right = hm.hand_position(q), hm.hand_position(q, hand="right")
        np.testing.assert_allclose(right, FLIP @ left, atol=1e-12)
        assert abs(left[1]) > 1e-3  # a posture off the sagittal plane tells the sides apart
    # the home hand lies on the person's left for the left arm, on its right for the right
    home = np.asarray(hm.HOME_POSTURE)
    assert hm.hand_position(home)[1] > 0.1 and hm.hand_position(home, hand="right")[1] < -0.1
    with pytest.raises(ValueError, match="hand"):
        hm.human_urdf(hand="both")


def test_the_right_arm_ik_reaches_the_mirrored_target_with_the_same_joint_angles():
    target = np.array([0.35, 0.25, 1.0])
    ok_l, q_l, _ = hm.human_hand_ik(target, RigidTransform())
    ok_r, q_r, err = hm.human_hand_ik(FLIP @ target, RigidTransform(), hand="right")
    assert ok_l and ok_r and err < 0.005
    np.testing.assert_allclose(q_r, q_l, atol=1e-8)


def test_a_right_handed_reach_is_the_mirror_image_of_the_left_arms_reach():
    left, right = HumanArmCore(), HumanArmCore(hand="right")
    target = np.array([0.45, 0.15, 0.95])
    a = left.reach(target, duration=0.8)
    b = right.reach(FLIP @ target, duration=0.8)
    np.testing.assert_allclose(b.hand, a.hand @ FLIP, atol=1e-9)
    np.testing.assert_allclose(b.q, a.q, atol=1e-9)
    assert np.linalg.norm(b.hand[-1] - FLIP @ target) < 0.01


@pytest.mark.slow  # about 4 s of simulation
def test_the_right_handed_scene_has_the_person_pick_a_cube_with_the_right_hand():
    scenario = load_scenario(REPO / "scenarios/right_handed.yaml")
    X = layout.human_base_pose(scenario)
    built = MakeCollaborationDiagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    plant = built.plant
    hand = plant.GetFrameByName(hm.HAND_FRAME, built.scene.human)
    cubes = cube_poses(built, context)[:, 4:7]
    assert X.inverse().multiply(cubes.T)[1].mean() < -0.05  # the mirrored region, on the right
    nearest = np.inf
    for t in np.arange(0.1, 4.01, 0.05):
        simulator.AdvanceTo(t)
        p = hand.CalcPoseInWorld(plant.GetMyContextFromRoot(context)).translation()
        assert X.inverse().multiply(p)[1] < 0.05  # the hand stays on the person's right
        nearest = min(nearest, np.min(np.linalg.norm(cubes - p, axis=1)))
    assert nearest < 0.03  # it came to a cube to grasp it


def test_a_right_hand_in_the_left_handed_scene_is_told_to_mirror_the_scene():
    with pytest.raises(ScenarioError, match="mirror scene.box_xy and scene.cube_region"):
        load_scenario(REPO / "scenarios/intent.yaml", ["human.hand=right"])
