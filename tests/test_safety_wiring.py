"""The safety monitor in the collaboration Diagram: it watches every proximity geometry of the
person against every one of the robot's, and its pruned nearest pairs are SceneGraph's own
minima over all pairs."""

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Cylinder, Sphere

from diagrams.collaboration import MakeCollaborationDiagram
from diagrams.experiment import run_scenario
from diagrams.scenario import load_scenario
from systems.safety_monitor import bounding_radius


def test_bounding_radius_of_each_shape():
    assert bounding_radius(Sphere(0.1)) == 0.1
    assert bounding_radius(Box(0.2, 0.4, 0.4)) == pytest.approx(0.3)
    assert bounding_radius(Capsule(0.05, 0.3)) == pytest.approx(0.2)
    assert bounding_radius(Cylinder(0.3, 0.8)) == pytest.approx(0.5)


def test_monitor_sees_the_whole_body_and_its_pruned_minima_are_scene_graphs():
    scenario = run_scenario(load_scenario("scenarios/default.yaml"), "turn_taking", 0)
    built = MakeCollaborationDiagram(scenario)
    monitor = built.diagram.GetSubsystemByName("safety_monitor")
    context = built.diagram.CreateDefaultContext()
    mc = monitor.GetMyContextFromRoot(context)
    query = monitor.GetInputPort("query_object").Eval(mc)
    inspector = query.inspector()
    names = sorted(inspector.GetName(g) for g, _ in monitor._person)
    assert names == [
        f"human::{n}" for n in ("chest", "forearm", "hand", "head", "neck", "pelvis", "upper_arm")
    ]
    assert len(monitor._robot) == 14  # the UR5e's 9 link pieces and the gripper's 5
    pairs = zip(monitor._person, monitor._limbs, strict=True)
    limbs = sorted(inspector.GetName(g) for (g, _), a in pairs if a)
    assert limbs == ["human::forearm", "human::hand", "human::upper_arm"]
    plant = built.plant
    pc = plant.GetMyContextFromRoot(context)
    rng = np.random.default_rng(3)
    q0 = plant.GetPositions(pc, built.scene.ur5e)
    for _ in range(5):  # postures reaching towards the person, and the default one
        plant.SetPositions(pc, built.scene.ur5e, q0 + rng.uniform(-0.8, 0.8, 6))
        query = monitor.GetInputPort("query_object").Eval(mc)
        for (d, _, n), (g, _) in zip(monitor.nearest(query), monitor._person, strict=True):
            brute = min(
                query.ComputeSignedDistancePairClosestPoints(g, r).distance
                for r, _ in monitor._robot
            )
            assert d == pytest.approx(brute, abs=1e-12)
            assert np.linalg.norm(n) == pytest.approx(1.0)
        # The update's own pruned loop over the pairs finds the same minimum.
        everything = min(
            query.ComputeSignedDistancePairClosestPoints(g, r).distance
            for g, _ in monitor._person
            for r, _ in monitor._robot
        )
        state = monitor.EvalUniquePeriodicDiscreteUpdate(mc).get_vector(0).value()
        assert state[1] == pytest.approx(everything, abs=1e-12)  # the separation
