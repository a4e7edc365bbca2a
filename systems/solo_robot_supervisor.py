"""The ``solo_robot`` supervisor: the robot packs every cube, one after another, by itself.

Whenever the robot is idle it sends ``PICK_AND_PLACE`` for the cube outside the box nearest to the
robot's base (in the table plane; ties by index), waits until the robot has accepted that command
(its status names the cube and is no longer done) and finished it (done again), and sends
``NONE`` for one period before choosing the next, so a cube that was not packed can be commanded
again. A cube is given up after ``max_attempts`` commands. When every cube is in the box it
sends ``NONE`` for good. Its commands are those of
:class:`~systems.anticipation_supervisor.AnticipationSupervisor`.

The numerical core is :func:`next_cube`.

.. pydrake_system::
    name: SoloRobotSupervisor
    input_ports:
    - robot_status     (6: the agent status of systems.packing_task)
    - cube_poses       (4 N: per cube [x, y, z, yaw] in world)
    output_ports:
    - task_command     (2: [action, cube])
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems import packing_task as task
from systems.rates import CONTROL_PERIOD

# State: [action, cube, accepted, attempts per cube (N)].
_ACTION, _CUBE, _ACCEPTED = range(3)
_ATTEMPTS = 3


def next_cube(
    poses: np.ndarray,
    in_box: np.ndarray,
    attempts: np.ndarray,
    base_xy: np.ndarray,
    max_attempts: int,
) -> int | None:
    """The cube outside the box nearest ``base_xy`` with attempts left, or None (``poses``:
    rows starting [x, y, ...])."""
    p = np.asarray(poses, dtype=float).reshape(len(in_box), -1)
    candidates = ~np.asarray(in_box, dtype=bool) & (np.asarray(attempts) < max_attempts)
    if not np.any(candidates):
        return None
    distance = np.linalg.norm(p[:, :2] - np.asarray(base_xy), axis=1)
    distance[~candidates] = np.inf
    return int(np.argmin(distance))


class SoloRobotSupervisor(LeafSystem):
    """Sends the robot ``PICK_AND_PLACE`` for one cube at a time until all are in the box.

    Args:
        cube_count: how many cubes ``cube_poses`` holds.
        box: the :class:`~systems.packing_task.BoxRegion`.
        base_xy: the robot base's (x, y) in world; cubes nearest to it go first.
        period: the update period, s (the controller's).
        max_attempts: how many times one cube may be commanded.
    """

    def __init__(
        self,
        cube_count: int,
        box: task.BoxRegion,
        base_xy,
        period: float = CONTROL_PERIOD,
        max_attempts: int = 3,
    ):
        super().__init__()
        self._box = box
        self._base_xy = np.asarray(base_xy, dtype=float)[:2]
        self._max_attempts = max_attempts
        self._status = self.DeclareVectorInputPort("robot_status", task.STATUS_SIZE)
        self._poses = self.DeclareVectorInputPort("cube_poses", 4 * cube_count)
        initial = np.concatenate([[task.NONE, -1.0, 0.0], np.zeros(cube_count)])
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "task_command",
            BasicVector(task.COMMAND_SIZE),
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).value()[:2]
            ),
            {self.discrete_state_ticket(self._state)},
        )

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value().copy()
        status = self._status.Eval(context)
        done = status[task.STATUS_DONE] > 0.5
        if x[_ACTION] == task.PICK_AND_PLACE:
            if not done and int(status[task.STATUS_CUBE]) == int(x[_CUBE]):
                x[_ACCEPTED] = 1.0
            elif done and x[_ACCEPTED] > 0.5:
                x[_ACTION], x[_CUBE], x[_ACCEPTED] = task.NONE, -1.0, 0.0
        elif done:
            poses = self._poses.Eval(context).reshape(-1, 4)
            cube = next_cube(
                poses,
                self._box.contains(poses[:, :3]),
                x[_ATTEMPTS:],
                self._base_xy,
                self._max_attempts,
            )
            if cube is not None:
                x[_ACTION], x[_CUBE], x[_ACCEPTED] = task.PICK_AND_PLACE, cube, 0.0
                x[_ATTEMPTS + cube] += 1
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
