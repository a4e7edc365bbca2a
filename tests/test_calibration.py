"""Expected calibration error and reliability bins on hand-made probabilities."""

import numpy as np
import pytest

from diagrams import calibration as cal


def test_ece_of_a_calibrated_and_an_overconfident_method():
    # 10 reaches at 0.75 top probability, 3 of every 4 hits: calibrated; at 1.0: gap 0.25.
    hit = np.array([1, 1, 1, 0] * 5, float)[:, None, None]
    layouts = np.repeat(np.arange(5), 4)
    e, lo, hi = cal.ece_with_interval(np.full_like(hit, 0.75), hit, layouts, 200, 0)
    assert e[0] == pytest.approx(0.0)
    e, lo, hi = cal.ece_with_interval(np.ones_like(hit), hit, layouts, 200, 0)
    assert e[0] == pytest.approx(0.25) and lo[0] <= 0.25 <= hi[0]


def test_top_and_every_cube_calibration_columns():
    probs = np.array([[[0.7, 0.2, 0.1]], [[0.6, 0.3, 0.1]]])  # (R=2, F=1, m=3)
    targets = np.array([0, 1])
    top, hit = cal.top_cube(probs, targets)
    assert top.ravel().tolist() == [0.7, 0.6] and hit.ravel().tolist() == [True, False]
    cols = cal.calibration_columns(probs, targets, np.array([0, 1]), 50, 0)
    # top cube: bins 0.7 (hit) and 0.6 (miss): (0.3 + 0.6) / 2
    assert cols["ece"][0] == pytest.approx(0.45)
    # every cube: six pairs, bins 0.1 (two misses), 0.2, 0.3 (hit), 0.6, 0.7 (hit)
    want = (2 * 0.1 + 0.2 + 0.7 + 0.6 + 0.3) / 6
    assert cols["ece_all"][0] == pytest.approx(want)
    mean_p, acc, n = cal.reliability(top, hit)
    assert n.sum() == 2 and acc[7] == 1.0 and acc[6] == 0.0 and np.isnan(acc[0])
