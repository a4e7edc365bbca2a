"""The task logger: both agents' ground-truth phase intervals, the cubes resting in the box, the
end of the run, and the safety figures the paper only claims.

Each agent (``robot``, ``human``) publishes the status vector of :mod:`systems.packing_task`,
whose ``phase_start`` entry is the exact time its current phase began; the logger closes the
previous interval at that time, so intervals are exact whatever the logger's period. A cube
rests in the box when its centre lies over the box's inner footprint and below the rim, nobody
holds it (the attachment says), and it moved slower than ``rest_speed`` since the last tick
(its displacement over the period: contact jitter in a stack does not count as motion); it rests
since the first logger tick of an unbroken run of such ticks.

The run is finished when every cube rests in the box and both agents are idle at home (their
status says ``done``): ``finish_time`` is the latest of the agents' idle starts (the end of the
last retreat) and the cubes' rest times; ``T`` runs from the first motion of either agent (the
first non-idle phase start) to ``finish_time``. A run that never finishes is a timeout, a failure.

Safety figures, sampled every period: ``min_separation``, the smallest distance from the human's
hand point to the robot's link-axis polyline (the origins of its links from the shoulder out,
then the gripper's tcp), m, or None without a human; ``conflicts``, same-cube conflicts
(as the paper counts them), at most one per robot cycle (a cycle is named by its reach's start): the robot
claims or approaches (its status phase is reach or grasp, its status cube is c) a cube c the
human committed to (``human_committed`` is c, and became c at a logger tick before the robot's
reach began), or both the hand and the tcp come within ``conflict_radius`` of one cube (counted
once per such episode, and not again in a robot cycle already counted); ``box_conflicts``, the
number of times the hand point and the tcp entered the box zone
(:meth:`~systems.packing_task.BoxRegion.in_zone`: the inner footprint grown by
``box_zone_margin``, up to ``box_zone_height`` above the table) together, once per overlap.
An unconnected ``human_committed`` reads as -1 (no commitment).

Waiting (the status's ``waiting`` bit: the robot holding a lifted cube until it may place it,
the person holding a cube while the robot occupies the box) is recorded per agent as intervals
``[start, end]`` sampled at the logger's ticks (so to within one period); it lies inside a phase
interval (the robot's transport, the person's grasp).

All records live in one discrete state vector of fixed capacity (``capacity`` intervals per agent).

.. pydrake_system::
    name: TaskLogger
    input_ports:
    - robot_status              (6)
    - human_status              (6)
    - robot_attached            (1: the cube the attachment holds for the robot, or -1)
    - human_attached            (1)
    - human_committed           (1: the cube the human committed to, or -1; optional)
    - cube_poses                (4 N: per cube [x, y, z, yaw], the true ones)
    - body_poses                (for the hand and the robot's links)
    output_ports:
    - cubes_in_box              (N: 1 where the cube rests in the box)
    - task_finished             (1)
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from systems import packing_task as task
from systems.frame_positions import frame_origin, origin_in_world

AGENTS = ("robot", "human")
(
    _FINISHED,
    _FINISH_TIME,
    _FIRST_MOTION,
    _MIN_SEPARATION,
    _CONFLICTS,
    _CONFLICT_ON,  # both hands near one cube at the last tick
    _COMMIT_CUBE,  # the human's committed cube at the last tick, -1 none
    _COMMIT_TIME,  # the tick it became that cube
    _REACH_START,  # start of the robot's latest reach, -1 before any
    _COUNTED_CYCLE,  # reach start of the robot cycle a conflict was counted in, -2 none
    _BOX_CONFLICTS,
    _BOX_ON,  # both in the box zone at the last tick
) = range(12)
_HEADER = 12
_AGENT_HEADER = 4  # current phase, cube, start, number of closed intervals
_WAIT_HEADER = 3  # waiting now (0/1), since when, number of closed waiting intervals
_NO_SEPARATION = 1e9


def nearest_point_on_polyline(point, vertices) -> np.ndarray:
    """The point of the polyline through ``vertices`` (M >= 2, 3) nearest to ``point`` (3,).

    Plain float arithmetic per segment (a few 3-vectors: numpy's per-call overhead would
    dominate); on a tie the first segment wins, as ``np.argmin``, and so does a NaN distance.
    """
    px, py, pz = point.tolist() if isinstance(point, np.ndarray) else point
    rows = vertices.tolist() if isinstance(vertices, np.ndarray) else vertices
    ax, ay, az = rows[0]
    best, best_d2 = None, math.inf
    for bx, by, bz in rows[1:]:
        abx, aby, abz = bx - ax, by - ay, bz - az
        denom = max(abx * abx + aby * aby + abz * abz, 1e-12)
        s = min(max(((px - ax) * abx + (py - ay) * aby + (pz - az) * abz) / denom, 0.0), 1.0)
        nx, ny, nz = ax + s * abx, ay + s * aby, az + s * abz
        dx, dy, dz = px - nx, py - ny, pz - nz
        d2 = dx * dx + dy * dy + dz * dz
        if best is None or d2 < best_d2 or (d2 != d2 and best_d2 == best_d2):
            best, best_d2 = (nx, ny, nz), d2
        ax, ay, az = bx, by, bz
    return np.array(best)


def point_polyline_distance(point, vertices) -> float:
    """Distance from ``point`` (3,) to the polyline through ``vertices`` (M, 3)."""
    d = np.asarray(point, dtype=float) - nearest_point_on_polyline(point, vertices)
    return math.sqrt(d.dot(d))  # np.linalg.norm's own arithmetic, without its overhead


@dc.dataclass
class TaskLog:
    """What the logger recorded, read from a Context by :meth:`TaskLogger.read`."""

    finished: bool
    T: float | None  # s, from the first motion to the finish; None on a timeout
    first_motion: float | None
    finish_time: float | None
    cubes_in_box: int
    phases: dict[str, list[list]]  # agent -> [[phase name, start, end, cube], ...]
    min_separation: float | None
    conflicts: int
    box_conflicts: int = 0
    waits: dict[str, list[list[float]]] = dc.field(default_factory=dict)  # agent -> [[s, e], ...]


class TaskLogger(LeafSystem):
    """Records phases, cubes at rest in the box, the run's end and the separation figures.

    Args:
        cube_count: how many cubes ``cube_poses`` holds.
        box: the :class:`~systems.packing_task.BoxRegion`.
        hand_frame: the human's hand frame, or None when there is no human.
        robot_frames: frames whose origins, in order, trace the robot's links out to the tcp.
        period: sampling period, s (the controllers').
        rest_speed: a cube slower than this rests, m/s.
        conflict_radius: hand and tcp both this close to one cube is a conflict, m.
        capacity: intervals stored per agent.
        box_zone_margin: the box zone's margin around the inner footprint, m.
        box_zone_height: the box zone's top above the table, m.
    """

    def __init__(
        self,
        cube_count: int,
        box: task.BoxRegion,
        hand_frame=None,
        robot_frames: Sequence = (),
        period: float = 0.01,
        rest_speed: float = 0.02,
        conflict_radius: float = 0.05,
        capacity: int = 400,
        box_zone_margin: float = 0.08,
        box_zone_height: float = 0.30,
    ):
        super().__init__()
        self._box = box
        self._zone = (float(box_zone_margin), float(box_zone_height))
        self._rest_speed = rest_speed
        self._conflict_radius = conflict_radius
        self._capacity = capacity
        self._hand = None if hand_frame is None else frame_origin(hand_frame)
        self._robot = [frame_origin(f) for f in robot_frames]
        n = cube_count
        self._agent_size = _AGENT_HEADER + 4 * capacity
        self._cube_base = _HEADER + len(AGENTS) * self._agent_size
        self._n = n

        self._status_ports = [
            self.DeclareVectorInputPort(f"{agent}_status", task.STATUS_SIZE) for agent in AGENTS
        ]
        self._attached_ports = [
            self.DeclareVectorInputPort(f"{agent}_attached", 1) for agent in AGENTS
        ]
        self._committed = self.DeclareVectorInputPort("human_committed", 1)
        self._cube_poses = self.DeclareVectorInputPort("cube_poses", 4 * n)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._period = period
        # Then per agent its waiting record (_WAIT_HEADER, then [start, end] per interval).
        self._wait_base = self._cube_base + 5 * n
        self._wait_size = _WAIT_HEADER + 2 * capacity
        # Rest flags, rest times, last positions; the waiting records.
        initial = np.zeros(self._wait_base + len(AGENTS) * self._wait_size)
        initial[self._cube_base + 2 * n : self._wait_base] = np.nan
        initial[_FIRST_MOTION] = -1.0
        initial[_MIN_SEPARATION] = _NO_SEPARATION
        initial[_COMMIT_CUBE] = initial[_REACH_START] = -1.0
        initial[_COUNTED_CYCLE] = -2.0
        for k in range(len(AGENTS)):
            initial[_HEADER + k * self._agent_size] = -1.0  # no phase seen yet
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        xd = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "cubes_in_box",
            BasicVector(n),
            lambda c, out: out.SetFromVector(self._x(c)[self._cube_base : self._cube_base + n]),
            xd,
        )
        self.DeclareVectorOutputPort(
            "task_finished",
            BasicVector(1),
            lambda c, out: out.SetAtIndex(0, self._x(c)[_FINISHED]),
            xd,
        )

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def finished(self, context) -> bool:
        """Whether the run has finished (every cube at rest in the box, both agents home)."""
        return bool(self._x(context)[_FINISHED] > 0.5)

    # ----------------------------------------------------------------------------- update
    def _update(self, context, discrete_state):
        x = self._x(context).copy()
        t = context.get_time()
        statuses = [port.Eval(context).tolist() for port in self._status_ports]
        for k, status in enumerate(statuses):
            self._record_phase(x, k, status)
            self._record_wait(x, k, t, status[task.STATUS_WAITING] > 0.5)
        n, base = self._n, self._cube_base
        positions = self._cube_poses.Eval(context).reshape(n, 4)[:, :3]
        last = x[base + 2 * n : base + 5 * n].reshape(n, 3)
        moved = positions - last  # NaN before the first tick: not slow
        slow = np.sqrt(np.sum(moved * moved, axis=1)) / self._period < self._rest_speed
        last[:] = positions
        resting = self._box.contains(positions) & slow
        for port in self._attached_ports:
            held = int(round(port.Eval(context)[0]))
            if 0 <= held < n:
                resting[held] = False
        flags, since = x[base : base + n], x[base + n : base + 2 * n]
        since[resting & (flags < 0.5)] = t
        flags[:] = resting
        self._same_cube_claims(x, t, statuses[0], context)
        if self._hand is not None and self._robot:
            poses = self._poses.Eval(context)
            hand = origin_in_world(poses, self._hand)
            chain = [origin_in_world(poses, d) for d in self._robot]
            x[_MIN_SEPARATION] = min(x[_MIN_SEPARATION], point_polyline_distance(hand, chain))
            both = self._near_one_cube(positions, hand, chain[-1])
            if both and x[_CONFLICT_ON] < 0.5:
                self._count_conflict(x, statuses[0])
            x[_CONFLICT_ON] = 1.0 if both else 0.0
            together = self._box.in_zone(hand, *self._zone) and self._box.in_zone(
                chain[-1], *self._zone
            )
            if together and x[_BOX_ON] < 0.5:
                x[_BOX_CONFLICTS] += 1
            x[_BOX_ON] = 1.0 if together else 0.0
        idle = all(
            s[task.STATUS_DONE] > 0.5 and int(s[task.STATUS_PHASE]) == task.IDLE for s in statuses
        )
        if x[_FINISHED] < 0.5 and idle and n > 0 and bool(np.all(resting)):
            x[_FINISHED] = 1.0
            ends = [s[task.STATUS_PHASE_START] for s in statuses] + list(since)
            x[_FINISH_TIME] = max(ends)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _near_one_cube(self, positions: np.ndarray, hand, tool) -> bool:
        """Whether the hand and the tool both lie within ``conflict_radius`` of one cube.

        Farther apart than two radii (with a margin far above rounding) they cannot: the
        per-cube test runs only when they are close."""
        r2 = self._conflict_radius**2
        dx, dy, dz = hand[0] - tool[0], hand[1] - tool[1], hand[2] - tool[2]
        if dx * dx + dy * dy + dz * dz > 4.0 * r2 * (1.0 + 1e-6):
            return False
        to_hand, to_tool = positions - np.asarray(hand), positions - np.asarray(tool)
        near_hand = np.sum(to_hand * to_hand, axis=1) < r2
        near_tool = np.sum(to_tool * to_tool, axis=1) < r2
        return bool(np.any(near_hand & near_tool))

    def _robot_cycle(self, x, robot_status) -> float:
        """The robot cycle under way, named by its reach's start; -1 while idle."""
        if int(round(robot_status[task.STATUS_PHASE])) == task.IDLE:
            return -1.0
        return float(x[_REACH_START])

    def _count_conflict(self, x, robot_status) -> None:
        """One more same-cube conflict, unless this robot cycle has one already."""
        cycle = self._robot_cycle(x, robot_status)
        if cycle < 0 or cycle != x[_COUNTED_CYCLE]:
            x[_CONFLICTS] += 1
            x[_COUNTED_CYCLE] = cycle

    def _same_cube_claims(self, x, t: float, robot_status, context) -> None:
        """Tracks the human's commitment and counts the robot claiming a committed cube."""
        committed = -1
        if self._committed.HasValue(context):
            committed = int(round(self._committed.Eval(context)[0]))
        if committed != int(x[_COMMIT_CUBE]):
            x[_COMMIT_CUBE], x[_COMMIT_TIME] = committed, t
        phase = int(round(robot_status[task.STATUS_PHASE]))
        if phase == task.REACH:
            x[_REACH_START] = robot_status[task.STATUS_PHASE_START]
        cube = int(round(robot_status[task.STATUS_CUBE]))
        claims = phase in (task.REACH, task.GRASP) and cube >= 0
        if claims and cube == committed and x[_COMMIT_TIME] < x[_REACH_START]:
            if x[_COUNTED_CYCLE] != x[_REACH_START]:
                x[_CONFLICTS] += 1
                x[_COUNTED_CYCLE] = x[_REACH_START]

    def _record_phase(self, x, k: int, status) -> None:
        base = _HEADER + k * self._agent_size
        phase, cube = int(round(status[task.STATUS_PHASE])), int(round(status[task.STATUS_CUBE]))
        start = float(status[task.STATUS_PHASE_START])
        current, current_start = int(x[base]), x[base + 2]
        if current == phase and current_start == start:
            return
        if current >= 0:
            count = int(x[base + 3])
            if count < self._capacity:
                row = base + _AGENT_HEADER + 4 * count
                x[row : row + 4] = [current, current_start, start, x[base + 1]]
                x[base + 3] = count + 1
        x[base : base + 3] = [phase, cube, start]
        if phase != task.IDLE and (x[_FIRST_MOTION] < 0 or start < x[_FIRST_MOTION]):
            x[_FIRST_MOTION] = start

    def _record_wait(self, x, k: int, t: float, waiting: bool) -> None:
        base = self._wait_base + k * self._wait_size
        on = x[base] > 0.5
        if waiting and not on:
            x[base : base + 2] = [1.0, t]
        elif on and not waiting:
            count = int(x[base + 2])
            if count < self._capacity:
                row = base + _WAIT_HEADER + 2 * count
                x[row : row + 2] = [x[base + 1], t]
                x[base + 2] = count + 1
            x[base] = 0.0

    # ------------------------------------------------------------------------------- read
    def read(self, context) -> TaskLog:
        """The log in ``context``; open intervals end at the finish (or at the context's time)."""
        x = self._x(context)
        finished = x[_FINISHED] > 0.5
        end = x[_FINISH_TIME] if finished else context.get_time()
        phases = {}
        for k, agent in enumerate(AGENTS):
            base = _HEADER + k * self._agent_size
            count = int(x[base + 3])
            rows = x[base + _AGENT_HEADER : base + _AGENT_HEADER + 4 * count].reshape(count, 4)
            records = [[int(p), float(s), float(e), int(c)] for p, s, e, c in rows]
            if x[base] >= 0:
                records.append(
                    [
                        int(x[base]),
                        float(x[base + 2]),
                        float(max(end, x[base + 2])),
                        int(x[base + 1]),
                    ]
                )
            # Times are sums of periods: round off their last bits (to 1 ns) for the record.
            phases[agent] = [
                [task.PHASE_NAMES[p], round(s, 9), round(e, 9), c]
                for p, s, e, c in records
                if e > s + 1e-12
            ]
        waits = {}
        for k, agent in enumerate(AGENTS):
            base = self._wait_base + k * self._wait_size
            count = int(x[base + 2])
            rows = x[base + _WAIT_HEADER : base + _WAIT_HEADER + 2 * count].reshape(count, 2)
            records = [[float(s), float(e)] for s, e in rows]
            if x[base] > 0.5:
                records.append([float(x[base + 1]), float(max(end, x[base + 1]))])
            waits[agent] = [[round(s, 9), round(e, 9)] for s, e in records if e > s + 1e-12]
        first = x[_FIRST_MOTION] if x[_FIRST_MOTION] >= 0 else None
        n, base = self._n, self._cube_base
        return TaskLog(
            finished=bool(finished),
            T=round(float(x[_FINISH_TIME] - first), 9) if finished and first is not None else None,
            first_motion=None if first is None else float(first),
            finish_time=float(x[_FINISH_TIME]) if finished else None,
            cubes_in_box=int(np.sum(x[base : base + n] > 0.5)),
            phases=phases,
            min_separation=(
                float(x[_MIN_SEPARATION])
                if self._hand is not None and x[_MIN_SEPARATION] < _NO_SEPARATION
                else None
            ),
            conflicts=int(x[_CONFLICTS]),
            box_conflicts=int(x[_BOX_CONFLICTS]),
            waits=waits,
        )
