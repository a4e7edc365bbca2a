"""Speed and separation monitoring: S_p and the speed scale at given distances and speeds, the
approach speed, and the LeafSystem on a fixed-input Context fed 30 Hz measurements (velocity,
dropouts, a still hand, no hand yet)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia
from pydrake.systems.analysis import Simulator

from systems.rates import OBSERVATION_PERIOD
from systems.safety_monitor import (
    SeparationParameters,
    SpeedSeparationMonitor,
    approach_speed,
    protective_distance,
    speed_scale,
)

P = SeparationParameters(
    reaction_time=0.1, stopping_time=0.15, intrusion=0.05, uncertainty=0.03, slowdown_band=0.10
)
STILL = 1.0 * 0.1 + 1.0 * 0.15 / 2 + 0.05 + 0.03  # v_r T_r + S_s + C + Z = 0.255 m
FRAME = OBSERVATION_PERIOD


def test_protective_distance_adds_the_hand_travel_during_reaction_and_stopping():
    assert protective_distance(0.0, P) == pytest.approx(STILL)
    assert protective_distance(1.0, P) == pytest.approx(STILL + 0.25)  # 1 m/s over 0.25 s
    assert protective_distance(-2.0, P) == pytest.approx(STILL)  # moving away counts as 0
    slow = dc.replace(P, robot_speed=0.5)
    assert protective_distance(0.0, slow) == pytest.approx(0.05 + 0.0375 + 0.08)


def test_speed_scale_is_zero_inside_sp_one_beyond_the_band_and_linear_between():
    sp = protective_distance(1.0, P)  # 0.505 m
    assert speed_scale(0.50, sp, P.slowdown_band) == 0.0
    assert speed_scale(sp + 0.025, sp, P.slowdown_band) == pytest.approx(0.25)
    assert speed_scale(sp + 0.075, sp, P.slowdown_band) == pytest.approx(0.75)
    assert speed_scale(0.70, sp, P.slowdown_band) == 1.0
    assert speed_scale(0.51, sp, 0.0) == 1.0 and speed_scale(0.50, sp, 0.0) == 0.0


def test_approach_speed_is_the_velocity_component_towards_the_nearest_robot_point():
    chain = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    hand = np.array([0.0, 0.5, 0.0])  # nearest point (0, 0, 0)
    sep, v = approach_speed(hand, np.array([0.3, -1.0, 0.0]), chain)
    assert sep == pytest.approx(0.5) and v == pytest.approx(1.0)
    assert approach_speed(hand, np.array([0.0, 1.0, 0.0]), chain)[1] == 0.0
    # Near the corner the last segment is nearest: (0.7, 0.5) -> (1, 0.5), 0.3 m away.
    sep, v = approach_speed(np.array([0.7, 0.5, 0.0]), np.array([2.0, 0.0, 0.0]), chain)
    assert sep == pytest.approx(0.3) and v == pytest.approx(2.0)


def test_parameters_reject_negative_values():
    with pytest.raises(ValueError, match="reaction_time must be >= 0"):
        SeparationParameters(reaction_time=-0.1)
    with pytest.raises(ValueError, match="robot_speed must be >= 0"):
        dc.replace(P, robot_speed=math.nan)


@pytest.fixture(scope="module")
def monitor():
    """A monitor whose robot is the segment (0, 0, 0)-(0.5, 0, 0) on one body."""
    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody("link", SpatialInertia.SolidCubeWithDensity(1000.0, 0.1))
    frames = [
        plant.AddFrame(FixedOffsetFrame(name, body.body_frame(), RigidTransform(p)))
        for name, p in [("a", [0.0, 0.0, 0.0]), ("b", [0.5, 0.0, 0.0])]
    ]
    plant.Finalize()
    return SpeedSeparationMonitor(frames, P)


class Feed:
    """Steps the monitor alone, holding each 30 Hz measurement until the next frame."""

    def __init__(self, monitor):
        self.m = monitor
        self.context = monitor.CreateDefaultContext()
        monitor.GetInputPort("body_poses").FixValue(
            self.context, AbstractValue.Make([RigidTransform(), RigidTransform()])
        )
        self.simulator = Simulator(monitor, self.context)
        self.simulator.Initialize()
        self.frame = 0

    def measure(self, hand):
        self.m.GetInputPort("hand_position").FixValue(self.context, np.asarray(hand, float))
        self.frame += 1
        self.simulator.AdvanceTo(self.frame * FRAME)

    def out(self, name):
        return self.m.GetOutputPort(name).Eval(self.context)[0]


def test_before_any_measurement_nobody_is_there(monitor):
    feed = Feed(monitor)
    for _ in range(3):
        feed.measure([np.nan] * 3)
    assert feed.out("speed_scale") == 1.0 and math.isinf(feed.out("separation"))
    assert feed.out("protective_distance") == pytest.approx(STILL)


def test_an_approaching_hand_slows_then_stops_the_robot_and_a_dropout_holds_it(monitor):
    feed = Feed(monitor)
    other = monitor.CreateDefaultContext()  # a second Context stays untouched
    # The hand comes straight at the segment's middle at 1 m/s: y = 1 - t at frame time t.
    for k in range(12):
        feed.measure([0.25, 1.0 - k * FRAME, 0.0])
    position, velocity = monitor.hand_estimate(feed.context)
    np.testing.assert_allclose(velocity, [0.0, -1.0, 0.0], atol=1e-9)
    y = 1.0 - 11 * FRAME  # the last frame's position: 0.633 m
    assert position[1] == pytest.approx(y)
    assert feed.out("separation") == pytest.approx(y)
    assert feed.out("protective_distance") == pytest.approx(STILL + 0.25)
    assert feed.out("speed_scale") == 1.0  # 0.633 > 0.505 + 0.1
    feed.measure([0.25, 1.0 - 12 * FRAME, 0.0])  # y = 0.6: inside the band
    assert feed.out("speed_scale") == pytest.approx((0.6 - 0.505) / 0.1)
    for k in range(13, 16):
        feed.measure([0.25, 1.0 - k * FRAME, 0.0])  # y = 0.5: inside S_p
    assert feed.out("speed_scale") == 0.0
    # A dropout: the last position and speed are held, so the robot stays stopped.
    for _ in range(5):
        feed.measure([np.nan] * 3)
    assert feed.out("separation") == pytest.approx(0.5)
    assert feed.out("speed_scale") == 0.0
    # The hand is back and still at 0.58 m (no noise): the velocity decays to 0 over 4 frames,
    # S_p falls back to 0.255 m and the robot resumes at full speed.
    for _ in range(8):
        feed.measure([0.25, 0.58, 0.0])
    np.testing.assert_allclose(monitor.hand_estimate(feed.context)[1], 0.0, atol=1e-12)
    assert feed.out("protective_distance") == pytest.approx(STILL)
    assert feed.out("speed_scale") == 1.0
    assert monitor.GetOutputPort("speed_scale").Eval(other)[0] == 1.0
    assert math.isinf(monitor.GetOutputPort("separation").Eval(other)[0])


def test_a_hand_moving_away_needs_only_the_still_hand_distance(monitor):
    feed = Feed(monitor)
    for k in range(4):
        feed.measure([0.25, 0.1 + 2.0 * k * FRAME, 0.0])  # receding at 2 m/s, to 0.3 m
    assert feed.out("protective_distance") == pytest.approx(STILL)
    assert feed.out("speed_scale") == pytest.approx((0.3 - STILL) / 0.1)
