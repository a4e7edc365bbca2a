"""The logger's same-cube and box conflicts on a fixed-input Context: a human commitment before
the robot's reach counts once per robot cycle, a commitment after it does not, the proximity
episode of the same cycle is not counted twice, and a box overlap counts once."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator

from systems import packing_task as task
from systems.task_logger import TaskLogger

BOX = task.BoxRegion(
    center=(0.0, 0.5), yaw=0.0, inner_size=(0.26, 0.26), floor_z=0.008, rim_z=0.108
)
CUBES = np.array([[0.2, 0.0, 0.0225, 0.0], [-0.2, 0.0, 0.0225, 0.0]])
FAR_HAND, FAR_TOOL = [-0.6, 0.0, 0.3], [0.5, 0.0, 0.5]


def test_box_zone_is_the_grown_footprint_up_to_its_height():
    points = np.array(
        [
            [0.0, 0.5, 0.05],
            [0.0, 0.5 + 0.13 + 0.07, 0.2],  # inside the 8 cm margin
            [0.0, 0.5 + 0.13 + 0.09, 0.2],  # beyond it
            [0.13 + 0.07, 0.5, 0.29],
            [0.0, 0.5, 0.31],  # above 30 cm
        ]
    )
    assert [BOX.in_zone(p, 0.08, 0.30) for p in points] == [True, True, False, True, False]
    turned = task.BoxRegion((0.0, 0.5), np.pi / 4, (0.26, 0.26), 0.008, 0.108)
    corner = [0.0, 0.5 + 0.13 * np.sqrt(2) + 0.05, 0.1]  # a corner's tip, grown by 0.08
    assert turned.in_zone(corner, 0.08, 0.3)
    assert not BOX.in_zone(corner, 0.08, 0.3)


class LoggerRun:
    """The logger alone: a 'hand' body and a two-frame robot (base, tool), fixed inputs that the
    test changes between steps."""

    def __init__(self, connect_commitment: bool = True):
        plant = MultibodyPlant(0.0)
        inertia = SpatialInertia.SolidCubeWithDensity(1000.0, 0.05)
        hand, base, tool = (plant.AddRigidBody(n, inertia) for n in ("hand", "base", "tool"))
        plant.Finalize()
        self.logger = TaskLogger(
            2, BOX, hand.body_frame(), [base.body_frame(), tool.body_frame()], period=0.01
        )
        self.context = self.logger.CreateDefaultContext()
        self.connect = connect_commitment
        self.human = task.idle_status()
        self.robot = task.idle_status()
        self.committed = -1
        self.hand, self.tool = FAR_HAND, FAR_TOOL
        self._fix()
        self.simulator = Simulator(self.logger, self.context)
        self.simulator.Initialize()

    def _fix(self):
        port = self.logger.GetInputPort
        port("robot_status").FixValue(self.context, self.robot)
        port("human_status").FixValue(self.context, self.human)
        for agent in ("robot", "human"):
            port(f"{agent}_attached").FixValue(self.context, [-1.0])
        if self.connect:
            port("human_committed").FixValue(self.context, [float(self.committed)])
        port("cube_poses").FixValue(self.context, CUBES.ravel())
        poses = [
            RigidTransform(),
            RigidTransform(self.hand),
            RigidTransform(),
            RigidTransform(self.tool),
        ]
        port("body_poses").FixValue(self.context, AbstractValue.Make(poses))

    def robot_phase(self, phase, cube, t):
        self.robot = np.array([phase, cube, t, 1.0 if phase == task.IDLE else 0.0, -1.0, 0.0])

    def until(self, t):
        self._fix()
        self.simulator.AdvanceTo(t)
        return self.logger.read(self.context)


def _near(cube):
    return (CUBES[cube, :3] + [0.02, 0.0, 0.0]).tolist(), (
        CUBES[cube, :3] - [0.02, 0.0, 0.0]
    ).tolist()


def test_committed_cube_claimed_by_the_robot_counts_once_per_robot_cycle():
    run = LoggerRun()
    run.committed = 0  # the human commits to cube 0 at about 0.1 s
    run.until(0.1)
    run.until(0.2)
    run.robot_phase(task.REACH, 0, 0.2)  # the robot then reaches for it: a conflict
    assert run.until(0.4).conflicts == 1
    run.robot_phase(task.GRASP, 0, 0.4)
    run.hand, run.tool = _near(0)  # both hands at the cube, the same cycle: not counted again
    assert run.until(0.6).conflicts == 1
    run.hand, run.tool = FAR_HAND, FAR_TOOL
    run.robot_phase(task.RETREAT, 0, 0.6)
    run.committed = -1
    run.until(0.8)
    run.robot_phase(task.IDLE, -1, 0.8)
    run.until(1.0)
    run.robot_phase(task.REACH, 1, 1.0)  # a new cycle for cube 1 ...
    run.until(1.1)
    run.committed = 1  # ... which the human commits to only afterwards: not the robot's doing
    assert run.until(1.3).conflicts == 1
    run.robot_phase(task.GRASP, 1, 1.3)
    run.hand, run.tool = _near(1)  # both hands at cube 1 in this cycle: a conflict
    assert run.until(1.5).conflicts == 2
    log = run.until(1.6)
    assert log.conflicts == 2 and log.box_conflicts == 0
    assert [p[0] for p in log.phases["robot"]] == [
        "idle",
        "reach",
        "grasp",
        "retreat",
        "idle",
        "reach",
        "grasp",
    ]


def test_without_a_commitment_input_only_proximity_counts():
    run = LoggerRun(connect_commitment=False)
    run.robot_phase(task.REACH, 0, 0.05)
    assert run.until(0.3).conflicts == 0
    run.hand, run.tool = _near(0)
    assert run.until(0.4).conflicts == 1


def test_box_conflict_counts_each_overlap_of_hand_and_tool_in_the_zone_once():
    run = LoggerRun()
    run.hand = [0.0, 0.45, 0.2]  # the hand over the box
    assert run.until(0.2).box_conflicts == 0
    run.tool = [0.05, 0.55, 0.25]  # the tool joins it: one overlap, however long
    assert run.until(0.5).box_conflicts == 1
    run.tool = [0.05, 0.55, 0.35]  # above the zone
    assert run.until(0.6).box_conflicts == 1
    run.tool = [0.05, 0.55, 0.25]  # back in: a second overlap
    assert run.until(0.8).box_conflicts == 2
    assert run.until(0.9).conflicts == 0


def test_waiting_is_recorded_per_agent_to_within_a_tick():
    run = LoggerRun()
    run.robot = task.agent_status(task.TRANSPORT, 0, 0.1, False, 0.0, False)
    run.until(0.2)
    run.robot = task.agent_status(task.TRANSPORT, 0, 0.1, False, 0.0, True)  # holds, waits
    run.until(0.5)
    run.robot = task.agent_status(task.TRANSPORT, 0, 0.1, False, 0.0, False)
    run.human = task.agent_status(task.GRASP, 1, 0.55, False, 1.0, True)
    log = run.until(0.8)
    # The bit is seen at the logger's next tick (every 10 ms): the intervals to within one.
    ((start, end),) = log.waits["robot"]
    assert start == pytest.approx(0.2, abs=0.011) and end == pytest.approx(0.5, abs=0.011)
    # The person still waits: an open interval ends at the read.
    ((start, end),) = log.waits["human"]
    assert start == pytest.approx(0.5, abs=0.011) and end == pytest.approx(0.8)
    # Waiting does not split a phase: the robot's one transport interval.
    assert [p[0] for p in log.phases["robot"]] == ["transport"]
