"""Where the simulated person looks around one reach (plain core, seeded).

One pure function, :func:`reach_fixations`, from the person's plan for a reach (the target, the
other cubes it might take, where gaze rests before, a robot tool nearby or not) and a numpy
Generator to the fixation schedule: start times relative to the hand's onset, points, and what
each fixation is on. The simulated person (:class:`systems.simulated_human.SimulatedHumanCore`)
and the accuracy study (``hrc evaluate-intent``) both draw their gaze from it.

What people do (the defaults, scenario ``human`` section):

* the first fixation on the target leads the hand by ``lead`` s (uniform; about 0.5 s: Land,
  Mennie & Rusted 1999; Johansson et al. 2001), and gaze leaves the target for the box as the
  grasp closes (Johansson et al. 2001);
* a look-ahead fixation on a cube to be used later precedes ``look_ahead_rate`` of the reaches,
  ``look_ahead_time`` s before the onset (about 20 %, seconds early: Mennie, Hayhoe & Sullivan
  2007);
* when the choice is free, ``decision_rate`` of the reaches start with decision glances at one to
  three candidate cubes (Huang et al. 2015), drawn by the person's own choice weights;
* a monitoring glance at the robot's tool during ``robot_glance_rate`` of the reaches when the
  robot moves near;
* ``no_fixation_rate`` of the reaches have no target fixation at all: gaze stays where it was.

The look-ahead, decision and robot shares and the no-fixation share have no published figure for
this task; they are parameters to sweep.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

# What a fixation is on.
REST, TARGET, CANDIDATE, LOOK_AHEAD, ROBOT, BOX = range(6)
KIND_NAMES = ("rest", "target", "candidate", "look_ahead", "robot", "box")


@dc.dataclass(frozen=True)
class GazeBehaviour:
    """The person's gaze around a reach (s, shares in [0, 1])."""

    lead: tuple[float, float] = (0.4, 0.7)  # s, uniform: target fixation before the onset
    look_ahead_rate: float = 0.2  # share of reaches after a look-ahead fixation
    look_ahead_time: tuple[float, float] = (1.0, 3.0)  # s before the onset, uniform
    decision_rate: float = 0.5  # share of reaches with decision glances
    decision_glances: tuple[int, int] = (1, 3)  # how many, uniform integers
    glance_duration: tuple[float, float] = (0.15, 0.35)  # s, uniform, every glance
    robot_glance_rate: float = 0.3  # share of reaches with a glance at a robot moving near
    no_fixation_rate: float = 0.05  # share of reaches without a target fixation

    @classmethod
    def ideal(cls, lead: tuple[float, float] = (0.4, 0.7)) -> GazeBehaviour:
        """Gaze on the target only, for every reach (an oracle: the comparison preset)."""
        return cls(
            lead=lead, look_ahead_rate=0.0, decision_rate=0.0, robot_glance_rate=0.0,
            no_fixation_rate=0.0,
        )  # fmt: skip


@dc.dataclass(frozen=True)
class Fixations:
    """A schedule: ``starts`` (k,) s relative to the onset, increasing; ``points`` (k, 3) world;
    ``kinds`` (k,) of :data:`KIND_NAMES`; ``begin`` s: when the decision starts (the first
    decision glance, else the target fixation; a look-ahead comes before it). A fixation lasts
    until the next one starts."""

    starts: np.ndarray
    points: np.ndarray
    kinds: np.ndarray
    begin: float

    def absolute(self, onset: float) -> np.ndarray:
        """Rows ``(t_start, x, y, z)`` with the onset at ``onset`` s (for
        :func:`systems.perception.fixation_schedule`)."""
        return np.column_stack([self.starts + onset, self.points])


def reach_fixations(
    rng,
    behaviour: GazeBehaviour,
    target,
    rest,
    box,
    grasp: float,
    candidates=None,
    candidate_weights=None,
    robot=None,
) -> Fixations:
    """The fixations of one reach, times relative to the hand's onset (see the module doc).

    Args:
        rng: a numpy Generator (or seed).
        behaviour: :class:`GazeBehaviour`.
        target: the cube reached for (3,).
        rest: where gaze is before (3,): the box after the last release, or home.
        box: where gaze goes as the grasp closes (3,).
        grasp: s from the onset to the grasp (the reach's duration).
        candidates: other cubes the person may take (m, 3) (None: no decision or look-ahead).
        candidate_weights: the person's choice weight of each candidate (None: equal).
        robot: the robot's tool (3,) when it moves near during this reach, else None.

    Every draw is made whether used or not, so changing one share leaves the other draws alone.
    """
    b = behaviour
    rng = np.random.default_rng(rng)
    target, rest, box = (np.asarray(v, dtype=float).reshape(3) for v in (target, rest, box))
    cand = np.zeros((0, 3)) if candidates is None else np.asarray(candidates, float).reshape(-1, 3)
    u = rng.random(4)  # look-ahead, decision, robot, no fixation
    lead = rng.uniform(*b.lead)
    n_glances = int(rng.integers(b.decision_glances[0], b.decision_glances[1] + 1))
    durations = rng.uniform(*b.glance_duration, size=b.decision_glances[1] + 2)
    ahead_time = rng.uniform(*b.look_ahead_time)
    robot_at = rng.uniform(0.1, 0.7)  # share of the reach at which the robot glance starts
    if len(cand):
        w = np.ones(len(cand)) if candidate_weights is None else np.asarray(candidate_weights)
        w = np.asarray(w, dtype=float).reshape(len(cand))
        picks = rng.choice(len(cand), size=n_glances + 1, p=w / w.sum())
    rows = [(-np.inf, rest, REST)]
    first = -lead  # the earliest fixation of the reach so far
    if len(cand) and u[1] < b.decision_rate:
        t = first
        glances = []
        for k in range(n_glances):
            t -= durations[k]
            glances.append((t, cand[picks[k]], CANDIDATE))
        first = t
        rows.extend(reversed(glances))
    if len(cand) and u[0] < b.look_ahead_rate:
        dur = durations[-1]
        start = min(-ahead_time, first - dur - 0.05)
        rows.extend([(start, cand[picks[-1]], LOOK_AHEAD), (start + dur, rest, REST)])
    no_target = u[3] < b.no_fixation_rate
    rows.append((-lead, rest if no_target else target, REST if no_target else TARGET))
    if robot is not None and u[2] < b.robot_glance_rate:
        t = robot_at * grasp
        dur = min(durations[-2], 0.9 * (grasp - t))
        back = rows[-1]
        rows.extend([(t, np.asarray(robot, float).reshape(3), ROBOT), (t + dur, back[1], back[2])])
    rows.append((grasp, box, BOX))
    rows.sort(key=lambda r: r[0])
    starts = np.array([r[0] for r in rows])
    starts[0] = min(starts[1] - 1.0, -10.0)  # "before": far enough back for any window
    return Fixations(
        starts, np.array([r[1] for r in rows], dtype=float), np.array([r[2] for r in rows]), first
    )
