"""The gaze sensor: calibration bias per recording, slippage drift, per-fixation bias or head
offset, heavy-tailed frame noise and dropouts, with the published magnitudes."""

import dataclasses
import math

import numpy as np
import pytest

from systems.gaze_tracker import GazeTrackerCore, TrackerParams

EYE, POINT = np.array([-0.53, 0.0, 0.68]), np.array([-0.2, 0.1, 0.02])
TRUE = (POINT - EYE) / np.linalg.norm(POINT - EYE)


def error_deg(rays):
    ok = np.isfinite(rays).all(axis=1)
    return np.degrees(np.arccos(np.clip(rays[ok, 3:] @ TRUE, -1.0, 1.0))), ok


def record(params, seed=0, n=300, t0=0.0, fixation=0):
    core = GazeTrackerCore(seed, params)
    k = np.arange(n)
    return core.rays(k, t0 + k / 30.0, np.tile(EYE, (n, 1)), np.tile(POINT, (n, 1)),
                     np.full(n, fixation))  # fmt: skip


def test_calibration_bias_is_0_8_to_1_4_degrees_per_recording():
    quiet = TrackerParams(slippage=(0, 0), fixation_bias=(0, 0), noise=0.0, dropout_rate=0.0)
    errs = [error_deg(record(quiet, seed, 3))[0][0] for seed in range(200)]
    assert 0.8 - 1e-6 <= min(errs) and max(errs) <= 1.4 + 1e-6
    assert np.std(errs) > 0.1  # drawn per recording


def test_slippage_grows_to_0_8_to_3_1_degrees_over_the_slippage_time():
    slip = TrackerParams(calibration=(0, 0), fixation_bias=(0, 0), noise=0.0, dropout_rate=0.0)
    start = [error_deg(record(slip, s, 1, t0=0.0))[0][0] for s in range(100)]
    end = [error_deg(record(slip, s, 1, t0=60.0))[0][0] for s in range(100)]
    half = [error_deg(record(slip, s, 1, t0=30.0))[0][0] for s in range(100)]
    assert max(start) < 1e-6
    assert 0.8 - 1e-6 <= min(end) and max(end) <= 3.1 + 1e-6
    np.testing.assert_allclose(half, np.array(end) / 2, rtol=1e-3)
    head = TrackerParams(kind="head", calibration=(0, 0), head_offset=(0, 0), noise=0.0)
    assert error_deg(record(head, 0, 1, t0=60.0))[0][0] < 1e-6  # head markers do not slip


def test_head_pose_departs_from_gaze_by_3_to_8_degrees_per_fixation():
    head = TrackerParams(kind="head", calibration=(0, 0), noise=0.0, dropout_rate=0.0)
    core = GazeTrackerCore(1, head)
    errs = []
    for fid in range(100):
        _, ray = core.step(np.zeros(1), fid, 0.0, EYE, POINT, fid)
        _, again = core.step(np.zeros(1), fid + 1000, 5.0, EYE, POINT, fid)
        np.testing.assert_allclose(ray, again)  # constant over a fixation
        errs.append(error_deg(ray[None])[0][0])
    assert 3.0 - 1e-6 <= min(errs) and max(errs) <= 8.0 + 1e-6


def test_frame_noise_is_heavy_tailed_and_dropouts_take_5_to_10_percent():
    p = TrackerParams(calibration=(0, 0), slippage=(0, 0), fixation_bias=(0, 0))
    rays = record(p, 3, 6000)
    err, ok = error_deg(rays)
    assert 0.05 <= 1 - ok.mean() <= 0.10
    # Student-t (3 dof), scale 0.5 deg: the median error near the scale, a long tail beyond.
    gauss = record(dataclasses.replace(p, noise_dof=0.0), 3, 6000)
    g_err, _ = error_deg(gauss)
    assert np.median(err) == pytest.approx(0.5, rel=0.3)
    assert np.percentile(err, 99.5) > 2.0 * np.percentile(g_err, 99.5) * np.median(err) / np.median(
        g_err
    )


def test_ideal_is_the_old_eye_tracker():
    p = TrackerParams.ideal()
    assert p.fixation_bias == (math.radians(2.0), math.radians(3.0))
    assert (p.noise, p.noise_dof, p.dropout_rate) == (math.radians(1.0), 0.0, 0.0)
    err, ok = error_deg(record(p, 0, 90))
    assert ok.all() and 1.0 < np.median(err) < 4.0


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind"):
        GazeTrackerCore(0, TrackerParams(kind="eyes"))
