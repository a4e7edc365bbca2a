"""The one adapter from a :class:`diagrams.scenario.Scenario` to the systems' parameters.

The scenario dataclasses own every default. Each function here reads a scenario (or one of its
sections) and fills one system's parameter class, so that the LeafSystems and the offline tools
(``hrc predict``, ``hrc evaluate-intent``) are configured the same way. The systems' own
parameter classes carry no default that disagrees (tests/test_adapters_*.py).
"""

from __future__ import annotations

import dataclasses as dc

from diagrams.scenario import Intent, Scenario, TurnTaking
from models.scene_models import BOX_WALL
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


# The anticipation supervisor's rule for each scenario method it runs.
_SUPERVISOR_RULES = {TurnTaking: TURN_TAKING, Intent: INTENT}


def supervisor_params(scenario: Scenario) -> SupervisorParams:
    """The anticipation supervisor's parameters from the scenario's ``TurnTaking`` or ``Intent``
    method (each of its fields is the parameter of that name); a cube rests with its centre at
    half its edge length."""
    method = scenario.supervisor.method
    rule = _SUPERVISOR_RULES.get(type(method))
    if rule is None:
        raise ValueError(f"not a TurnTaking or Intent method: {type(method).__name__}")
    return SupervisorParams(method=rule, rest_z=scenario.scene.cube_size / 2, **dc.asdict(method))


# ---------------------------------------------------------------------------------------------
# Person, perception, segmenter and safety
# ---------------------------------------------------------------------------------------------
