"""Fluency metrics of one run, from the task logger's phase record (``TaskLog.phases``).

The paper's figures, in seconds (Felip et al., "Our definitions"), and Hoffman's (2019, IEEE
THMS 49(3)), as fractions of the total time ``T``. Everything is computed inside T's window
``[first_motion, finish_time]``; what lies outside it (the idle before anyone moved) is ignored.

Definitions, fixed here so every method is scored the same way:

* **active**: an agent is active while its phase is anything but ``idle`` (reach, grasp,
  transport, release, retreat); **idle** is the rest of the window (its ``idle`` phases, and any
  part of the window its record does not cover).
* **cycle**: a run of contiguous non-idle phases of one agent, from a reach to the idle, a gap or
  the next reach after other phases (normally reach .. retreat, one pick-and-place; an aborted
  reach-retreat counts as a cycle too). Its **end** is the end of its retreat (of its last phase
  if it has none).
* ``RI_total`` / ``HI_total``: the robot's / human's idle time in the window, s. ``RI`` / ``HI``:
  that total over the agent's number of cycles (the mean idle gap per pick-and-place cycle, as
  the paper's Table I); None when the agent made no cycle (the robot in ``solo_human``), whose
  total is then the whole of T.
* ``FD``: the mean over the robot's reaches of (reach start - the end of the human cycle in
  progress at that moment; if the human is idle, of its last cycle that ended). Reaches with no
  human cycle started before them are left out; None when none is left.
* ``H_IDLE`` / ``R_IDLE``: idle time over T (1.0 for an agent that never moved); ``C_ACT``: time
  both are active over T.
* ``F_DEL``: for every cycle start of either agent, the start minus the end of the other agent's
  latest cycle started before it (negative while that one is still under way: concurrent work),
  summed over both agents and divided by T; None when no cycle has such a partner (a solo run).
* **Waiting counted as idle** (``RI_with_waiting``, ``HI_with_waiting``,
  ``RI_total_with_waiting``, ``HI_total_with_waiting``, ``R_IDLE_with_waiting``,
  ``H_IDLE_with_waiting``): the same figures with the agent's ``waiting`` intervals (its status's
  waiting bit: the robot holding a lifted cube until it may place it, the person holding a cube
  while the robot occupies the box) taken out of its active time. The paper's form above counts
  such a wait as activity, since it lies inside a grasp or transport phase; an agent that only
  waits does nothing for the task, so this form counts it as idle. Without waiting records the
  two forms are equal.
* ``robot_idle_at_reach_onset``: the share of the person's reach onsets (the first reach of each
  of its cycles in the window) at which the robot is idle (its phase ``idle``, or not recorded):
  how often the robot has nothing under way when a prediction could start it; None without a
  human reach. ``robot_starts_in_human_reach``: the share of the robot's cycle starts that fall
  in a reach of the person's (when only a prediction of the person's target tells the robot
  which cubes are safe); None without a robot cycle.

Every figure is a float or None, never NaN, so the dictionary goes into ``summary.json`` as is.
The numerical core is plain Python on the phase lists; no Drake needed.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Mapping, Sequence

_IDLE = "idle"
_REACH = "reach"
_RETREAT = "retreat"
_CONTIGUOUS = 1e-6  # s: phases this close end-to-start belong to one cycle


@dc.dataclass(frozen=True)
class Cycle:
    """One pick-and-place cycle of an agent: its first phase's start, its retreat's end."""

    start: float
    end: float


@dc.dataclass(frozen=True)
class FluencyMetrics:
    """The run's fluency figures (see the module docstring); every value a float or None."""

    T: float | None
    FD: float | None
    RI: float | None
    HI: float | None
    RI_total: float | None
    HI_total: float | None
    H_IDLE: float | None
    R_IDLE: float | None
    C_ACT: float | None
    F_DEL: float | None
    robot_cycles: float | None
    human_cycles: float | None
    RI_with_waiting: float | None = None
    HI_with_waiting: float | None = None
    RI_total_with_waiting: float | None = None
    HI_total_with_waiting: float | None = None
    R_IDLE_with_waiting: float | None = None
    H_IDLE_with_waiting: float | None = None
    robot_idle_at_reach_onset: float | None = None
    robot_starts_in_human_reach: float | None = None

    def as_dict(self) -> dict[str, float | None]:
        return dc.asdict(self)


def cycles(records: Sequence[Sequence]) -> list[Cycle]:
    """The agent's cycles from its ``[phase name, start, end, cube]`` records (in time order)."""
    out: list[Cycle] = []
    start = end = retreat_end = last = None
    for name, s, e, _cube in records:
        s, e = float(s), float(e)
        if name == _IDLE:
            if start is not None:
                out.append(Cycle(start, retreat_end if retreat_end is not None else end))
            start = end = retreat_end = None
            continue
        # A gap, or a reach right after another phase, starts a new cycle.
        if start is not None and (s > end + _CONTIGUOUS or (name == _REACH and last != _REACH)):
            out.append(Cycle(start, retreat_end if retreat_end is not None else end))
            start = retreat_end = None
        if start is None:
            start = s
        end, last = e, name
        if name == _RETREAT:
            retreat_end = e
    if start is not None:
        out.append(Cycle(start, retreat_end if retreat_end is not None else end))
    return out


def _active_intervals(records: Sequence[Sequence], t0: float, t1: float) -> list[tuple]:
    """The agent's non-idle intervals clipped to ``[t0, t1]``."""
    out = []
    for name, s, e, _cube in records:
        s, e = max(float(s), t0), min(float(e), t1)
        if name != _IDLE and e > s:
            out.append((s, e))
    return out


def _length(intervals: list[tuple]) -> float:
    return sum(e - s for s, e in intervals)


def _subtract(intervals: list[tuple], holes: Sequence[Sequence]) -> list[tuple]:
    """``intervals`` (disjoint) with every ``holes`` interval ``[start, end]`` cut out."""
    out = list(intervals)
    for hs, he in holes:
        hs, he = float(hs), float(he)
        if he <= hs:
            continue
        cut = []
        for s, e in out:
            if he <= s or hs >= e:
                cut.append((s, e))
                continue
            if hs > s:
                cut.append((s, hs))
            if he < e:
                cut.append((he, e))
        out = cut
    return out


def _overlap(a: list[tuple], b: list[tuple]) -> float:
    """Total time covered by both interval lists (each list's intervals are disjoint)."""
    return sum(max(0.0, min(e1, e2) - max(s1, s2)) for s1, e1 in a for s2, e2 in b)


def _paired_end(start: float, partner: list[Cycle]) -> float | None:
    """The end of the partner's latest cycle started at or before ``start``; None if none.

    That cycle is the one in progress at ``start`` or, if the partner is idle then, the last
    one that ended (cycles of one agent do not overlap)."""
    before = [c for c in partner if c.start <= start + 1e-12]
    return before[-1].end if before else None


def _phase_at(records: Sequence[Sequence], t: float) -> str:
    """The agent's phase at ``t`` (a phase starting at ``t`` counts; none recorded: idle)."""
    for name, s, e, _cube in records:
        if float(s) <= t < float(e):
            return name
    return _IDLE


def reach_onsets(records: Sequence[Sequence], t0: float, t1: float) -> list[float]:
    """The starts of the agent's cycles that begin with a reach, within ``[t0, t1)``."""
    return [
        c.start
        for c in cycles(records)
        if t0 - 1e-12 <= c.start < t1
        and any(n == _REACH and abs(float(s) - c.start) < _CONTIGUOUS for n, s, _, _ in records)
    ]


_WAIT = "_with_waiting"  # the suffix of the figures with waiting counted as idle


def _idle_figures(
    ri_total: float, hi_total: float, n_robot: int, n_human: int, T: float, suffix: str = ""
) -> dict[str, float | None]:
    """RI, HI (per cycle; None without cycles), their totals and R_IDLE, H_IDLE (over T) from
    the idle totals, keyed with ``suffix``."""
    figures = {
        "RI": ri_total / n_robot if n_robot else None,
        "HI": hi_total / n_human if n_human else None,
        "RI_total": ri_total,
        "HI_total": hi_total,
        "R_IDLE": ri_total / T,
        "H_IDLE": hi_total / T,
    }
    return {name + suffix: value for name, value in figures.items()}


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def fluency_metrics(
    phases: Mapping[str, Sequence[Sequence]],
    first_motion: float | None,
    finish_time: float | None,
    waiting: Mapping[str, Sequence[Sequence]] | None = None,
) -> FluencyMetrics:
    """The fluency figures of a run from ``phases`` (agent -> ``[[name, start, end, cube]]``,
    agents ``robot`` and ``human``) over T's window ``[first_motion, finish_time]``;
    ``waiting`` (agent -> ``[[start, end]]``, the task logger's ``waits``; None or a missing
    agent: no waiting) gives the figures with waiting counted as idle.

    An unfinished run (either bound None) or an empty window gives every figure None.
    """
    for agent in ("robot", "human"):
        if agent not in phases:
            raise ValueError(f"fluency_metrics: phases has no '{agent}' record")
    if first_motion is None or finish_time is None or finish_time <= first_motion:
        return FluencyMetrics(*([None] * len(dc.fields(FluencyMetrics))))
    t0, t1 = float(first_motion), float(finish_time)
    T = t1 - t0
    robot, human = phases["robot"], phases["human"]
    robot_cycles, human_cycles = cycles(robot), cycles(human)
    robot_active, human_active = _active_intervals(robot, t0, t1), _active_intervals(human, t0, t1)
    ri_total = T - _length(robot_active)
    hi_total = T - _length(human_active)
    waiting = waiting or {}
    ri_total_w = T - _length(_subtract(robot_active, waiting.get("robot") or []))
    hi_total_w = T - _length(_subtract(human_active, waiting.get("human") or []))

    # FD: robot reaches against the human cycle in progress (or the last one ended).
    fd = []
    for name, s, _e, _cube in robot:
        if name == _REACH:
            end = _paired_end(float(s), human_cycles)
            if end is not None:
                fd.append(float(s) - end)

    onsets = reach_onsets(human, t0, t1)
    robot_idle = [_phase_at(robot, t) == _IDLE for t in onsets]
    in_reach = [_phase_at(human, c.start) == _REACH for c in robot_cycles if t0 <= c.start < t1]

    delays = []
    for own, other in ((robot_cycles, human_cycles), (human_cycles, robot_cycles)):
        for c in own:
            end = _paired_end(c.start, other)
            if end is not None:
                delays.append(c.start - end)

    return FluencyMetrics(
        T=T,
        FD=_mean(fd),
        **_idle_figures(ri_total, hi_total, len(robot_cycles), len(human_cycles), T),
        C_ACT=_overlap(robot_active, human_active) / T,
        F_DEL=sum(delays) / T if delays else None,
        robot_cycles=float(len(robot_cycles)),
        human_cycles=float(len(human_cycles)),
        **_idle_figures(ri_total_w, hi_total_w, len(robot_cycles), len(human_cycles), T, _WAIT),
        robot_idle_at_reach_onset=sum(robot_idle) / len(robot_idle) if robot_idle else None,
        robot_starts_in_human_reach=sum(in_reach) / len(in_reach) if in_reach else None,
    )
