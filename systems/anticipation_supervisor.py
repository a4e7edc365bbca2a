"""The collaborative supervisors: ``turn_taking`` (the paper's baseline) and ``intent``.

Both decide the robot's task command (:mod:`systems.packing_task`) from what a real robot would
see: the estimated human phase and its start (the phase segmenter), each cube's probability of
being the human's reach target (the ABC estimator's ``object_probabilities``: the posterior
during a detected reach, the prior before it), the measured cube positions and the measured
hand, and the robot's own status; never the simulated human's ground truth.

**Candidates.** A cube may be chosen when its measured position is valid (finite, confident),
it is not in the box, it rests on the table (its centre at most ``lift_tolerance`` above the
resting height: not held or lifted), it lies farther than ``hand_clearance`` from the measured
hand in the table plane (no exclusion while the hand is a dropout, NaN), and it has been
commanded fewer than ``max_attempts`` times.

**Risk.** ``risk(c)`` is the sum of the target probabilities of every cube whose centre lies
within ``conflict_distance`` of c's in the table plane, c included: reaching for a neighbour of
the human's target is a conflict too.

**turn_taking.** While the robot is idle and the estimated human phase is ``RETREAT`` (the
paper's trigger), or ``IDLE`` for at least ``idle_patience`` (the human waits at home, so nothing
deadlocks; its gaze leads a reach by at most 0.7 s, so a longer idle is a wait), send
``PICK_AND_PLACE`` for the candidate nearest the robot's base.

**intent.** While the robot is idle:

* during the human's ``REACH``, start as soon as some candidate's risk is below ``threshold``;
  among those, take the one farthest from every "likely" cube (probability above
  ``likely_threshold``: the max over candidates of the min distance to the likely cubes), or
  the one nearest the base when none is likely;
* with ``path_choice``, the choice among the safe candidates is instead the one whose path
  from the robot's base to it in the table plane stays farthest from the hand's predicted path:
  the expected, over the target probabilities, distance between the segment base -> candidate
  and the segment measured hand -> target (:func:`choose_path_clearance`; the target point
  alone while the hand is a dropout); a robot passing far from the hand is slowed less by the
  safety rule and meets the person's arm less;
* during ``IDLE`` or ``RETREAT`` (the turn-taking trigger), prefer the same choice among
  candidates below ``threshold``; failing that, the lowest-risk candidate not above
  ``likely_threshold`` (ties: nearest the base); failing that, once the human has been idle for
  ``idle_patience`` (or when no probabilities are valid), the nearest candidate;
* during the human's ``GRASP``, ``TRANSPORT`` or ``RELEASE`` the person's target is the box,
  not a cube on the table: reach for the candidate nearest the base (away from the hand, as
  every candidate) among those whose own probability is not above ``likely_threshold`` (a
  grasp read where the hand stopped short of its cube leaves that cube likely: the person may
  reach on for it); the transport into the box stays gated (below).

It sends ``PICK`` (reach, grasp, lift and wait holding). While the robot waits holding its cube,
it sends ``PICK_AND_PLACE`` as soon as the box gate opens (a rule on the current state,
evaluated every period, so it never waits for an event that might not come): with the
permissive gate (``strict_box_gate`` false) when the estimated human phase is none of
``GRASP``, ``TRANSPORT``, ``RELEASE``; with the strict gate (the paper's: the robot's transport
waits for the human's retreat) only when it is ``RETREAT`` or ``IDLE`` (at home), so not
during the human's reach either, whose next stop is the box. If, while the human reaches, the risk of the robot's
cube rises above ``likely_threshold`` before the robot's grasp has closed, it sends ``ABORT``
and chooses again once the robot is back home (before a human reach the probabilities are only
the prior, which the choice has already accounted for).

**Stale reach.** A person's reach takes about 1 s; an estimated ``REACH`` that has lasted longer
than ``reach_timeout`` (a hand come to rest high, away from home, which the segmenter never
ends, e.g. drawn back when nothing may be taken) is taken as ``IDLE`` from ``reach_timeout``
after its start, so the idle rules (and their patience) apply and no abort follows from it.

**Yield.** A hand resting by the robot's cube can hold the robot at the safety monitor's stop
(``speed_scale`` 0, :mod:`systems.safety_monitor`), or creeping towards it, for good while the
person waits for it. When the robot's speed scale has been below :data:`YIELD_SCALE` for
``yield_after`` s on end before its grasp has closed (in
``reach`` or ``place``), the supervisor sends ``ABORT`` and chooses again once the robot is back
home; after ``max_attempts`` commands a cube is left to the person. A reach or grasp of the
robot's that lasts ``robot_reach_timeout`` (it never gets there) is given up the same way.

**Aborts.** Every ``ABORT`` sent (a cube become likely, or a yield) is counted in the state and
given on the ``aborts`` output.

**Handshake** (as :class:`~systems.solo_robot_supervisor.SoloRobotSupervisor`): a command is
accepted when the robot's status names its cube and is not done; the cycle is over when the
robot is done again; then the supervisor sends ``NONE`` for at least one period before it
chooses again, so the same cube can be commanded again. Probabilities are valid when the vector
is finite and sums to more than 0.5 (the estimator's sums to 1); otherwise, or when the port is
not connected, the supervisor behaves as if it had no posterior.

States (``mode``), with the command each sends:

==========  ===================  ==============================================================
 mode        command              left when
==========  ===================  ==============================================================
 ``wait``    ``NONE``             the robot is idle and the trigger fires: ``reach`` (intent)
                                  or ``place`` (turn-taking)
 ``reach``   ``PICK``             the robot waits holding (``hold``), its cube became likely
                                  (``abort``), or the robot is done again (``wait``)
 ``hold``    ``PICK``             the human phase allows the box (``place``); robot done (``wait``)
 ``place``   ``PICK_AND_PLACE``   the robot is done again (``wait``)
 ``abort``   ``ABORT``            the robot is done (``wait``); it holds after all (``hold``)
==========  ===================  ==============================================================

The state is one discrete vector ``[mode, action, cube, accepted, attempts per cube (N),
stopped since (-1: moving), aborts]``. The
numerical core is :class:`SupervisorCore` (with :func:`risk`, :func:`candidates` and
:func:`choose_farthest`); :class:`AnticipationSupervisor` wraps it.

.. pydrake_system::
    name: AnticipationSupervisor
    input_ports:
    - object_probabilities  (N + 1: per cube, then "none"; optional: no posterior)
    - human_phase           (1: the estimated phase code)
    - human_phase_start     (1: when it began, s)
    - object_positions      (3 N: measured cube centres, NaN: not seen)
    - object_confidence     (N: optional, all confident)
    - hand_position         (3: the measured hand, NaN in a dropout; optional: none)
    - robot_status          (6: the agent status of systems.packing_task)
    - speed_scale           (1: the safety monitor's; optional: never stopped)
    output_ports:
    - task_command          (2: [action, cube])
    - chosen_cube           (1: the cube of the cycle in progress, or -1)
    - aborts                (1: how many ABORT commands were sent)
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from models.scene_models import DEFAULT_CUBE_SIZE
from systems import packing_task as task
from systems.rates import CONTROL_PERIOD

TURN_TAKING, INTENT = "turn_taking", "intent"
METHODS = (TURN_TAKING, INTENT)

W_WAIT, W_REACH, W_HOLD, W_PLACE, W_ABORT = range(5)
MODE_NAMES = ("wait", "reach", "hold", "place", "abort")

# State layout: [mode, action, cube, accepted, attempts per cube (N), stopped since (-1: moving),
# aborts].
_MODE, _ACTION, _CUBE, _ACCEPTED = range(4)
_ATTEMPTS = 4

_BUSY_HUMAN = frozenset({task.GRASP, task.TRANSPORT, task.RELEASE})
# The strict box gate opens only in these human phases (the human has left the box, or is home).
_BOX_FREE_STRICT = frozenset({task.RETREAT, task.IDLE})

#: A speed scale below this counts as held at the safety stop: the robot creeping towards a
#: still hand's protective distance never gets there.
YIELD_SCALE = 0.05


@dc.dataclass(frozen=True)
class SupervisorParams:
    """The supervisor's method and thresholds (SI units); see the module docstring.

    A run fills them from its scenario's method; the defaults are the scenario's default
    ``Intent`` on the default scene. ``hand_clearance``, ``lift_tolerance`` and
    ``min_confidence`` are the supervisor's own.
    """

    method: str = INTENT  # "turn_taking" or "intent"
    threshold: float = 0.05  # risk below which a candidate is safe to take
    likely_threshold: float = 0.2  # probability above which a cube is still likely
    conflict_distance: float = 0.10  # m: cubes this close count with a likely target
    hand_clearance: float = 0.10  # m: never choose a cube this close to the measured hand
    idle_patience: float = 1.0  # s of human idleness after which a risky cube is taken anyway
    max_attempts: int = 3  # commands per cube before it is given up
    rest_z: float = DEFAULT_CUBE_SIZE / 2  # m: a cube's centre height resting on the table
    lift_tolerance: float = 0.02  # m above rest_z: higher is held or lifted
    min_confidence: float = 0.5  # detections below this confidence are not used
    yield_after: float = 3.0  # s stopped by the safety monitor before the grasp: give the cube up
    strict_box_gate: bool = False  # True: into the box only once the human retreats or is idle
    reach_timeout: float = 3.0  # s: an estimated reach lasting longer is taken as idle
    robot_reach_timeout: float = 15.0  # s in the robot's reach or grasp: give the cube up
    path_choice: bool = False  # True: the safe cube whose path keeps clear of the hand's

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {self.method!r}")
        if not 0.0 <= self.threshold <= self.likely_threshold <= 1.0:
            raise ValueError(
                "need 0 <= threshold <= likely_threshold <= 1, got "
                f"{self.threshold} and {self.likely_threshold}"
            )
        if self.conflict_distance < 0 or self.hand_clearance < 0:
            raise ValueError("conflict_distance and hand_clearance must be non-negative")
        if not self.reach_timeout > 0:
            raise ValueError(f"reach_timeout must be positive, got {self.reach_timeout}")
        if not self.robot_reach_timeout > 0:
            raise ValueError(
                f"robot_reach_timeout must be positive, got {self.robot_reach_timeout}"
            )
        if not self.yield_after > 0:
            raise ValueError(f"yield_after must be positive, got {self.yield_after}")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be at least 1, got {self.max_attempts}")


@dc.dataclass(frozen=True)
class Observation:
    """What the supervisor sees at one update.

    ``probabilities`` (N,) per-cube target probabilities, or None when no posterior is valid;
    ``positions`` (N, 3) measured centres; ``valid`` (N,) which of them to use; ``in_box`` (N,);
    ``hand`` (3,) measured (NaN: a dropout); ``robot_status`` (6,).
    """

    t: float
    probabilities: np.ndarray | None
    human_phase: int
    human_phase_start: float
    positions: np.ndarray
    valid: np.ndarray
    in_box: np.ndarray
    hand: np.ndarray
    robot_status: np.ndarray
    speed_scale: float = 1.0  # the safety monitor's


def valid_probabilities(vector, cube_count: int) -> np.ndarray | None:
    """The per-cube part of an ``object_probabilities`` vector (N + 1), or None when it is not
    a usable distribution (non-finite, or summing to at most 0.5)."""
    v = np.asarray(vector, dtype=float).reshape(-1)
    if len(v) != cube_count + 1:
        raise ValueError(f"object_probabilities has {len(v)} entries, expected {cube_count + 1}")
    if not np.all(np.isfinite(v)) or v.sum() <= 0.5:
        return None
    return v[:cube_count].copy()


def _xy_distances(positions: np.ndarray) -> np.ndarray:
    xy = np.asarray(positions, dtype=float)[:, :2]
    return np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)


def risk(
    probabilities: np.ndarray, positions: np.ndarray, valid: np.ndarray, conflict_distance: float
) -> np.ndarray:
    """(N,) per cube c: the summed probability of every cube within ``conflict_distance`` of c
    in the table plane, c included (a cube without a valid position counts for itself only)."""
    p = np.asarray(probabilities, dtype=float)
    ok = np.asarray(valid, dtype=bool)
    with np.errstate(invalid="ignore"):
        near = _xy_distances(positions) <= conflict_distance
    near &= ok[:, None] & ok[None, :]
    np.fill_diagonal(near, True)
    return near @ p


def on_table(
    positions: np.ndarray, valid: np.ndarray, in_box: np.ndarray, rest_z: float, lift: float
) -> np.ndarray:
    """(N,) the cubes seen resting on the table: a valid, finite position, not in the box, the
    centre at most ``lift`` above ``rest_z`` (higher is held or lifted)."""
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    ok = np.asarray(valid, dtype=bool) & np.all(np.isfinite(p), axis=1)
    ok &= ~np.asarray(in_box, dtype=bool)
    with np.errstate(invalid="ignore"):
        ok &= p[:, 2] <= rest_z + lift
    return ok


def candidates(obs: Observation, attempts: np.ndarray, params: SupervisorParams) -> np.ndarray:
    """(N,) the cubes the robot may choose now (see the module docstring)."""
    p = np.asarray(obs.positions, dtype=float)
    ok = on_table(p, obs.valid, obs.in_box, params.rest_z, params.lift_tolerance)
    ok &= np.asarray(attempts) < params.max_attempts
    with np.errstate(invalid="ignore"):
        hand = np.asarray(obs.hand, dtype=float)
        if np.all(np.isfinite(hand)):
            ok &= np.linalg.norm(p[:, :2] - hand[:2], axis=1) > params.hand_clearance
    return ok


def nearest_base(mask: np.ndarray, positions: np.ndarray, base_xy: np.ndarray) -> int | None:
    """The cube in ``mask`` nearest ``base_xy`` in the table plane (ties: lowest index)."""
    if not np.any(mask):
        return None
    d = np.linalg.norm(np.asarray(positions, dtype=float)[:, :2] - base_xy, axis=1)
    d[~np.asarray(mask, dtype=bool)] = np.inf
    return int(np.argmin(d))


def choose_farthest(
    mask: np.ndarray,
    probabilities: np.ndarray,
    positions: np.ndarray,
    valid: np.ndarray,
    base_xy: np.ndarray,
    likely_threshold: float,
) -> int | None:
    """Among ``mask``, the cube whose nearest likely cube (probability above
    ``likely_threshold``, valid position) is farthest; nearest the base when none is likely."""
    if not np.any(mask):
        return None
    likely = (np.asarray(probabilities) > likely_threshold) & np.asarray(valid, dtype=bool)
    if not np.any(likely):
        return nearest_base(mask, positions, base_xy)
    clearance = _xy_distances(positions)[:, likely].min(axis=1)
    clearance[~np.asarray(mask, dtype=bool)] = -np.inf
    best = np.flatnonzero(clearance >= clearance.max() - 1e-9)
    tie = np.zeros(len(clearance), dtype=bool)
    tie[best] = True
    return nearest_base(tie, positions, base_xy)


def segment_distances(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray):
    """(M, K) the distances in the plane between segments ``a0[m] -> a1[m]`` (M, 2) and
    ``b0[k] -> b1[k]`` (K, 2): zero where they cross, else the least of the four endpoint to
    segment distances."""
    a0, a1, b0, b1 = (np.asarray(v, dtype=float).reshape(-1, 2) for v in (a0, a1, b0, b1))

    def point_to_segment(p, s0, s1):  # p (M, K, 2) against segments (., K, 2) or (M, ., 2)
        d = s1 - s0
        length2 = np.maximum(np.sum(d * d, axis=-1), 1e-18)
        u = np.clip(np.sum((p - s0) * d, axis=-1) / length2, 0.0, 1.0)
        return np.linalg.norm(p - (s0 + u[..., None] * d), axis=-1)

    A0, A1 = a0[:, None, :], a1[:, None, :]
    B0, B1 = b0[None, :, :], b1[None, :, :]
    ends = np.minimum.reduce(
        [
            point_to_segment(np.broadcast_to(A0, (len(a0), len(b0), 2)), B0, B1),
            point_to_segment(np.broadcast_to(A1, (len(a0), len(b0), 2)), B0, B1),
            point_to_segment(np.broadcast_to(B0, (len(a0), len(b0), 2)), A0, A1),
            point_to_segment(np.broadcast_to(B1, (len(a0), len(b0), 2)), A0, A1),
        ]
    )

    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (
            q[..., 0] - o[..., 0]
        )

    d1, d2 = cross(A0, A1, B0), cross(A0, A1, B1)
    d3, d4 = cross(B0, B1, A0), cross(B0, B1, A1)
    crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
    return np.where(crossing, 0.0, ends)


def choose_path_clearance(
    mask: np.ndarray,
    probabilities: np.ndarray,
    positions: np.ndarray,
    valid: np.ndarray,
    base_xy: np.ndarray,
    hand: np.ndarray,
) -> int | None:
    """Among ``mask``, the cube whose segment from ``base_xy`` keeps the largest expected
    distance (over ``probabilities``, renormalised over the valid cubes) from the segment
    ``hand`` -> each cube (the cube's point alone when ``hand`` is not finite); nearest the base
    when no cube has probability."""
    if not np.any(mask):
        return None
    ok = np.asarray(valid, dtype=bool)
    w = np.where(ok, np.asarray(probabilities, dtype=float), 0.0)
    if not w.sum() > 0:
        return nearest_base(mask, positions, base_xy)
    w = w[ok] / w[ok].sum()
    xy = np.asarray(positions, dtype=float)[:, :2]
    targets = xy[ok]
    hand = np.asarray(hand, dtype=float).reshape(-1)[:2]
    start = np.broadcast_to(hand if np.all(np.isfinite(hand)) else targets, targets.shape)
    m = np.flatnonzero(np.asarray(mask, dtype=bool))
    base = np.broadcast_to(np.asarray(base_xy, dtype=float), (len(m), 2))
    clearance = segment_distances(base, xy[m], start, targets) @ w
    best = m[clearance >= clearance.max() - 1e-9]
    tie = np.zeros(len(xy), dtype=bool)
    tie[best] = True
    return nearest_base(tie, positions, base_xy)


class SupervisorCore:
    """The state machine on a plain numpy state vector (no Drake framework needed).

    Args:
        cube_count: how many cubes there are.
        base_xy: the robot base's (x, y) in world.
        params: the :class:`SupervisorParams`.
    """

    def __init__(self, cube_count: int, base_xy, params: SupervisorParams):
        self.n = int(cube_count)
        self.base_xy = np.asarray(base_xy, dtype=float).reshape(-1)[:2]
        self.params = params

    def initial_state(self) -> np.ndarray:
        return np.concatenate([[W_WAIT, task.NONE, -1.0, 0.0], np.zeros(self.n), [-1.0, 0.0]])

    @staticmethod
    def aborts(x: np.ndarray) -> int:
        """How many ``ABORT`` commands state ``x`` has sent."""
        return int(x[-1])

    def human_phase(self, obs: Observation) -> tuple[int, float]:
        """The human phase and its start as the rules use them: a reach older than
        ``reach_timeout`` is idle from ``reach_timeout`` after its start."""
        timeout = self.params.reach_timeout
        if obs.human_phase == task.REACH and obs.t - obs.human_phase_start > timeout:
            return task.IDLE, obs.human_phase_start + timeout
        return obs.human_phase, obs.human_phase_start

    def box_open(self, human_phase: int) -> bool:
        """Whether the box gate lets the robot carry its cube into the box now."""
        if self.params.strict_box_gate:
            return human_phase in _BOX_FREE_STRICT
        return human_phase not in _BUSY_HUMAN

    @staticmethod
    def command(x: np.ndarray) -> np.ndarray:
        """The task command ``[action, cube]`` of state ``x``."""
        return np.array([x[_ACTION], x[_CUBE] if x[_ACTION] != task.NONE else -1.0])

    @staticmethod
    def chosen(x: np.ndarray) -> int:
        """The cube of the cycle in progress, or -1."""
        return int(x[_CUBE]) if int(x[_MODE]) != W_WAIT else -1

    @staticmethod
    def mode(x: np.ndarray) -> str:
        return MODE_NAMES[int(x[_MODE])]

    # ------------------------------------------------------------------------- decisions
    def choose(self, obs: Observation, attempts: np.ndarray) -> tuple[int, int] | None:
        """``(action, cube)`` to start a cycle with, or None to wait (the robot is idle)."""
        prm = self.params
        phase, phase_start = self.human_phase(obs)
        if prm.method == TURN_TAKING:  # the trigger first: the cubes only once it fires
            waited = obs.t - phase_start >= prm.idle_patience - 1e-9
            if not (phase == task.RETREAT or (phase == task.IDLE and waited)):
                return None
            cand = candidates(obs, attempts, prm)
            if not np.any(cand):
                return None
            return task.PICK_AND_PLACE, nearest_base(cand, obs.positions, self.base_xy)
        cand = candidates(obs, attempts, prm)
        if not np.any(cand):
            return None
        p = obs.probabilities
        if phase in _BUSY_HUMAN:
            # The person carries its cube to the box: no cube on the table is its target, so
            # the robot may reach for one away from the hand (the box stays gated); but not for
            # one its last reach still makes likely (a "grasp" read where the hand stopped
            # short of its cube, say, whose reach may go on). The cube's own probability: a
            # flat posterior over a cluster makes no cube likely.
            if p is not None:
                cand = cand & (p[: self.n] <= prm.likely_threshold)
                if not np.any(cand):
                    return None
            return task.PICK, nearest_base(cand, obs.positions, self.base_xy)
        if p is not None:
            r = risk(p, obs.positions, obs.valid, prm.conflict_distance)
            safe = cand & (r < prm.threshold)
            if np.any(safe):
                if prm.path_choice:
                    cube = choose_path_clearance(
                        safe, p, obs.positions, obs.valid, self.base_xy, obs.hand
                    )
                else:
                    cube = choose_farthest(
                        safe, p, obs.positions, obs.valid, self.base_xy, prm.likely_threshold
                    )
                return task.PICK, cube
            if phase == task.REACH:
                return None
            unlikely = cand & (r <= prm.likely_threshold)
            if np.any(unlikely):
                lowest = unlikely & (r <= r[unlikely].min() + 1e-12)
                return task.PICK, nearest_base(lowest, obs.positions, self.base_xy)
            patient = phase == task.IDLE and obs.t - phase_start >= prm.idle_patience - 1e-9
            if not patient:
                return None
        elif phase == task.REACH:
            return None
        return task.PICK, nearest_base(cand, obs.positions, self.base_xy)

    def should_abort(self, obs: Observation, cube: int) -> bool:
        """Intent only: the human reaches and the robot's cube became likely."""
        if self.params.method != INTENT or self.human_phase(obs)[0] != task.REACH:
            return False
        if obs.probabilities is None:
            return False
        r = risk(obs.probabilities, obs.positions, obs.valid, self.params.conflict_distance)
        return bool(r[cube] > self.params.likely_threshold)

    # ---------------------------------------------------------------------------- update
    def step(self, x_old: np.ndarray, obs: Observation) -> np.ndarray:
        """The state after one update period."""
        x = np.asarray(x_old, dtype=float).copy()
        status = np.asarray(obs.robot_status, dtype=float).tolist()
        done = status[task.STATUS_DONE] > 0.5
        waiting = status[task.STATUS_WAITING] > 0.5
        robot_phase = int(round(status[task.STATUS_PHASE]))
        held = int(round(status[task.STATUS_HELD]))
        mode, cube = int(x[_MODE]), int(x[_CUBE])
        stopped = self._stopped_for(x, obs)
        if mode in (W_REACH, W_PLACE) and not done and int(round(status[task.STATUS_CUBE])) == cube:
            x[_ACCEPTED] = 1.0
        accepted = x[_ACCEPTED] > 0.5
        if mode == W_WAIT:
            if done:
                start = self.choose(obs, x[_ATTEMPTS : _ATTEMPTS + self.n])
                if start is not None:
                    action, cube = start
                    x[_MODE] = W_PLACE if action == task.PICK_AND_PLACE else W_REACH
                    x[_ACTION], x[_CUBE], x[_ACCEPTED] = action, cube, 0.0
                    x[_ATTEMPTS + cube] += 1
        elif mode == W_REACH:
            if accepted and done:
                self._end(x)
            elif accepted and waiting:
                x[_MODE] = W_HOLD
                self._release_if_allowed(x, obs)
            elif (
                accepted
                and robot_phase in (task.REACH, task.GRASP)
                and held != cube
                and (
                    self.should_abort(obs, cube)
                    or stopped >= self.params.yield_after - 1e-9
                    or self._stuck(obs)
                )
            ):
                self._abort(x)
        elif mode == W_HOLD:
            if done:
                self._end(x)
            elif waiting:
                self._release_if_allowed(x, obs)
        elif mode == W_PLACE:
            if accepted and done:
                self._end(x)
            elif (
                accepted
                and robot_phase in (task.REACH, task.GRASP)
                and held != cube
                and (stopped >= self.params.yield_after - 1e-9 or self._stuck(obs))
            ):
                self._abort(x)
        elif mode == W_ABORT:
            if done:
                self._end(x)
            elif waiting:  # the grasp closed before the abort arrived: carry on
                x[_MODE], x[_ACTION] = W_HOLD, task.PICK
                self._release_if_allowed(x, obs)
        return x

    def _release_if_allowed(self, x: np.ndarray, obs: Observation) -> None:
        if self.box_open(self.human_phase(obs)[0]):
            x[_MODE], x[_ACTION] = W_PLACE, task.PICK_AND_PLACE

    @staticmethod
    def _abort(x: np.ndarray) -> None:
        x[_MODE], x[_ACTION] = W_ABORT, task.ABORT
        x[-1] += 1

    def _stuck(self, obs: Observation) -> bool:
        """The robot's reach or grasp has lasted ``robot_reach_timeout``: it does not get there
        (a gripper pressed against a neighbouring cube, say), so it gives the cube up."""
        since = float(np.asarray(obs.robot_status, dtype=float)[task.STATUS_PHASE_START])
        return obs.t - since >= self.params.robot_reach_timeout - 1e-9

    def _stopped_for(self, x: np.ndarray, obs: Observation) -> float:
        """How long the safety monitor has held the robot stopped or creeping (its speed scale
        below :data:`YIELD_SCALE`), s (0: it may move); keeps when that began in ``x``."""
        since = _ATTEMPTS + self.n
        if obs.speed_scale >= YIELD_SCALE:
            x[since] = -1.0
            return 0.0
        if x[since] < 0.0:
            x[since] = obs.t
        return obs.t - x[since]

    @staticmethod
    def _end(x: np.ndarray) -> None:
        x[_MODE], x[_ACTION], x[_CUBE], x[_ACCEPTED] = W_WAIT, task.NONE, -1.0, 0.0


class AnticipationSupervisor(LeafSystem):
    """The ``turn_taking`` or ``intent`` supervisor (see the module docstring for the rules).

    Args:
        params: the :class:`SupervisorParams` (the method and its thresholds).
        cube_count: how many cubes there are (N).
        box: the :class:`~systems.packing_task.BoxRegion` (cubes in it are never chosen).
        base_xy: the robot base's (x, y) in world; nearer cubes go first.
        period: the update period, s (the robot controller's).
    """

    def __init__(
        self,
        params: SupervisorParams,
        cube_count: int,
        box: task.BoxRegion,
        base_xy,
        period: float = CONTROL_PERIOD,
    ):
        super().__init__()
        if cube_count < 1:
            raise ValueError(f"cube_count must be at least 1, got {cube_count}")
        self.core = SupervisorCore(cube_count, base_xy, params)
        self._box = box
        n = int(cube_count)
        self._n = n
        self._probabilities = self.DeclareVectorInputPort("object_probabilities", n + 1)
        self._phase = self.DeclareVectorInputPort("human_phase", 1)
        self._phase_start = self.DeclareVectorInputPort("human_phase_start", 1)
        self._positions = self.DeclareVectorInputPort("object_positions", 3 * n)
        self._confidence = self.DeclareVectorInputPort("object_confidence", n)
        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self._status = self.DeclareVectorInputPort("robot_status", task.STATUS_SIZE)
        self._scale = self.DeclareVectorInputPort("speed_scale", 1)
        self._state = self.DeclareDiscreteState(self.core.initial_state())
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        xd = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "task_command",
            BasicVector(task.COMMAND_SIZE),
            lambda context, out: out.SetFromVector(self.core.command(self._x(context))),
            xd,
        )
        self.DeclareVectorOutputPort(
            "chosen_cube",
            BasicVector(1),
            lambda context, out: out.SetAtIndex(0, self.core.chosen(self._x(context))),
            xd,
        )
        self.DeclareVectorOutputPort(
            "aborts",
            BasicVector(1),
            lambda context, out: out.SetAtIndex(0, self.core.aborts(self._x(context))),
            xd,
        )

    @property
    def params(self) -> SupervisorParams:
        return self.core.params

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def mode(self, context) -> str:
        """The current state's name (``wait``, ``reach``, ``hold``, ``place``, ``abort``)."""
        return self.core.mode(self._x(context))

    def aborts(self, context) -> int:
        """How many ``ABORT`` commands have been sent."""
        return self.core.aborts(self._x(context))

    def attempts(self, context) -> np.ndarray:
        """How many times each cube has been commanded."""
        return self._x(context)[_ATTEMPTS : _ATTEMPTS + self._n].copy()

    def observation(self, context) -> Observation:
        """The inputs as the core sees them."""
        read = _PortObservation(self, context)
        return Observation(**{f.name: getattr(read, f.name) for f in dc.fields(Observation)})

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(self.core.initial_state())

    def _update(self, context, discrete_state):
        # The inputs are read as the step uses them: most periods need the robot's status and
        # the human phase only, not the cubes, the hand or the posterior (nor its estimator).
        x = self.core.step(self._x(context), _PortObservation(self, context))
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)


class _PortObservation:
    """The :class:`Observation` of an :class:`AnticipationSupervisor`'s Context, each field
    read from the input ports on first use (once)."""

    def __init__(self, system: AnticipationSupervisor, context):
        self._sys, self._context = system, context
        self.t = context.get_time()

    @functools.cached_property
    def positions(self) -> np.ndarray:
        n = self._sys._n
        return np.asarray(self._sys._positions.Eval(self._context), dtype=float).reshape(n, 3)

    @functools.cached_property
    def valid(self) -> np.ndarray:
        valid = np.all(np.isfinite(self.positions), axis=1)
        confidence = self._sys._confidence
        if confidence.HasValue(self._context):
            valid &= np.asarray(confidence.Eval(self._context)) >= self._sys.params.min_confidence
        return valid

    @functools.cached_property
    def in_box(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return self._sys._box.contains(self.positions) & self.valid

    @functools.cached_property
    def probabilities(self) -> np.ndarray | None:
        port = self._sys._probabilities
        if not port.HasValue(self._context):
            return None
        return valid_probabilities(port.Eval(self._context), self._sys._n)

    @functools.cached_property
    def hand(self) -> np.ndarray:
        port = self._sys._hand
        if not port.HasValue(self._context):
            return np.full(3, np.nan)
        return np.asarray(port.Eval(self._context), dtype=float)

    @functools.cached_property
    def human_phase(self) -> int:
        phase = float(self._sys._phase.Eval(self._context)[0])
        return int(round(phase)) if math.isfinite(phase) else -1

    @functools.cached_property
    def human_phase_start(self) -> float:
        return float(self._sys._phase_start.Eval(self._context)[0])

    @functools.cached_property
    def robot_status(self) -> np.ndarray:
        return np.asarray(self._sys._status.Eval(self._context), dtype=float)

    @functools.cached_property
    def speed_scale(self) -> float:
        port = self._sys._scale
        return float(port.Eval(self._context)[0]) if port.HasValue(self._context) else 1.0
