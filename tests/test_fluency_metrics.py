"""Fluency metrics on handcrafted phase logs whose answers are worked out by hand below."""

import json

import numpy as np
import pytest

from diagrams.collaboration import SimulationResult
from systems.fluency_metrics import cycles, fluency_metrics
from systems.task_logger import TaskLog

PHASES = ("reach", "grasp", "transport", "release", "retreat")
HUMAN = (0.8, 0.3, 0.9, 0.2, 0.8)  # a 3.0 s pick-and-place, retreat 0.8 s
ROBOT = (1.0, 0.4, 1.2, 0.3, 1.1)  # a 4.0 s pick-and-place


def agent_log(starts, durations, finish):
    """``TaskLog.phases`` rows of one agent: a cycle of ``durations`` at each start, idle
    between (and before, from t = 0), up to ``finish``."""
    rows, t = [], 0.0
    for cube, start in enumerate(starts):
        if start > t + 1e-12:
            rows.append(["idle", t, start, -1])
        t = start
        for name, d in zip(PHASES, durations, strict=True):
            rows.append([name, round(t, 9), round(t + d, 9), cube])
            t = round(t + d, 9)
    if finish > t + 1e-12:
        rows.append(["idle", t, finish, -1])
    return rows


def test_turn_taking_log_gives_fd_of_minus_one_retreat():
    # Human cycles [0, 3.0] and [4.3, 7.3] (retreats from 2.2 and 6.5); the robot starts at each
    # human retreat start: [2.2, 6.2] and [6.5, 10.5]; the run ends at 10.5.
    phases = {
        "human": agent_log([0.0, 4.3], HUMAN, 10.5),
        "robot": agent_log([2.2, 6.5], ROBOT, 10.5),
    }
    m = fluency_metrics(phases, 0.0, 10.5)
    assert m.T == pytest.approx(10.5)
    # 2.2 - 3.0 and 6.5 - 7.3: minus one human retreat (0.8 s).
    assert m.FD == pytest.approx(-0.8)
    # Robot idle 0-2.2 and 6.2-6.5 = 2.5 s over 2 cycles; human 3.0-4.3 and 7.3-10.5 = 4.5 s.
    assert m.RI_total == pytest.approx(2.5) and m.RI == pytest.approx(1.25)
    assert m.HI_total == pytest.approx(4.5) and m.HI == pytest.approx(2.25)
    assert m.R_IDLE == pytest.approx(2.5 / 10.5) and m.H_IDLE == pytest.approx(4.5 / 10.5)
    # Both active: 2.2-3.0, 4.3-6.2, 6.5-7.3 = 3.5 s.
    assert m.C_ACT == pytest.approx(3.5 / 10.5)
    # Delays: robot 2.2-3.0, 6.5-7.3; human 4.3-6.2 (its start at 0 has no robot cycle before).
    assert m.F_DEL == pytest.approx((-0.8 - 0.8 - 1.9) / 10.5)
    assert (m.robot_cycles, m.human_cycles) == (2.0, 2.0)


def test_anticipating_log_gives_fd_of_about_minus_a_cycle():
    # Equal 3.0 s cycles: human at 0 and 3.2, the robot 0.4 s into each human reach.
    robot = (0.7, 0.3, 1.0, 0.2, 0.8)
    phases = {
        "human": agent_log([0.0, 3.2], HUMAN, 6.6),
        "robot": agent_log([0.4, 3.6], robot, 6.6),
    }
    m = fluency_metrics(phases, 0.0, 6.6)
    assert m.FD == pytest.approx(-2.6)  # 0.4 - 3.0 and 3.6 - 6.2: a cycle less 0.4 s
    assert m.RI_total == pytest.approx(0.6) and m.RI == pytest.approx(0.3)  # 0-0.4, 3.4-3.6
    assert m.HI_total == pytest.approx(0.6) and m.HI == pytest.approx(0.3)  # 3.0-3.2, 6.2-6.6
    assert m.C_ACT == pytest.approx((2.6 + 0.2 + 2.6) / 6.6)
    assert m.F_DEL == pytest.approx((-2.6 - 2.6 - 0.2) / 6.6)


def test_solo_log_leaves_the_idle_partner_undefined_per_cycle_but_idle_throughout():
    # The human alone, two back-to-back cycles then one more: [0, 3], [3, 6], [6.5, 9.5].
    phases = {"human": agent_log([0.0, 3.0, 6.5], HUMAN, 9.5), "robot": [["idle", 0.0, 9.5, -1]]}
    m = fluency_metrics(phases, 0.0, 9.5)
    assert m.human_cycles == 3.0 and m.robot_cycles == 0.0
    assert m.HI_total == pytest.approx(0.5) and m.HI == pytest.approx(0.5 / 3)
    assert m.RI is None and m.RI_total == pytest.approx(9.5) and m.R_IDLE == pytest.approx(1.0)
    assert m.C_ACT == 0.0 and m.FD is None and m.F_DEL is None
    json.dumps(m.as_dict(), allow_nan=False)  # None, never NaN


def test_only_the_window_counts_and_an_unfinished_run_has_no_figures():
    # The human starts at 1.0 (first motion); its idle before that is outside T.
    phases = {"human": agent_log([1.0], HUMAN, 4.0), "robot": [["idle", 0.0, 4.0, -1]]}
    m = fluency_metrics(phases, 1.0, 4.0)
    assert m.T == pytest.approx(3.0) and m.HI_total == pytest.approx(0.0)
    assert m.H_IDLE == pytest.approx(0.0) and m.R_IDLE == pytest.approx(1.0)
    empty = fluency_metrics(phases, 1.0, None)
    assert all(v is None for v in empty.as_dict().values())
    with pytest.raises(ValueError, match="no 'robot' record"):
        fluency_metrics({"human": []}, 0.0, 1.0)


def test_cycles_split_at_idle_and_at_a_reach_after_a_retreat_and_end_at_the_retreat():
    rows = agent_log([0.0, 3.0], HUMAN, 7.0)
    assert [(c.start, c.end) for c in cycles(rows)] == [(0.0, 3.0), (3.0, 6.0)]
    # An aborted cycle (reach, retreat) is a cycle; one cut off by the window ends at its last
    # phase.
    rows = [["reach", 0.0, 0.5, 1], ["retreat", 0.5, 1.0, 1], ["idle", 1.0, 2.0, -1]]
    rows += [["reach", 2.0, 2.6, 2], ["grasp", 2.6, 2.9, 2]]
    assert [(c.start, c.end) for c in cycles(rows)] == [(0.0, 1.0), (2.0, 2.9)]


def test_summary_json_carries_the_metrics_and_box_conflicts():
    phases = {
        "human": agent_log([0.0, 4.3], HUMAN, 10.5),
        "robot": agent_log([2.2, 6.5], ROBOT, 10.5),
    }
    log = TaskLog(True, 10.5, 0.0, 10.5, 2, phases, 0.2, 1, box_conflicts=3)
    poses = np.zeros((2, 7))
    summary = SimulationResult("intent", 0, 10.6, 1.0, poses, poses, log).summary()
    text = json.dumps(summary, allow_nan=False)
    assert json.loads(text)["FD"] == pytest.approx(-0.8)
    assert summary["T"] == 10.5 and summary["RI"] == pytest.approx(1.25)
    assert summary["C_ACT"] == pytest.approx(1 / 3) and summary["box_conflicts"] == 3
    assert summary["conflicts"] == 1
    timeout = TaskLog(False, None, 0.0, None, 1, phases, None, 0)
    summary = SimulationResult("intent", 0, 5.0, 1.0, poses, poses, timeout).summary()
    assert summary["FD"] is None and summary["H_IDLE"] is None and summary["box_conflicts"] == 0


def test_waiting_counts_as_idle_in_the_new_form_and_as_activity_in_the_papers():
    # The turn-taking log above (T 10.5 s); the human waits 0.5 s inside its first cycle
    # ([0.9, 1.4] within 0-3.0) and the robot 0.4 s in its first transport (3.6-4.8:
    # [4.0, 4.4]) plus a wait that straddles the run's end ([10.4, 10.7]: 0.1 s inside T).
    phases = {
        "human": agent_log([0.0, 4.3], HUMAN, 10.5),
        "robot": agent_log([2.2, 6.5], ROBOT, 10.5),
    }
    waiting = {"human": [[0.9, 1.4]], "robot": [[4.0, 4.4], [10.4, 10.7]]}
    m = fluency_metrics(phases, 0.0, 10.5, waiting)
    # The paper's form is unchanged by waiting.
    assert m.RI_total == pytest.approx(2.5) and m.HI_total == pytest.approx(4.5)
    assert m.RI == pytest.approx(1.25) and m.H_IDLE == pytest.approx(4.5 / 10.5)
    # With waiting as idle: robot 2.5 + 0.4 + 0.1 = 3.0 s, human 4.5 + 0.5 = 5.0 s.
    assert m.RI_total_with_waiting == pytest.approx(3.0)
    assert m.HI_total_with_waiting == pytest.approx(5.0)
    assert m.RI_with_waiting == pytest.approx(1.5) and m.HI_with_waiting == pytest.approx(2.5)
    assert m.R_IDLE_with_waiting == pytest.approx(3.0 / 10.5)
    assert m.H_IDLE_with_waiting == pytest.approx(5.0 / 10.5)
    # A wait over an idle phase adds nothing (already idle): the human's 3.0-4.3 gap.
    m = fluency_metrics(phases, 0.0, 10.5, {"human": [[3.2, 3.8]]})
    assert m.HI_total_with_waiting == pytest.approx(4.5)
    # No waiting record: both forms agree.
    m = fluency_metrics(phases, 0.0, 10.5)
    assert m.RI_with_waiting == m.RI and m.HI_total_with_waiting == m.HI_total
    assert m.H_IDLE_with_waiting == m.H_IDLE


def test_summary_json_has_both_idle_forms_from_the_loggers_waits():
    phases = {
        "human": agent_log([0.0, 4.3], HUMAN, 10.5),
        "robot": agent_log([2.2, 6.5], ROBOT, 10.5),
    }
    waits = {"robot": [[4.0, 4.4]], "human": [[0.9, 1.4]]}
    log = TaskLog(True, 10.5, 0.0, 10.5, 2, phases, 0.2, 1, waits=waits)
    poses = np.zeros((2, 7))
    summary = SimulationResult("intent", 0, 10.6, 1.0, poses, poses, log).summary()
    assert summary["RI"] == pytest.approx(1.25)
    assert summary["RI_with_waiting"] == pytest.approx(1.45)
    assert summary["HI_with_waiting"] == pytest.approx(2.5)
    assert summary["H_IDLE_with_waiting"] == pytest.approx(5.0 / 10.5)
    assert summary["waiting"] == waits


def test_robot_idle_at_the_persons_reach_onsets():
    # Turn-taking log: the person's reaches start at 0 (the robot idle until 2.2) and 4.3 (the
    # robot in its first cycle, 2.2-6.2): idle at one onset of two.
    phases = {
        "human": agent_log([0.0, 4.3], HUMAN, 10.5),
        "robot": agent_log([2.2, 6.5], ROBOT, 10.5),
    }
    assert fluency_metrics(phases, 0.0, 10.5).robot_idle_at_reach_onset == pytest.approx(0.5)
    # The robot starting later (8.0): idle at both; a robot's cycle starting exactly at the
    # onset counts as busy.
    phases["robot"] = agent_log([8.0], ROBOT, 12.0)
    assert fluency_metrics(phases, 0.0, 12.0).robot_idle_at_reach_onset == 1.0
    phases["robot"] = agent_log([0.0, 4.3], ROBOT, 10.5)
    assert fluency_metrics(phases, 0.0, 10.5).robot_idle_at_reach_onset == 0.0
    # No human reach (solo robot): undefined.
    solo = {"human": [["idle", 0.0, 9.5, -1]], "robot": agent_log([0.0], ROBOT, 9.5)}
    assert fluency_metrics(solo, 0.0, 9.5).robot_idle_at_reach_onset is None


def test_robot_cycle_starts_inside_the_persons_reaches():
    # The person reaches 0-0.8 and 4.3-5.1 (retreats 2.2-3.0 and 6.5-7.3); the robot's 2 s
    # cycles start at 0.4 (in the first reach), 2.5 (in the retreat) and 4.5 (in the second
    # reach): 2 of 3.
    phases = {
        "human": agent_log([0.0, 4.3], HUMAN, 8.0),
        "robot": agent_log([0.4, 2.5, 4.5], (0.6, 0.2, 0.8, 0.2, 0.2), 8.0),
    }
    m = fluency_metrics(phases, 0.0, 8.0)
    assert m.robot_cycles == 3.0
    assert m.robot_starts_in_human_reach == pytest.approx(2 / 3)
    solo = {"human": agent_log([0.0], HUMAN, 3.0), "robot": [["idle", 0.0, 3.0, -1]]}
    assert fluency_metrics(solo, 0.0, 3.0).robot_starts_in_human_reach is None
