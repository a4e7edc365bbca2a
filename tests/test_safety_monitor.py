"""Speed and separation monitoring: S_p against hand-computed cases (still hand, approaching
hand, robot at speed), the allowed speed that inverts it, the braking model, and the LeafSystem
on two spheres in a SceneGraph (surface distances, per-geometry approach speed, violations, the
category 1 latch, the run's figures)."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from systems.safety_monitor import (
    SeparationParameters,
    SpeedSeparationMonitor,
    allowed_speed,
    approach_speed,
    protective_distance,
    stopping_distance,
    stopping_time,
)

# T_r 0.1 s, braking after 0.02 s at 1 m/s / 0.25 s = 4 m/s^2, C + Z_d + Z_r = 0.08 m.
P = SeparationParameters(
    reaction_time=0.1,
    braking_delay=0.02,
    braking_time=0.25,
    top_speed=1.0,
    intrusion=0.05,
    tracking_uncertainty=0.01,
    robot_uncertainty=0.02,
    slowdown_band=0.1,
)


def test_protective_distance_against_hand_computed_cases():
    # Still hand, still robot: only C + Z_d + Z_r.
    assert protective_distance(0.0, 0.0, P) == pytest.approx(0.08)
    # Still hand, robot at 1 m/s: S_r = 0.1, S_s = 1 * 0.02 + 1 / (2 * 4) = 0.145.
    assert protective_distance(0.0, 1.0, P) == pytest.approx(0.1 + 0.145 + 0.08)
    # Hand approaching at 1 m/s, still robot: S_h = 1 * (0.1 + 0.02).
    assert protective_distance(1.0, 0.0, P) == pytest.approx(0.12 + 0.08)
    # Hand at 0.5 m/s, robot at 0.8 m/s: T_s = 0.02 + 0.2 = 0.22, S_h = 0.5 * 0.32 = 0.16,
    # S_r = 0.08, S_s = 0.016 + 0.08 = 0.096.
    assert protective_distance(0.5, 0.8, P) == pytest.approx(0.16 + 0.08 + 0.096 + 0.08)
    assert protective_distance(-2.0, -1.0, P) == pytest.approx(0.08)  # moving away counts 0


def test_braking_model_time_and_distance():
    assert stopping_time(0.0, P) == pytest.approx(0.02)
    assert stopping_time(1.0, P) == pytest.approx(0.27)
    assert stopping_distance(0.5, P) == pytest.approx(0.5 * 0.02 + 0.25 / 8)
    assert P.deceleration == pytest.approx(4.0)


def test_allowed_speed_is_the_fastest_whose_protective_distance_fits_less_the_band():
    for v_h, d in [(0.0, 0.3), (0.0, 0.4), (0.5, 0.6), (1.2, 0.85)]:
        v = allowed_speed(d, v_h, P)
        assert 0.0 < v < 1.0
        # S_p plus the band at that speed (0.1 m at the top speed 1 m/s) fills the separation.
        assert protective_distance(v_h, v, P) + 0.1 * v == pytest.approx(d)
    assert allowed_speed(0.08, 0.0, P) == 0.0  # not beyond a still robot's S_p: a stop
    assert 0.0 < allowed_speed(0.085, 0.0, P) < 0.05  # just beyond it: a creep
    assert allowed_speed(0.2, 1.0, P) == 0.0  # 1 m/s approach: 0.12 + 0.08
    assert allowed_speed(2.0, 0.0, P) == 1.0  # capped at the top speed
    # Over a lag before braking both keep moving: (v + v_h) lag more.
    v = allowed_speed(0.6, 0.5, P, lag=0.03)
    assert protective_distance(0.5, v, P) + (v + 0.5) * 0.03 + 0.1 * v == pytest.approx(0.6)
    # A slower robot needs less separation, so nearer the person it may still move.
    assert allowed_speed(0.25, 0.0, P) < allowed_speed(0.35, 0.0, P)


def test_approach_speed_is_the_component_towards_the_robot():
    n = np.array([1.0, 0.0, 0.0])
    assert approach_speed(np.array([0.6, 0.8, 0.0]), n) == pytest.approx(0.6)
    assert approach_speed(np.array([-0.6, 0.8, 0.0]), n) == 0.0


def test_parameters_are_checked():
    with pytest.raises(ValueError, match="reaction_time must be >= 0"):
        SeparationParameters(reaction_time=-0.1)
    with pytest.raises(ValueError, match="stop_category must be 1 or 2"):
        dc.replace(P, stop_category=0)
    with pytest.raises(ValueError, match="braking_time and top_speed must be > 0"):
        dc.replace(P, braking_time=0.0)


class Spheres:
    """A person sphere (r 0.05 m) at the origin and a robot sphere (r 0.05 m) at x = 0.5 m,
    two free bodies in one SceneGraph; the monitor's updates are applied by hand."""

    def __init__(self, params=P):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        inertia = SpatialInertia.SolidSphereWithDensity(1000.0, 0.05)
        self.bodies = []
        for name in ("person", "robot"):
            body = plant.AddRigidBody(name, inertia)
            g = plant.RegisterCollisionGeometry(
                body, RigidTransform(), Sphere(0.05), name, CoulombFriction(1.0, 1.0)
            )
            self.bodies.append((g, body.index()))
        plant.Finalize()
        self.plant = plant
        self.monitor = builder.AddSystem(
            SpeedSeparationMonitor(
                [self.bodies[0]], [self.bodies[1]], (self.bodies[1][1], np.zeros(3)), params
            )
        )
        builder.Connect(scene_graph.get_query_output_port(), self.monitor.get_input_port(0))
        builder.Connect(plant.get_body_poses_output_port(), self.monitor.get_input_port(1))
        builder.Connect(
            plant.get_body_spatial_velocities_output_port(), self.monitor.get_input_port(2)
        )
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.pc = plant.GetMyContextFromRoot(self.context)
        self.mc = self.monitor.GetMyContextFromRoot(self.context)
        self.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0])

    def place(self, person, robot, v_person=(0.0, 0.0, 0.0), v_robot=(0.0, 0.0, 0.0)):
        for (_, index), p, v in [(self.bodies[0], person, v_person), (self.bodies[1], robot, v_robot)]:  # fmt: skip
            body = self.plant.get_body(index)
            self.plant.SetFreeBodyPose(self.pc, body, RigidTransform(p))
            self.plant.SetFreeBodySpatialVelocity(
                self.pc, body, SpatialVelocity(np.zeros(3), np.asarray(v, float))
            )

    def tick(self):
        values = self.monitor.EvalUniquePeriodicDiscreteUpdate(self.mc)
        self.mc.SetDiscreteState(values)

    def out(self, name):
        return self.monitor.GetOutputPort(name).Eval(self.mc)[0]


def test_monitor_measures_surfaces_and_slows_a_fast_robot_near_a_still_person():
    s = Spheres()
    other = s.monitor.CreateDefaultContext()
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_robot=[0.0, 1.0, 0.0])  # robot passing by
    s.tick()
    assert s.out("separation") == pytest.approx(0.4)  # 0.5 between centres less two radii
    assert s.out("protective_distance") == pytest.approx(protective_distance(0.0, 1.0, P))
    lag = 0.01 + P.braking_delay  # the monitor's period and the braking delay
    assert s.out("speed_scale") == pytest.approx(allowed_speed(0.4, 0.0, P, lag))
    assert 0.0 < s.out("speed_scale") < 1.0
    log = s.monitor.read(s.mc)
    assert (log.violations, log.ticks, log.slowed_share, log.stopped_share) == (0, 1, 1.0, 0.0)
    assert log.min_separation == log.min_moving_separation == pytest.approx(0.4)
    assert s.monitor.GetOutputPort("speed_scale").Eval(other)[0] == 1.0  # untouched Context


def test_an_approaching_person_stops_the_robot_and_counts_a_violation_while_it_moves():
    s = Spheres()
    # The person comes at the robot at 3 m/s: S_p = 3 (0.1 + 0.27) + 0.325 = 1.435 m > 0.4 m,
    # and even a still robot's, 3 (0.1 + 0.02) + 0.08 = 0.44 m, does not fit: a stop.
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_person=[3.0, 0.0, 0.0], v_robot=[0, 1.0, 0])
    s.tick()
    assert s.out("protective_distance") == pytest.approx(1.435)
    assert s.out("speed_scale") == 0.0
    # The robot at rest: nearer than S_p is no violation.
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_person=[3.0, 0.0, 0.0])
    s.tick()
    # Moving away, the person needs only the still person's distance.
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_person=[-3.0, 0.0, 0.0])
    s.tick()
    assert s.out("protective_distance") == pytest.approx(0.08)
    log = s.monitor.read(s.mc)
    assert (log.violations, log.unbraked, log.ticks) == (1, 1, 3)  # nothing had slowed it
    assert log.stopped_share == pytest.approx(2 / 3)


def test_category_1_resumes_only_at_full_clearance_category_2_at_once():
    for category, expected in [(1, 0.0), (2, None)]:
        s = Spheres(dc.replace(P, stop_category=category))
        s.place([0.0, 0.0, 0.0], [0.18, 0.0, 0.0])  # 0.08 m apart, a still robot's S_p: a stop
        s.tick()
        assert s.out("speed_scale") == 0.0
        s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0])  # 0.4 m: some speed allowed again
        s.tick()
        scale = s.out("speed_scale")
        lag = 0.01 + P.braking_delay
        assert scale == (expected if expected is not None else allowed_speed(0.4, 0.0, P, lag))
        s.place([0.0, 0.0, 0.0], [2.0, 0.0, 0.0])  # far: full speed, the latch released
        s.tick()
        assert s.out("speed_scale") == 1.0


def test_the_commanded_speed_is_the_robots_own_motion_a_pushed_robot_is_not_moving():
    s = Spheres()
    s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.0])  # commanded to rest
    # The person pushes into the robot (penetration), which moves at 1 m/s under the push.
    s.place([0.0, 0.0, 0.0], [0.09, 0.0, 0.0], v_person=[1.0, 0, 0], v_robot=[1.0, 0, 0])
    s.tick()
    log = s.monitor.read(s.mc)
    assert log.min_separation == pytest.approx(-0.01)
    assert log.violations == 0 and log.min_moving_separation is None
    assert s.out("speed_scale") == 0.0
    s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.5])  # now it is commanded to move
    s.tick()
    assert s.monitor.read(s.mc).violations == 1
    assert s.out("protective_distance") == pytest.approx(protective_distance(1.0, 0.5, P))
