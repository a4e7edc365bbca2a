"""The robot side's parameters come from the scenario (diagrams/adapters.py), and the systems'
own defaults equal what the adapter gives for the default scenario."""

import inspect

import pytest

from diagrams import adapters
from diagrams.scenario import (
    Hold,
    Intent,
    Oracle,
    PhaseOnly,
    RobotConfig,
    Scenario,
    SoloRobot,
    SupervisorConfig,
    TurnTaking,
)
from models.scene_models import BOX_WALL
from systems import rates
from systems.anticipation_supervisor import AnticipationSupervisor, SupervisorParams
from systems.packing_task import BoxRegion
from systems.solo_robot_supervisor import SoloRobotSupervisor
from systems.ur5e_differential_ik import MotionLimits, Ur5eDifferentialIk


def _with(method) -> Scenario:
    return Scenario(supervisor=SupervisorConfig(method=method))


def _default(function, name):
    return inspect.signature(function).parameters[name].default


def test_supervisor_defaults_are_the_default_intent_and_turn_taking_methods():
    assert adapters.supervisor_params(_with(Intent())) == SupervisorParams()
    assert adapters.supervisor_params(_with(TurnTaking())) == SupervisorParams(method="turn_taking")


def test_supervisor_parameters_follow_the_scenario_method_and_the_cube_size():
    scenario = _with(Intent(threshold=0.08, likely_threshold=0.3, max_attempts=2))
    scenario.scene.cube_size = 0.05
    prm = adapters.supervisor_params(scenario)
    assert (prm.method, prm.threshold, prm.likely_threshold) == ("intent", 0.08, 0.3)
    assert prm.max_attempts == 2 and prm.rest_z == pytest.approx(0.025)
    turn = adapters.supervisor_params(_with(TurnTaking(idle_patience=2.5, max_attempts=4)))
    assert (turn.method, turn.idle_patience, turn.max_attempts) == ("turn_taking", 2.5, 4)
    with pytest.raises(
        ValueError, match="not a TurnTaking, Intent, PhaseOnly or Oracle method: Hold"
    ):
        adapters.supervisor_params(_with(Hold()))


def test_phase_only_and_oracle_run_the_intent_rules_with_their_own_fields():
    assert adapters.supervisor_params(_with(PhaseOnly())) == SupervisorParams()
    assert adapters.supervisor_params(_with(Oracle())) == SupervisorParams()
    prm = adapters.supervisor_params(_with(Oracle(threshold=0.1, strict_box_gate=True)))
    assert (prm.method, prm.threshold, prm.strict_box_gate) == ("intent", 0.1, True)
    assert adapters.supervisor_params(_with(PhaseOnly(idle_patience=2.0))).idle_patience == 2.0


def test_motion_limits_defaults_are_the_default_robot():
    assert adapters.motion_limits(Scenario()) == MotionLimits()
    scenario = Scenario()
    scenario.robot.tcp_speed, scenario.robot.release_dwell = 0.5, 0.3
    limits = adapters.motion_limits(scenario)
    assert (limits.tcp_speed, limits.release_dwell) == (0.5, 0.3)
    assert limits.tcp_acceleration == RobotConfig().tcp_acceleration


def test_box_region_is_the_scenes_box():
    scenario = Scenario()
    scenario.scene.box_xy = [0.1, 0.2]
    scenario.scene.box_inner_size = [0.2, 0.24, 0.1]
    assert adapters.box_region(scenario) == BoxRegion(
        center=(0.1, 0.2), yaw=0.0, inner_size=(0.2, 0.24), floor_z=BOX_WALL, rim_z=0.1 + BOX_WALL
    )


def test_controller_and_supervisor_periods_and_attempts_default_to_the_scenarios():
    period = RobotConfig().control_period
    assert rates.CONTROL_PERIOD == period
    assert _default(Ur5eDifferentialIk.__init__, "control_period") == period
    assert _default(AnticipationSupervisor.__init__, "period") == period
    assert _default(SoloRobotSupervisor.__init__, "period") == period
    assert _default(SoloRobotSupervisor.__init__, "max_attempts") == SoloRobot().max_attempts
