"""The simulated person: which cube next, where the gaze goes, and the hand's reference.

The person packs cubes into the shared box by its own seeded policy, reacting to what the robot
does (its status and tool), and is *not* the estimator's model:

* **Choice.** Idle at home, it picks a cube on the table with probability proportional to
  ``exp(-d / choice_scale)`` (``d`` the cube's horizontal distance from the hand's home; people
  take near cubes first), among the cubes it may take: not in the box, resting on the table, not
  held by the robot, not the robot's current reach target, and with the robot's tool farther than
  ``robot_clearance`` (it never commits to such a cube; it waits instead, and after
  ``withdraw_after`` s of waiting with nothing it may take it draws its hand back to the
  withdraw point, out of the way of a robot the safety stop would otherwise hold beside it).
* **Gaze and commitment.** It commits to the chosen cube and looks as
  :func:`systems.gaze_behaviour.reach_fixations` draws (the model the accuracy study uses too):
  decision glances at other cubes it may take (by its choice weights), the target fixation
  leading the hand by about 0.5 s, a monitoring glance at the robot's tool when the tool is
  within ``robot_near`` of the cube, or no target fixation at all; the hand starts when the
  schedule says. While retreating it sometimes looks ahead at a cube it may take later, and
  ``next_lead`` s before the retreat ends it chooses its next cube and starts that look (gaze
  leaves for the next object about 0.6 s before the current action ends: Land, Mennie & Rusted
  1999), so the hand leaves for it at the retreat's end when the look's lead has passed, else
  as soon as it has: no whole look as a still pause.
* **Motion.** Reach, transport and retreat each follow one seeded trial of
  :func:`systems.human_reach.draw_reach` (the human-like family): reach to the cube's centre,
  transport to a point above a free box slot (the slots nearest the person first; the robot
  fills from its own side), retreat to the hand's home point; transports and retreats are a
  little quicker than reaches (``carry``). The hand reference and its
  velocity are outputs; :class:`~systems.human_arm_generator.HumanArmGenerator` tracks them.
* **Grasp and release** go through the shared attachment: the grasp command names the cube at
  the end of the reach; the grasp phase lasts at least ``grasp_dwell`` and until the attachment
  holds the cube (otherwise the reach is retried ``max_attempts`` times, then the cube is given
  up: tried again only once nothing else is left and the robot stands idle holding nothing, so
  a person and a robot that each yield the cube never wait for each other); the cube is let go
  above the box, the release lasting ``release_dwell``. Gaze leaves the
  cube for the box as the grasp closes (Johansson et al. 2001).
* **The box.** Holding a cube, it waits (still in the grasp phase, ``waiting`` = 1) while the
  robot occupies the box: the robot releasing, or its tool inside the box zone; after
  ``box_patience`` s it goes anyway (a robot stopped by the safety rule near the person's hand
  would otherwise wait for the hand, and the hand for the robot).
* **Conflicts.** If the robot goes for (reaches or grasps) the cube the person committed to, the
  person re-targets at once (a new fixation and, mid-reach, a new reach from where the hand's
  reference is) and counts a re-target.
* **Mind changes.** A share ``mind_change_rate`` of its reaches (each reach's own seeded draw;
  none are drawn at rate 0, so the other draws are unchanged) changes its mind part-way: at a
  fraction of the reach's duration drawn uniformly from ``mind_change_fraction``, it chooses
  another cube it may take (by its choice weights), its gaze moves to that cube at once (the
  eyes lead the hand to a new target: Johansson et al. 2001) and a new reach starts from where
  the hand's reference is. These are counted apart from the conflict re-targets (output
  ``mind_changes``); with no other cube to take the reach goes on.

The ground-truth phase (``status``, the agent status of :mod:`systems.packing_task`) is exact:
what is left of the look after the retreat is the idle phase, a wait at the box the grasp phase. Every random draw
comes from ``numpy.random.default_rng([seed, stream, k])`` with a counter ``k`` kept in the
state, so runs are reproducible and two Contexts never share draws. The numerical core is
:class:`SimulatedHumanCore` (a step function over one float vector).

.. pydrake_system::
    name: SimulatedHuman
    input_ports:
    - robot_status          (6)
    - cube_poses            (4 N: true [x, y, z, yaw] per cube)
    - human_attached        (1: the cube the attachment holds for the hand, or -1)
    - robot_tool_position   (3: the gripper's tcp, world)
    output_ports:
    - hand_reference           (3)
    - hand_reference_velocity  (3)
    - grasp_command            (1)
    - fixation_point           (3)
    - fixation_id              (1)
    - committed_cube           (1)
    - status                   (6)
    - retargets                (1)
    - mind_changes             (1)
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from systems import gaze_behaviour as gb
from systems import packing_task as task
from systems.human_reach import HumanReach, HumanReachParams, draw_reach

# Modes (finer than the phases).
M_IDLE, M_FIXATE, M_REACH, M_GRASP, M_TRANSPORT, M_RELEASE, M_RETREAT = range(7)
MODE_NAMES = ("idle", "fixate", "reach", "grasp", "transport", "release", "retreat")
MODE_PHASE = (task.IDLE, task.IDLE, task.REACH, task.GRASP, task.TRANSPORT, task.RELEASE,
              task.RETREAT)  # fmt: skip

_CHOICE, _REACH, _LEAD, _AHEAD, _MIND = 21, 22, 23, 24, 25  # rng streams
# State layout.
(_MODE, _MODE_START, _PHASE_START, _CUBE, _GRASP_CMD, _HELD, _FIX_ID, _FIX_X, _FIX_Y, _FIX_Z,
 _DRAWS, _RETARGETS, _ATTEMPTS, _LEAD_TIME, _WAITING, _SLOT_X, _SLOT_Y, _SLOT_Z, _NEXT,
 _NEXT_T) = range(20)  # fmt: skip
_SEG = 20  # start (3), aim (3), endpoint (3), duration, peak, lift, bow, hump, t0
_SEG_SIZE = 15
_T0 = _SEG + 14
_GIVEN_UP = _SEG + _SEG_SIZE  # one flag per cube (then the gaze schedule)
_ROWS = 8  # gaze schedule rows (t, x, y, z); t NaN: unused
_NOMINAL_REACH = 0.8  # s: the reach's duration as the gaze schedule assumes it


@dc.dataclass(frozen=True)
class HumanBehaviour:
    """The person's task behaviour (SI units); the reach family is ``reach``."""

    gaze: gb.GazeBehaviour = dc.field(default_factory=gb.GazeBehaviour)
    next_lead: float = 0.6  # s before the retreat ends: gaze leaves for the next cube
    withdraw_after: float = 1.0  # s idle with nothing to take before the hand draws back
    robot_near: float = 0.3  # m: the robot's tool this close to the target draws a glance
    grasp_dwell: float = 0.15  # s: the hand closing on the cube
    release_dwell: float = 0.10  # s: the hand opening above the box
    robot_clearance: float = 0.20  # m: never commit to a cube the robot's tool is this close to
    choice_scale: float = 0.10  # m: preference for near cubes, exp(-d / scale)
    mind_change_rate: float = 0.0  # share of reaches whose target changes part-way
    mind_change_fraction: tuple[float, float] = (0.2, 0.8)  # of the reach's duration, uniform
    box_zone_margin: float = 0.08  # m: the box zone is its inner footprint grown by this
    box_zone_height: float = 0.30  # m above the table: the box zone's top
    grasp_timeout: float = 1.0  # s in the grasp phase without holding the cube: retry the reach
    box_patience: float = 4.0  # s holding a cube at an occupied box before going anyway
    max_attempts: int = 3  # reaches for one cube before it is given up
    drop_height: float = 0.015  # m: a cube is let go this far above its place in the box
    rim_clearance: float = 0.03  # m: a held cube's bottom passes this far above the box's rim
    reach: HumanReachParams = dc.field(default_factory=HumanReachParams)
    # Transports and retreats: the same family, a little quicker (no object to aim at).
    carry: HumanReachParams = dc.field(
        default_factory=lambda: HumanReachParams(duration_offset=0.35, duration_range=(0.5, 1.0))
    )


@functools.lru_cache(maxsize=64)
def _reach_from_row(row: tuple) -> HumanReach:
    """The :class:`HumanReach` of a state segment (cached: its tables are built once)."""
    a = np.asarray(row[:9], dtype=float).reshape(3, 3)
    for v in a:
        v.setflags(write=False)
    return HumanReach(a[0], a[1], a[2], *row[9:14])


class SimulatedHumanCore:
    """The person's decisions as a pure step over a float vector (see the module doc).

    Args:
        home_hand: the hand's home point, world (3,).
        box: the :class:`~systems.packing_task.BoxRegion`.
        cube_size: cube edge, m.
        cube_count: how many cubes there are.
        seed: the seed of every draw.
        behaviour: :class:`HumanBehaviour`.
        release_heights: per slot of ``box.slots`` (in that order), the lowest height the hand
            reaches over it (None: every slot at ``drop_height`` above its place).
        withdraw_point: where the hand draws back to, world (3,), when the person has stood
            idle ``withdraw_after`` s with nothing it may take (None: it stays at home).
    """

    def __init__(
        self,
        home_hand,
        box: task.BoxRegion,
        cube_size: float,
        cube_count: int,
        seed: int = 0,
        behaviour: HumanBehaviour | None = None,
        release_heights=None,
        withdraw_point=None,
    ):
        self.home = np.asarray(home_hand, dtype=float).reshape(3)
        self.withdraw = None if withdraw_point is None else np.asarray(withdraw_point, float)
        self.box = box
        self.cube_size = float(cube_size)
        self.n = int(cube_count)
        self.seed = int(seed)
        self.behaviour = behaviour or HumanBehaviour()
        slots = box.slots(cube_size, max(self.n, 1))
        self.per_layer = box.slots_per_side(cube_size) ** 2
        order = []
        for layer in range(len(slots) // self.per_layer):  # the person's side first
            idx = np.arange(layer * self.per_layer, (layer + 1) * self.per_layer)
            order.extend(idx[np.argsort(np.linalg.norm(slots[idx, :2] - self.home[:2], axis=1))])
        self.slots = slots[order]
        # The hand lets go drop_height above a slot, or higher where the arm cannot reach lower.
        low = self.slots[:, 2] + self.behaviour.drop_height
        if release_heights is not None:
            low = np.maximum(low, np.asarray(release_heights, dtype=float)[order])
        self.release_z = low
        self._sched = _GIVEN_UP + self.n  # [current row, rows (t, x, y, z)...]
        # [time of the current reach's mind change (-1: none), mind changes so far]
        self._mind = self._sched + 1 + 4 * _ROWS
        self.state_size = self._mind + 2

    # ------------------------------------------------------------------------ state
    def initial_state(self, t: float = 0.0) -> np.ndarray:
        x = np.zeros(self.state_size)
        x[_MODE], x[_MODE_START], x[_PHASE_START] = M_IDLE, t, t
        x[_CUBE], x[_GRASP_CMD], x[_HELD] = -1.0, -1.0, -1.0
        x[_NEXT], x[_NEXT_T] = -1.0, -1.0
        x[_FIX_X : _FIX_Z + 1] = self.home
        x[_SEG : _SEG + 9] = np.tile(self.home, 3)
        x[_SEG + 9 : _SEG + 14] = [1.0, 0.4, 0.0, 0.0, 0.0]
        x[_T0] = t - 10.0
        self._set_schedule(x, [])
        x[self._mind] = -1.0
        return x

    # ------------------------------------------------------------------- gaze schedule
    def _set_schedule(self, x, rows) -> None:
        """Fixations to come: rows (t, point) in increasing t (at most :data:`_ROWS`)."""
        block = np.full((_ROWS, 4), np.nan)
        for i, (t, point) in enumerate(rows[:_ROWS]):
            block[i] = (t, *point)
        x[self._sched] = -1.0
        x[self._sched + 1 : self._sched + 1 + 4 * _ROWS] = block.ravel()

    def _follow_schedule(self, x, t: float) -> None:
        """Moves the fixation to the schedule's latest row due by ``t`` (a new fixation id)."""
        block = x[self._sched + 1 : self._sched + 1 + 4 * _ROWS].reshape(_ROWS, 4)
        due = np.flatnonzero(block[:, 0] <= t + 1e-9)
        if len(due) and due[-1] > x[self._sched]:
            x[self._sched] = due[-1]
            self._fixate(x, block[due[-1], 1:])

    @staticmethod
    def mode(x) -> int:
        return int(x[_MODE])

    def reach_of(self, x) -> tuple[HumanReach, float]:
        """The current movement segment and its start time."""
        row = tuple(np.asarray(x[_SEG : _SEG + 14], dtype=float).tolist())
        return _reach_from_row(row), float(x[_T0])

    def reference_vector(self, x, t: float) -> np.ndarray:
        """The hand reference position and velocity at time ``t``, stacked (6,) (world)."""
        reach, t0 = self.reach_of(x)
        p, v = reach.reference_at(t - t0)
        return np.array(p + v)

    def reference(self, x, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The hand reference position and velocity at time ``t`` (world, m and m/s)."""
        pv = self.reference_vector(x, t)
        return pv[:3], pv[3:]

    def status(self, x) -> np.ndarray:
        mode = int(x[_MODE])
        return task.agent_status(
            MODE_PHASE[mode], x[_CUBE], x[_PHASE_START], mode == M_IDLE, x[_HELD], x[_WAITING] > 0.5
        )

    def retargets(self, x) -> int:
        """Re-targets so far because the robot took the person's cube."""
        return int(x[_RETARGETS])

    def mind_changes(self, x) -> int:
        """Reaches so far whose target the person changed part-way."""
        return int(x[self._mind + 1])

    def mind_change_time(self, x) -> float:
        """When the current reach's target will change (-1: it will not)."""
        return float(x[self._mind])

    def committed_cube(self, x) -> int:
        return int(x[_CUBE]) if int(x[_MODE]) in (M_FIXATE, M_REACH, M_GRASP) else -1

    # ----------------------------------------------------------------------- policy
    def robot_claims(self, robot_status) -> int:
        """The cube the robot reaches for or grasps, else -1."""
        phase = int(round(robot_status[task.STATUS_PHASE]))
        if phase in (task.REACH, task.GRASP):
            return int(round(robot_status[task.STATUS_CUBE]))
        return -1

    def available(self, x, robot_status, cubes, tool) -> np.ndarray:
        """Which cubes the person may commit to now (bool, (N,))."""
        b = self.behaviour
        # Not in the box, and lying where a hand can pick it up: on the table, or fallen on
        # another cube or the box's rim (picked up again and put in a free slot).
        ok = ~self.box.contains(cubes) & (cubes[:, 2] < self.box.rim_z + self.cube_size)
        for c in (int(round(robot_status[task.STATUS_HELD])), self.robot_claims(robot_status)):
            if 0 <= c < self.n:
                ok[c] = False
        if ok.any() and np.all(np.isfinite(tool)):  # (none left: the tool changes nothing)
            ok &= np.linalg.norm(cubes - tool, axis=1) > b.robot_clearance
        kept = ok & (x[_GIVEN_UP : _GIVEN_UP + self.n] < 0.5)
        # Only cubes it gave up are left and the robot stands idle, holding nothing (out of the
        # hand's way): it tries them again rather than wait for a robot that may wait for it.
        robot_idle = int(round(robot_status[task.STATUS_PHASE])) == task.IDLE
        if not kept.any() and robot_idle and int(round(robot_status[task.STATUS_HELD])) < 0:
            return ok
        return kept

    def choose(self, x, ok, cubes) -> int | None:
        """One seeded draw among the available cubes (near the hand's home first)."""
        if not np.any(ok):
            return None
        d = np.linalg.norm(cubes[:, :2] - self.home[:2], axis=1)
        logits = np.where(ok, -d / self.behaviour.choice_scale, -np.inf)
        w = np.exp(logits - np.max(logits))
        rng = np.random.default_rng([self.seed, _CHOICE, int(x[_DRAWS])])
        x[_DRAWS] += 1
        return int(rng.choice(self.n, p=w / w.sum()))

    def box_occupied(self, robot_status, tool) -> bool:
        """The robot releases, or its tool is inside the box zone."""
        if int(round(robot_status[task.STATUS_PHASE])) == task.RELEASE:
            return True
        return bool(np.all(np.isfinite(tool)) and self.in_box_zone(tool))

    def in_box_zone(self, point) -> bool:
        b = self.behaviour
        return self.box.in_zone(point, b.box_zone_margin, b.box_zone_height)

    def free_slot_point(self, cubes, held: int) -> np.ndarray:
        """Where the hand lets the cube go: ``drop_height`` above the first free slot on the
        person's side (over the box's centre, clear of the rim, when it is full)."""
        others = np.delete(cubes, held, axis=0) if 0 <= held < self.n else cubes
        k = task.free_slot(self.slots, others, self.cube_size, self.per_layer)
        if k is None:
            c = self.box.center
            return np.array([c[0], c[1], self.box.rim_z + self.cube_size])
        return np.array([self.slots[k, 0], self.slots[k, 1], self.release_z[k]])

    def _hump(self, point) -> float:
        """The hump that takes a held cube over the box's rim from or to ``point``."""
        inside = self.in_box_zone(point) and point[2] < self.box.rim_z + self.cube_size
        if not inside:
            return 0.0
        return self.box.rim_z + self.behaviour.rim_clearance + self.cube_size / 2 - point[2]

    # ------------------------------------------------------------------------ steps
    def _set_mode(self, x, mode: int, t: float) -> None:
        if MODE_PHASE[mode] != MODE_PHASE[int(x[_MODE])]:
            x[_PHASE_START] = t
        x[_MODE], x[_MODE_START] = mode, t

    def _move(self, x, t: float, aim, hump: float = 0.0, carry: bool = False) -> None:
        """Starts a new seeded movement from where the reference is now to ``aim`` (a reach,
        or with ``carry`` a transport or retreat)."""
        start, _ = self.reference(x, t)
        rng = np.random.default_rng([self.seed, _REACH, int(x[_DRAWS])])
        x[_DRAWS] += 1
        b = self.behaviour
        r = draw_reach(rng, start, aim, b.carry if carry else b.reach, hump)
        x[_SEG : _SEG + _SEG_SIZE] = [*r.start, *r.aim, *r.endpoint, r.duration,
                                      r.peak_fraction, r.lift, r.bow, r.hump, t]  # fmt: skip

    def _fixate(self, x, point) -> None:
        x[_FIX_ID] += 1
        x[_FIX_X : _FIX_Z + 1] = point

    def _commit(self, x, t: float, cube: int, cubes, ok=None, tool=None) -> None:
        """Commits to ``cube`` and draws the gaze schedule up to the reach (``ok``: the cubes it
        might take, for decision glances; ``tool``: the robot's tool)."""
        b = self.behaviour
        x[_CUBE], x[_ATTEMPTS] = cube, 0
        rng = np.random.default_rng([self.seed, _LEAD, int(x[_DRAWS])])
        x[_DRAWS] += 1
        others = np.zeros(self.n, dtype=bool) if ok is None else np.array(ok, dtype=bool)
        others[cube] = False
        d = np.linalg.norm(cubes[others, :2] - self.home[:2], axis=1)
        near = (
            tool is not None
            and np.all(np.isfinite(tool))
            and np.linalg.norm(np.asarray(tool) - cubes[cube]) < b.robot_near
        )
        plan = gb.reach_fixations(
            rng, b.gaze, cubes[cube], x[_FIX_X : _FIX_Z + 1], cubes[cube], _NOMINAL_REACH,
            cubes[others] if others.any() else None, np.exp(-(d - d.min()) / b.choice_scale)
            if others.any() else None, np.asarray(tool, dtype=float) if near else None,
        )  # fmt: skip
        lead = -plan.begin
        x[_LEAD_TIME] = lead
        rows = [
            (t + lead + s, p) for s, p in zip(plan.starts[1:-1], plan.points[1:-1], strict=True)
        ]
        self._set_schedule(x, [(max(ti, t), p) for ti, p in rows if ti >= t - 1e-9])
        self._follow_schedule(x, t)

    def _segment_done(self, x, t: float) -> bool:
        return t - x[_T0] >= x[_SEG + 9] - 1e-9

    def _retreat(self, x, t: float, cubes=None) -> None:
        x[_GRASP_CMD] = -1.0
        start, _ = self.reference(x, t)
        self._move(x, t, self.home, self._hump(start), carry=True)
        self._set_mode(x, M_RETREAT, t)
        g = self.behaviour.gaze
        rng = np.random.default_rng([self.seed, _AHEAD, int(x[_DRAWS])])
        x[_DRAWS] += 1
        u, k, dur = rng.random(), rng.integers(max(self.n, 1)), rng.uniform(*g.glance_duration)
        left = cubes is not None and ~self.box.contains(cubes[k : k + 1])[0]
        if left and u < g.look_ahead_rate:  # a look at a cube for later, then back
            here = x[_FIX_X : _FIX_Z + 1].copy()
            self._set_schedule(x, [(t + 0.1, cubes[k]), (t + 0.1 + dur, here)])

    def step(self, x, t: float, robot_status, cube_poses, attached: int, tool) -> np.ndarray:
        """The state after one update at time ``t`` (inputs: the robot's status (6), the cube
        poses (N, >= 3), the cube the hand holds (-1 none), the robot's tool position (3))."""
        b = self.behaviour
        x = np.array(x, dtype=float)
        robot_status = np.asarray(robot_status, dtype=float).tolist()  # floats: cheap to read
        cubes = np.asarray(cube_poses, dtype=float).reshape(self.n, -1)[:, :3]
        tool = np.asarray(tool, dtype=float).reshape(3)
        x[_HELD] = float(attached)
        x[_WAITING] = 0.0
        mode, cube = int(x[_MODE]), int(x[_CUBE])
        since = t - x[_MODE_START]
        claimed = self.robot_claims(robot_status)
        robot_held = int(round(robot_status[task.STATUS_HELD]))
        nxt = int(x[_NEXT])
        if mode == M_RETREAT and nxt >= 0 and nxt in (claimed, robot_held):
            x[_RETARGETS] += 1  # the robot took the cube it looks at: choose again
            self._commit_next(x, t, robot_status, cubes, tool)
            return x
        if mode in (M_FIXATE, M_REACH) and cube >= 0 and cube in (claimed, robot_held):
            x[_RETARGETS] += 1  # the robot took the committed cube: choose again
            x[self._mind] = -1.0
            ok = self.available(x, robot_status, cubes, tool)
            new = self.choose(x, ok, cubes)
            if new is None:
                x[_CUBE] = -1.0
                if mode == M_REACH:
                    self._retreat(x, t, cubes)
                else:
                    self._set_mode(x, M_IDLE, t)
                return x
            self._commit(x, t, new, cubes, ok, tool)
            if mode == M_REACH:
                self._move(x, t, cubes[new])
            else:
                x[_MODE_START] = t
            return x
        self._follow_schedule(x, t)
        if mode == M_IDLE:
            ok = self.available(x, robot_status, cubes, tool)
            new = self.choose(x, ok, cubes)
            if new is None and self.withdraw is not None and since >= b.withdraw_after - 1e-9:
                if not np.allclose(x[_SEG + 3 : _SEG + 6], self.withdraw):  # not yet drawn back
                    self._move(x, t, self.withdraw, carry=True)
            if new is not None:
                self._commit(x, t, new, cubes, ok, tool)
                self._set_mode(x, M_FIXATE, t)
        elif mode == M_FIXATE:
            if since >= x[_LEAD_TIME] - 1e-9:
                self._move(x, t, cubes[cube])
                self._set_mode(x, M_REACH, t)
                self._plan_mind_change(x, t)
        elif mode == M_REACH:
            if 0 <= x[self._mind] <= t + 1e-9:
                self._change_mind(x, t, robot_status, cubes, tool)
            elif self._segment_done(x, t):
                x[self._mind] = -1.0
                x[_GRASP_CMD] = cube
                self._set_mode(x, M_GRASP, t)
        elif mode == M_GRASP:
            if attached == cube and since >= b.grasp_dwell - 1e-9:
                if self.box_occupied(robot_status, tool) and since < b.box_patience:
                    x[_WAITING] = 1.0
                else:
                    point = self.free_slot_point(cubes, cube)
                    x[_SLOT_X : _SLOT_Z + 1] = point
                    self._set_schedule(x, [])
                    self._fixate(x, point)
                    # Aim the hand so the cube, held where the grasp closed, lands on its place.
                    hand, _ = self.reference(x, t)
                    offset = np.clip(hand - cubes[cube], -self.cube_size, self.cube_size)
                    self._move(x, t, point + offset, self._hump(point), carry=True)
                    self._set_mode(x, M_TRANSPORT, t)
            elif attached != cube and (since >= b.grasp_timeout or robot_held == cube):
                x[_ATTEMPTS] += 1
                if x[_ATTEMPTS] >= b.max_attempts or robot_held == cube:
                    x[_GIVEN_UP + cube] = 1.0
                    x[_CUBE] = -1.0
                    self._retreat(x, t, cubes)
                else:
                    x[_GRASP_CMD] = -1.0
                    self._move(x, t, cubes[cube])
                    self._set_mode(x, M_REACH, t)
        elif mode == M_TRANSPORT:
            if self._segment_done(x, t):
                x[_GRASP_CMD] = -1.0
                self._set_mode(x, M_RELEASE, t)
        elif mode == M_RELEASE:
            if attached < 0 and since >= b.release_dwell - 1e-9:
                self._retreat(x, t, cubes)
        elif mode == M_RETREAT:
            left = x[_SEG + 9] - (t - x[_T0])
            if b.next_lead > 0 and x[_NEXT_T] < 0 and 0 < left <= b.next_lead + 1e-9:
                self._commit_next(x, t, robot_status, cubes, tool)
            if self._segment_done(x, t):
                if x[_NEXT] >= 0:  # the look began during the retreat: the reach follows it
                    x[_CUBE] = x[_NEXT]
                    self._set_mode(x, M_FIXATE, t)
                    x[_MODE_START] = x[_NEXT_T]
                else:
                    x[_CUBE] = -1.0
                    self._set_mode(x, M_IDLE, t)
                x[_NEXT], x[_NEXT_T] = -1.0, -1.0
        return x

    def _plan_mind_change(self, x, t: float) -> None:
        """At a reach's start: whether and when its target will change (no draw at rate 0)."""
        b = self.behaviour
        x[self._mind] = -1.0
        if b.mind_change_rate <= 0:
            return
        rng = np.random.default_rng([self.seed, _MIND, int(x[_DRAWS])])
        x[_DRAWS] += 1
        u, fraction = rng.random(), rng.uniform(*b.mind_change_fraction)
        if u < b.mind_change_rate:
            x[self._mind] = t + fraction * x[_SEG + 9]

    def _change_mind(self, x, t: float, robot_status, cubes, tool) -> None:
        """Mid-reach: another cube by the choice weights, the gaze on it, a new reach there
        (none other to take: the reach goes on)."""
        x[self._mind] = -1.0
        cube = int(x[_CUBE])
        ok = self.available(x, robot_status, cubes, tool)
        ok[cube] = False
        new = self.choose(x, ok, cubes)
        if new is None:
            return
        x[self._mind + 1] += 1
        x[_CUBE], x[_ATTEMPTS] = new, 0
        self._set_schedule(x, [])
        self._fixate(x, cubes[new])
        self._move(x, t, cubes[new])
        x[_MODE_START] = t

    def _commit_next(self, x, t: float, robot_status, cubes, tool) -> None:
        """During a retreat: chooses the next cube and starts its gaze schedule now (the hand
        leaves once the schedule's lead has passed and the retreat is over); none available:
        the person chooses again when the hand is home."""
        ok = self.available(x, robot_status, cubes, tool)
        new = self.choose(x, ok, cubes)
        x[_NEXT_T] = t
        if new is None:
            x[_NEXT] = -1.0
            return
        held = x[_CUBE]  # the cube just put in the box stays the retreat's
        self._commit(x, t, new, cubes, ok, tool)
        x[_NEXT], x[_CUBE] = float(new), held


class SimulatedHuman(LeafSystem):
    """The person's task behaviour (see the module doc) at ``period`` s (the controllers' 100 Hz).

    The hand reference outputs are evaluated at the Context's time from the current movement
    (continuous between updates), so the arm generator may run at any rate.
    """

    def __init__(self, core: SimulatedHumanCore, period: float = 0.01):
        super().__init__()
        self._core = core
        n = core.n
        self._robot_status = self.DeclareVectorInputPort("robot_status", task.STATUS_SIZE)
        self._cube_poses = self.DeclareVectorInputPort("cube_poses", 4 * n)
        self._attached = self.DeclareVectorInputPort("human_attached", 1)
        self._tool = self.DeclareVectorInputPort("robot_tool_position", 3)
        self._state = self.DeclareDiscreteState(core.initial_state())
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        xd = {self.discrete_state_ticket(self._state)}
        # Position and velocity of the reference at the Context's time, computed once for both.
        self._reference = self.DeclareCacheEntry(
            "hand_reference",
            ValueProducer(
                allocate=AbstractValue.Make(np.zeros(6)).Clone, calc=self._calc_reference
            ),
            xd | {self.time_ticket()},
        )
        ref = {self._reference.ticket()}
        self.DeclareVectorOutputPort("hand_reference", 3, self._calc_ref, ref)
        self.DeclareVectorOutputPort("hand_reference_velocity", 3, self._calc_ref_v, ref)
        self._vector_output("grasp_command", lambda x: [x[_GRASP_CMD]], xd)
        self._vector_output("fixation_point", lambda x: x[_FIX_X : _FIX_Z + 1], xd)
        self._vector_output("fixation_id", lambda x: [x[_FIX_ID]], xd)
        self._vector_output("committed_cube", lambda x: [core.committed_cube(x)], xd)
        self._vector_output("status", core.status, xd)
        self._vector_output("retargets", lambda x: [x[_RETARGETS]], xd)
        self._vector_output("mind_changes", lambda x: [core.mind_changes(x)], xd)

    @property
    def core(self) -> SimulatedHumanCore:
        return self._core

    def counts(self, context) -> tuple[int, int]:
        """``(retargets, mind_changes)`` so far in ``context``."""
        x = self._x(context)
        return self._core.retargets(x), self._core.mind_changes(x)

    def _vector_output(self, name, fn, tickets):
        size = len(fn(self._core.initial_state()))

        def calc(context, output: BasicVector):
            output.SetFromVector(fn(self._x(context)))

        self.DeclareVectorOutputPort(name, BasicVector(size), calc, tickets)

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _initialize(self, context, discrete_state):
        discrete_state.set_value(self._state, self._core.initial_state(context.get_time()))

    def _update(self, context, discrete_state):
        x = self._core.step(
            self._x(context),
            context.get_time(),
            self._robot_status.Eval(context),
            self._cube_poses.Eval(context),
            int(round(self._attached.Eval(context)[0])),
            self._tool.Eval(context),
        )
        discrete_state.set_value(self._state, x)

    def _calc_reference(self, context, value):
        value.set_value(self._core.reference_vector(self._x(context), context.get_time()))

    def _calc_ref(self, context, output: BasicVector):
        output.SetFromVector(self._reference.Eval(context)[:3])

    def _calc_ref_v(self, context, output: BasicVector):
        output.SetFromVector(self._reference.Eval(context)[3:])


def mode_name(x) -> str:
    """The mode of a state vector, by name (for tests and logs)."""
    return MODE_NAMES[int(x[_MODE])]
