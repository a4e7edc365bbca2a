"""The one adapter from a :class:`diagrams.scenario.Scenario` to the systems' parameters.

The scenario dataclasses own every default. Each function here reads a scenario (or one of its
sections) and fills one system's parameter class, so that the LeafSystems and the offline tools
(``hrc predict``, ``hrc evaluate-intent``) are configured the same way. The systems' own
parameter classes carry no default that disagrees (tests/test_adapters_*.py).
"""

from __future__ import annotations

from diagrams.scenario import Intent, Scenario, TurnTaking
from diagrams.scene_models import BOX_WALL
from systems.anticipation_supervisor import INTENT, TURN_TAKING, SupervisorParams
from systems.packing_task import BoxRegion
from systems.ur5e_differential_ik import MotionLimits

# ---------------------------------------------------------------------------------------------
# Estimator, priors and onset
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Robot controller and supervisors
# ---------------------------------------------------------------------------------------------


def box_region(scenario: Scenario) -> BoxRegion:
    """The box of the scenario's scene (inner footprint, floor and rim heights)."""
    return BoxRegion.from_scene(scenario.scene, BOX_WALL)


def motion_limits(scenario: Scenario) -> MotionLimits:
    """How the robot moves: the ``robot`` section's speeds and the gripper's dwells."""
    robot = scenario.robot
    return MotionLimits(
        tcp_speed=robot.tcp_speed,
        tcp_acceleration=robot.tcp_acceleration,
        grasp_dwell=robot.grasp_dwell,
        release_dwell=robot.release_dwell,
    )


def supervisor_params(scenario: Scenario) -> SupervisorParams:
    """The anticipation supervisor's parameters from the scenario's ``TurnTaking`` or ``Intent``
    method; a cube rests with its centre at half its edge length."""
    method = scenario.supervisor.method
    common = dict(max_attempts=method.max_attempts, rest_z=scenario.scene.cube_size / 2)
    if isinstance(method, TurnTaking):
        return SupervisorParams(method=TURN_TAKING, idle_patience=method.idle_patience, **common)
    if isinstance(method, Intent):
        return SupervisorParams(
            method=INTENT,
            threshold=method.threshold,
            likely_threshold=method.likely_threshold,
            conflict_distance=method.conflict_distance,
            idle_patience=method.idle_patience,
            **common,
        )
    raise ValueError(f"not a TurnTaking or Intent method: {type(method).__name__}")


# ---------------------------------------------------------------------------------------------
# Person, perception, segmenter and safety
# ---------------------------------------------------------------------------------------------
