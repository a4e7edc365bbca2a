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
    closing_speed,
    protective_distance,
    speed_bound,
    stopping_distance,
    stopping_time,
)

# T_r 0.1 s, braking after 0.02 s at 1 m/s / 0.25 s = 4 m/s^2, C + Z_d + Z_r = 0.08 m; the
# approach speed extrapolated over 0.15 s with the measured acceleration only.
P = SeparationParameters(
    reaction_time=0.1,
    braking_delay=0.02,
    braking_time=0.25,
    top_speed=1.0,
    intrusion=0.05,
    tracking_uncertainty=0.01,
    robot_uncertainty=0.02,
    slowdown_band=0.1,
    acceleration_horizon=0.15,
    presumed_acceleration=0.0,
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


def test_protective_distance_of_a_stop_under_way_has_only_its_rest():
    # Robot at 0.8 m/s, hand at 0.5 m/s; T_r + t_b = 0.12 s, braking 0.8 / 4 = 0.2 s.
    # 0.05 s into the stop: 0.07 s of reaction and delay left, S_h = 0.5 (0.07 + 0.2) = 0.135,
    # S_r = 0.8 * 0.07 = 0.056, S_s = 0.64 / 8 = 0.08.
    assert protective_distance(0.5, 0.8, P, elapsed=0.05) == pytest.approx(
        0.135 + 0.056 + 0.08 + 0.08
    )
    # Once the reaction and delay have passed only the braking is left: S_h = 0.5 * 0.2.
    for e in (0.12, 0.3):
        assert protective_distance(0.5, 0.8, P, elapsed=e) == pytest.approx(0.1 + 0.08 + 0.08)
    # No stop under way (elapsed 0) is the full S_p; a stopped robot leaves C + Z_d + Z_r plus
    # the hand over the rest of the delay.
    assert protective_distance(0.5, 0.8, P, elapsed=0.0) == protective_distance(0.5, 0.8, P)
    assert protective_distance(1.0, 0.0, P, elapsed=0.1) == pytest.approx(0.02 + 0.08)


def test_speed_bound_extrapolates_the_approach_over_the_horizon_up_to_iso_13855s_hand_speed():
    q = dc.replace(P, acceleration_horizon=0.15)
    assert speed_bound(0.5, 4.0, q) == pytest.approx(0.5 + 0.6)  # speeding up at 4 m/s^2
    assert speed_bound(0.5, -4.0, q) == pytest.approx(0.5)  # slowing down: the measured speed
    assert speed_bound(1.5, 10.0, q) == pytest.approx(2.0)  # raised to 2 m/s at most
    assert speed_bound(2.5, 10.0, q) == pytest.approx(2.5)  # a faster measured speed is kept
    assert speed_bound(-1.0, 0.0, q) == 0.0  # moving away
    assert speed_bound(0.2, 0.0, dc.replace(q, assumed_approach_speed=1.6)) == 1.6
    # A presumed 3 m/s^2 for an arm: a still hand counts as starting at 3 * 0.15 = 0.45 m/s;
    # a measured larger acceleration wins; the trunk (no limb) gets only the measured one.
    r = dc.replace(q, presumed_acceleration=3.0)
    assert speed_bound(0.0, 0.0, r) == pytest.approx(0.45)
    assert speed_bound(0.1, 6.0, r) == pytest.approx(0.1 + 0.9)
    assert speed_bound(0.0, 0.0, r, limb=False) == 0.0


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


def test_closing_speed_is_the_signed_component_towards_the_robot():
    n = np.array([1.0, 0.0, 0.0])
    assert closing_speed(np.array([0.6, 0.8, 0.0]), n) == pytest.approx(0.6)
    assert closing_speed(np.array([-0.6, 0.8, 0.0]), n) == pytest.approx(-0.6)
    assert max(closing_speed(np.array([-0.6, 0.8, 0.0]), n), 0.0) == 0.0  # moving away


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

    def __init__(self, params=P, limbs=None):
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
                [self.bodies[0]],
                [self.bodies[1]],
                scene_graph.model_inspector(),
                (self.bodies[1][1], np.zeros(3)),
                params,
                limbs=limbs,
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
        self.context.SetTime(self.context.get_time() + 0.01)  # the next tick's time

    def out(self, name):
        return self.monitor.GetOutputPort(name).Eval(self.mc)[0]


def test_monitor_measures_surfaces_and_slows_a_fast_robot_near_a_still_person():
    s = Spheres()
    other = s.monitor.CreateDefaultContext()
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_robot=[0.0, 1.0, 0.0])  # robot passing by
    s.tick()
    assert s.out("separation") == pytest.approx(0.4)  # 0.5 between centres less two radii
    assert s.out("protective_distance") == pytest.approx(protective_distance(0.0, 1.0, P))
    # The decision looks one 10 ms period ahead: the robot closes 0.01 m meanwhile.
    assert s.out("speed_scale") == pytest.approx(allowed_speed(0.4 - 0.01, 0.0, P))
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
        assert scale == (expected if expected is not None else allowed_speed(0.4, 0.0, P))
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
    # Faster than the stop it was told 0.01 s ago: that stop is under way.
    assert s.out("protective_distance") == pytest.approx(protective_distance(1.0, 0.5, P, 0.01))


def test_a_stop_under_way_is_checked_against_what_is_left_of_it():
    s = Spheres()
    speed = s.monitor.GetInputPort("robot_speed")
    # Robot commanded at 0.8 m/s, the person approaching at 0.5 m/s, 0.4 m apart: the full
    # S_p, 0.5 (0.12 + 0.2) + 0.8 * 0.12 + 0.08 + 0.08 = 0.416 m, does not fit: a violation, no
    # braking under way, and the monitor asks for a stop (even a still robot's 0.5 * 0.12 +
    # 0.08 = 0.14 m, looked ahead by (0.5 + 0.8) 0.01 m, fits: a slower speed, not 0).
    speed.FixValue(s.mc, [0.8])
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_person=[0.5, 0, 0])
    s.tick()
    assert s.out("protective_distance") == pytest.approx(0.416)
    log = s.monitor.read(s.mc)
    assert (log.violations, log.unbraked) == (1, 1)
    asked = s.out("speed_scale")
    assert asked == pytest.approx(allowed_speed(0.4 - 1.3 * 0.01, 0.5, P))
    assert asked < 0.8
    # 0.13 s later (the reaction and delay used up) at 0.3 m/s, 0.2 m apart: what is left is
    # S_h = 0.5 * 0.3 / 4 = 0.0375, S_s = 0.09 / 8 = 0.01125, plus 0.08: it fits, no violation
    # (the full S_p of a new stop, 0.5 * 0.195 + 0.036 + 0.01125 + 0.08 = 0.225 m, would not).
    s.context.SetTime(0.13)
    speed.FixValue(s.mc, [0.3])
    s.place([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], v_person=[0.5, 0, 0])
    s.tick()
    assert s.out("protective_distance") == pytest.approx(0.0375 + 0.01125 + 0.08)
    assert s.monitor.read(s.mc).violations == 1
    assert protective_distance(0.5, 0.3, P) > 0.2
    # The robot slowed to what it is allowed: the request ends, the full S_p applies again.
    speed.FixValue(s.mc, [0.0])
    s.place([0.0, 0.0, 0.0], [2.0, 0.0, 0.0])
    s.tick()
    speed.FixValue(s.mc, [0.3])
    s.place([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], v_person=[0.5, 0, 0])
    s.tick()
    assert s.out("protective_distance") == pytest.approx(protective_distance(0.5, 0.3, P))
    log = s.monitor.read(s.mc)
    assert (log.violations, log.unbraked) == (2, 2)


def test_a_robot_faster_than_its_last_cap_is_braking_since_that_decision():
    s = Spheres()
    speed = s.monitor.GetInputPort("robot_speed")
    # At rest, the person 0.1 m away coming at 0.5 m/s: not even a still robot's S_p fits, so
    # the monitor asks for a stop; nothing is braking (the robot is at rest).
    speed.FixValue(s.mc, [0.0])
    s.place([0.0, 0.0, 0.0], [0.2, 0.0, 0.0], v_person=[0.5, 0, 0])
    s.tick()
    assert s.out("speed_scale") == 0.0
    # A period later the robot moves at 0.05 m/s on the cap it had before (it acts on the stop
    # now): braking since the last decision, 0.01 s ago, so 0.11 s of the 0.12 s reaction and
    # delay are left: 0.5 (0.11 + 0.0125) + 0.05 * 0.11 + 0.05^2 / 8 + 0.08 = 0.147 m fits the
    # 0.15 m (a new stop's 0.153 m would not).
    speed.FixValue(s.mc, [0.05])
    s.place([0.0, 0.0, 0.0], [0.25, 0.0, 0.0], v_person=[0.5, 0, 0])
    s.tick()
    assert s.out("protective_distance") == pytest.approx(0.1470625)
    assert protective_distance(0.5, 0.05, P) > 0.15
    assert s.monitor.read(s.mc).violations == 0


def test_a_hand_speeding_up_is_met_with_its_extrapolated_speed():
    s = Spheres()
    s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.0])
    s.place([0.0, 0.0, 0.0], [0.6, 0.0, 0.0], v_person=[0.5, 0, 0])
    s.tick()  # 0.5 m apart, no earlier speed: the measured 0.5 m/s
    assert s.out("speed_scale") == pytest.approx(allowed_speed(0.5 - 0.005, 0.5, P))
    s.place([0.0, 0.0, 0.0], [0.6, 0.0, 0.0], v_person=[0.54, 0, 0])
    s.tick()  # 4 m/s^2 over 0.15 s: sized for 0.54 + 0.6 = 1.14 m/s
    assert s.out("speed_scale") == pytest.approx(allowed_speed(0.5 - 0.0114, 1.14, P))
    assert s.out("speed_scale") < allowed_speed(0.5 - 0.0054, 0.54, P)


def test_a_body_part_slowing_as_it_moves_away_is_met_as_turning_back():
    # A trunk (no presumed start) moving away at 0.40 then 0.39 m/s: its approach speed is 0
    # both times, but its signed approach speed rises at 1 m/s^2, sized for 0.15 m/s.
    s = Spheres(limbs=[False])
    s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.0])
    for v, v_b in [(-0.40, 0.0), (-0.39, 0.15)]:
        s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_person=[v, 0, 0])  # 0.4 m apart
        s.tick()
        assert s.out("speed_scale") == pytest.approx(allowed_speed(0.4 - v_b * 0.01, v_b, P))
    assert s.out("speed_scale") < allowed_speed(0.4, 0.0, P) < 1.0
    s.place([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], v_person=[-0.45, 0, 0])
    s.tick()  # speeding up away: nothing to extrapolate
    assert s.out("speed_scale") == pytest.approx(allowed_speed(0.4, 0.0, P))


def test_a_still_arm_is_presumed_to_start_a_trunk_is_not():
    q = dc.replace(P, presumed_acceleration=3.0)  # a still arm: sized for 0.45 m/s
    for limbs, v_b in [([True], 0.45), ([False], 0.0)]:
        s = Spheres(q, limbs)
        s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.0])
        s.place([0.0, 0.0, 0.0], [0.35, 0.0, 0.0])  # 0.25 m apart, both still
        s.tick()
        assert s.out("speed_scale") == pytest.approx(allowed_speed(0.25 - v_b * 0.01, v_b, q))
        # The violation check takes the measured speed (0): the still robot's 0.08 m.
        assert s.out("protective_distance") == pytest.approx(0.08)
    with pytest.raises(ValueError, match="one limb flag per person geometry"):
        Spheres(q, [True, False])


def test_near_the_robot_an_arm_moving_past_is_sized_for_its_whole_speed():
    # Still robot: a hand at ISO 13855's 2 m/s needs 2 (0.1 + 0.02) + 0.08 = 0.32 m. The person
    # moves past the robot (across the line between them) at 1 m/s: towards it, 0 m/s.
    q = dc.replace(P, presumed_acceleration=3.0)  # a still arm's start: 0.45 m/s towards it
    cases = [(P, [True], 0.25, 1.0), (P, [True], 0.4, 0.0), (P, [False], 0.25, 1.0)]
    cases += [(q, [True], 0.25, 1.0), (q, [True], 0.4, 0.45), (q, [False], 0.4, 0.0)]
    for params, limbs, gap, v_b in cases:
        s = Spheres(params, limbs)
        s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.0])
        s.place([0.0, 0.0, 0.0], [gap + 0.1, 0.0, 0.0], v_person=[0.0, 1.0, 0.0])
        s.tick()
        # Inside 0.32 m a body part may turn its 1 m/s towards the robot within the stop (an
        # arm's presumed start is not added to it); outside, its speed towards the robot (for
        # an arm at least the presumed start) counts.
        expected = allowed_speed(gap - v_b * 0.01, v_b, params)
        assert s.out("speed_scale") == pytest.approx(expected)
        assert s.out("protective_distance") == pytest.approx(0.08)  # the check: towards it
    # Speeding up past it (1 to 1.04 m/s in 0.01 s, 4 m/s^2 over 0.15 s): 1.04 + 0.6 m/s.
    s = Spheres()
    s.monitor.GetInputPort("robot_speed").FixValue(s.mc, [0.0])
    s.place([0.0, 0.0, 0.0], [0.41, 0.0, 0.0], v_person=[0.0, 1.0, 0.0])
    s.tick()
    s.place([0.0, 0.0, 0.0], [0.41, 0.0, 0.0], v_person=[0.0, 1.04, 0.0])
    s.tick()
    assert s.out("speed_scale") == pytest.approx(allowed_speed(0.31 - 1.64 * 0.01, 1.64, P))
    assert 0.0 < s.out("speed_scale") < allowed_speed(0.31 - 0.0104, 1.04, P)


def test_the_pruning_bounds_over_arrays_equal_the_scalar_rule():
    from systems.safety_monitor import _allowed_speed_array, _speed_bound_array

    rng = np.random.default_rng(0)
    q = dc.replace(P, presumed_acceleration=3.0, assumed_approach_speed=0.1)
    v, rate = rng.uniform(-0.5, 2.5, 50), rng.uniform(-20.0, 20.0, 50)
    limb = rng.uniform(size=50) < 0.5
    sep = rng.uniform(-0.1, 1.5, 50)
    bound = _speed_bound_array(v, rate, limb, q)
    allowed = _allowed_speed_array(sep, v, q)
    for k in range(50):
        assert bound[k] == pytest.approx(speed_bound(v[k], rate[k], q, bool(limb[k])))
        assert allowed[k] == pytest.approx(allowed_speed(sep[k], v[k], q))
