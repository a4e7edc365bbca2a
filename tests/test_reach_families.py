"""The held-out reach families: each reference starts at rest, ends at its target and differs
from the person's family in the way its paper describes."""

import numpy as np
import pytest

from diagrams import reach_families as rf

START = np.array([0.20, 0.10, 0.90])
AIM = np.array([0.55, -0.15, 0.80])


def _sample(ref, dt=0.001):
    t = np.arange(-0.1, ref.duration + 0.3, dt)
    x, v = ref.reference(t)
    return t, x, v


def test_via_point_solution_passes_the_via_point_and_rests_at_both_ends():
    x0, xv, xf = np.zeros(3), np.array([0.2, 0.1, 0.05]), np.array([0.4, 0.0, 0.0])
    c = rf.via_point_coefficients(x0, xv, xf, 0.4)
    powers = 0.4 ** np.arange(6)
    assert np.allclose(powers @ c[0], xv) and np.allclose(powers @ c[1], xv)
    assert np.allclose(c[0][0], x0) and np.allclose(c[0][1:3], 0.0)
    assert np.allclose(np.ones(6) @ c[1], xf)
    # Velocity through snap continuous at the via point.
    for d in range(1, 5):
        k = np.arange(d, 6)
        coef = np.array([np.prod(np.arange(i - d + 1, i + 1)) for i in k])
        row = coef * 0.4 ** (k - d)
        assert np.allclose(row @ c[0][d:], row @ c[1][d:])
    # Without a detour the via point on the minimum-jerk path leaves it unchanged.
    mid = x0 + (xf - x0) * 0.5
    c = rf.via_point_coefficients(x0, mid, xf, 0.5)
    s = 0.3**3 * (10 - 15 * 0.3 + 6 * 0.09)
    assert np.allclose((0.3 ** np.arange(6)) @ c[0], s * xf)


@pytest.mark.parametrize("family", ["via_point", "second_order"])
def test_family_references_rest_then_reach_the_aim(family):
    ref = rf.draw(family, np.random.default_rng(3), START, AIM)
    assert 0.4 < ref.duration < 2.0
    t, x, v = _sample(ref)
    assert np.allclose(x[t < 0], START) and np.allclose(v[t < 0], 0.0)
    end = x[-1]
    assert np.linalg.norm(end - AIM) < 0.02  # endpoint scatter of millimetres
    assert np.linalg.norm(v[-1]) < 0.02
    # The velocity is the position's derivative.
    dx = np.gradient(x, t, axis=0)
    inside = (t > 0.02) & (t < ref.duration - 0.02)
    assert np.abs(dx[inside] - v[inside]).max() < 0.05
    speed = np.linalg.norm(v, axis=1)
    assert speed.max() > 0.4  # a reach of 45 cm


def test_families_differ_from_the_person_and_between_seeds():
    rng = np.random.default_rng
    a = rf.draw("via_point", rng(1), START, AIM)
    b = rf.draw("via_point", rng(2), START, AIM)
    assert a.duration != b.duration
    t = np.linspace(0, 0.6, 50)
    assert not np.allclose(a.reference(t)[0], b.reference(t)[0])
    # The second-order hand peaks in speed later in its reach than the Beta(3, b) person.
    peaks = []
    for seed in range(6):
        ref = rf.draw("second_order", rng(seed), START, AIM)
        tt, _, v = _sample(ref, 0.005)
        k = np.argmax(np.linalg.norm(v, axis=1))
        peaks.append(tt[k] / ref.duration)
    assert 0.3 < np.mean(peaks) < 0.9
    person = rf.draw("person", rng(0), START, AIM)
    assert 0.6 <= person.duration <= 1.1
    with pytest.raises(ValueError, match="family must be one of"):
        rf.draw("robot", rng(0), START, AIM)


def test_fitts_time_grows_with_distance():
    p = rf.FittsParams(cv=0.0)
    rng = np.random.default_rng(0)
    assert rf.fitts_time(rng, 0.1, p) == pytest.approx(0.2 + 0.15 * 2.0)
    assert rf.fitts_time(rng, 0.4, p) == pytest.approx(0.2 + 0.15 * 4.0)
