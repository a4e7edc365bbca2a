"""The person's gaze around a reach: the target fixation's lead, decision and look-ahead glances,
robot glances, reaches without a target fixation; and the ideal preset."""

import numpy as np

from systems import gaze_behaviour as gb

TARGET, REST, BOX = np.array([-0.2, 0.1, 0.02]), np.array([-0.05, 0.48, 0.1]), np.zeros(3)
OTHERS = np.array([[-0.3, 0.0, 0.02], [-0.1, 0.2, 0.02], [-0.25, -0.15, 0.02]])
ROBOT = np.array([-0.1, 0.2, 0.17])


def plans(behaviour, n=2000, robot=ROBOT):
    return [
        gb.reach_fixations(np.random.default_rng(k), behaviour, TARGET, REST, BOX, 0.8, OTHERS,
                           [1.0, 1.0, 2.0], robot)
        for k in range(n)
    ]  # fmt: skip


def test_ideal_gaze_is_the_target_from_the_lead_until_the_grasp_then_the_box():
    for p in plans(gb.GazeBehaviour.ideal(), 200):
        assert list(p.kinds) == [gb.REST, gb.TARGET, gb.BOX]
        assert -0.7 <= p.starts[1] <= -0.4 and p.starts[1] == p.begin
        assert p.starts[2] == 0.8
        np.testing.assert_array_equal(p.points[1], TARGET)
        np.testing.assert_array_equal(p.points[2], BOX)


def test_realistic_gaze_has_each_feature_at_its_rate():
    ps = plans(gb.GazeBehaviour())
    has = lambda kind: np.mean([kind in p.kinds for p in ps])  # noqa: E731
    assert abs(has(gb.LOOK_AHEAD) - 0.2) < 0.03  # Mennie et al. 2007: about 20 %
    assert abs(has(gb.CANDIDATE) - 0.5) < 0.04
    assert abs(has(gb.ROBOT) - 0.3) < 0.03
    assert abs((1 - has(gb.TARGET)) - 0.05) < 0.015
    for p in ps:
        assert np.all(np.diff(p.starts) >= 0)
        glances = np.flatnonzero(p.kinds == gb.CANDIDATE)
        assert len(glances) <= 3
        # Glances at other cubes only, just before the target fixation, which leads the onset.
        for i in glances:
            assert any(np.array_equal(p.points[i], q) for q in OTHERS)
        if gb.TARGET in p.kinds:
            t = p.starts[list(p.kinds).index(gb.TARGET)]
            assert -0.7 <= t <= -0.4
            if len(glances):
                assert p.begin == p.starts[glances[0]] and -0.7 - 3 * 0.35 <= p.begin < t
        ahead = np.flatnonzero(p.kinds == gb.LOOK_AHEAD)
        if len(ahead):  # seconds before the onset, before any decision glance
            assert p.starts[ahead[0]] <= min(-1.0, p.begin - 0.05)
        robot = np.flatnonzero(p.kinds == gb.ROBOT)
        if len(robot):  # during the reach, then back
            assert 0.0 < p.starts[robot[0]] < p.starts[robot[0] + 1] < 0.8
            np.testing.assert_array_equal(p.points[robot[0]], ROBOT)


def test_candidates_follow_the_choice_weights_and_no_robot_means_no_robot_glance():
    ps = plans(gb.GazeBehaviour(decision_rate=1.0), robot=None)
    assert not any(gb.ROBOT in p.kinds for p in ps)
    points = np.concatenate([p.points[p.kinds == gb.CANDIDATE] for p in ps])
    share = np.mean(np.all(points == OTHERS[2], axis=1))
    assert abs(share - 0.5) < 0.03  # weight 2 of 4


def test_the_schedule_is_seeded():
    a, b = plans(gb.GazeBehaviour(), 5), plans(gb.GazeBehaviour(), 5)
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p.starts, q.starts)
        np.testing.assert_array_equal(p.points, q.points)
    rows = a[0].absolute(1.0)
    np.testing.assert_array_equal(rows[:, 0], a[0].starts + 1.0)
