"""Perception LeafSystems: the stated spreads, and the systems against their per-frame cores."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from systems.gaze_tracker import GazeTrackerCore
from systems.perception import GazeParams, gaze_rays
from systems.perception_systems import (
    _GAZE,
    _GAZE_BIAS,
    GazeTracker,
    MocapCore,
    MocapHand,
    ObjectDetector,
    TorsoTracker,
    detect_frame,
    gaze_ray,
)
from systems.rates import OBSERVATION_RATE

RATE = OBSERVATION_RATE
HAND = np.array([-0.3, 0.1, 0.05])
EYE = np.array([-0.53, 0.0, 0.68])
CUBE = np.array([-0.2, 0.1, 0.0225])


def mocap_frames(n, seed=0):
    core, state, out = MocapCore(seed), np.zeros(1), []
    for k in range(n):
        state, obs = core.step(state, k, HAND)
        out.append(obs)
    return np.array(out)


def test_mocap_noise_is_1_mm_per_axis_and_dropouts_are_nan_runs():
    obs = mocap_frames(20_000)
    dropped = np.isnan(obs).any(axis=1)
    assert np.all(np.isnan(obs[dropped]))
    assert 0.02 < dropped.mean() < 0.07  # 2 % of frames start a dropout of 2 frames on average
    np.testing.assert_allclose((obs[~dropped] - HAND).std(axis=0), 0.001, rtol=0.05)
    edges = np.diff(np.concatenate([[0], dropped.astype(int), [0]]))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert 1.7 < runs.mean() < 2.6  # geometric, mean 2 frames (merged when they overlap)


def test_gaze_bias_is_2_to_3_degrees_per_fixation_with_1_degree_frame_noise():
    def angle(ray):
        d = (CUBE - EYE) / np.linalg.norm(CUBE - EYE)
        return math.degrees(math.acos(min(1.0, float(d @ ray[3:]))))

    per_fixation = []
    for fid in range(100):
        rays = np.array([gaze_ray(0, k, EYE, CUBE, fid) for k in range(fid * 30, fid * 30 + 30)])
        mean = rays[:, 3:].mean(axis=0)
        per_fixation.append(angle(np.concatenate([EYE, mean / np.linalg.norm(mean)])))
        if fid == 0:
            spread = rays[:, 3:] - mean / np.linalg.norm(mean)
            noise_rms = math.degrees(math.sqrt(np.mean(np.sum(spread**2, axis=1))))
    per_fixation = np.array(per_fixation)
    assert np.all((per_fixation > 1.6) & (per_fixation < 3.4))  # the bias, less the mean noise
    assert 2.3 < per_fixation.mean() < 2.7
    assert 0.6 < noise_rms < 1.4


def _run(system, sources, port, frames, context=None):
    builder = DiagramBuilder()
    sys = builder.AddSystem(system)
    for name, value in sources.items():
        src = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(src.get_output_port(), sys.GetInputPort(name))
    diagram = builder.Build()
    contexts = [diagram.CreateDefaultContext() for _ in range(2)]
    runs = []
    for context in contexts + contexts[:1]:  # two Contexts, then the first again
        context.SetTime(0.0)
        diagram.SetDefaultContext(context)
        sim = Simulator(diagram, context)
        sim.Initialize()
        out = []
        for k in range(frames):
            sim.AdvanceTo(k / RATE + 1e-3)
            out.append(sys.GetOutputPort(port).Eval(sys.GetMyContextFromRoot(context)).copy())
        runs.append(np.array(out))
    for other in runs[1:]:
        np.testing.assert_array_equal(np.isnan(runs[0]), np.isnan(other))
        np.testing.assert_array_equal(np.nan_to_num(runs[0]), np.nan_to_num(other))
    return runs[0]


def test_mocap_system_is_its_core_in_two_contexts_and_after_reinitialising():
    out = _run(MocapHand(seed=3), {"hand_position": HAND}, "hand_position_measured", 120)
    core, state, want = MocapCore(3), np.zeros(1), []
    for k in range(120):
        state, obs = core.step(state, k, HAND)
        want.append(obs)
    np.testing.assert_array_equal(out, np.array(want))
    assert np.isnan(out).any()  # seed 3 has a dropout in the first 4 s


def test_gaze_system_is_the_tracker_core_frame_by_frame_with_dropouts():
    sources = {"eye": EYE, "fixation_point": CUBE, "fixation_id": [5.0]}
    out = _run(GazeTracker(seed=2), sources, "gaze_ray", 90)
    core, state, want = GazeTrackerCore(2), np.zeros(1), []
    for k in range(90):
        state, ray = core.step(state, k, k / 30.0, EYE, CUBE, 5)
        want.append(ray)
    np.testing.assert_allclose(out, np.array(want))
    valid = np.isfinite(out).all(axis=1)
    assert 0 < (~valid).sum() < 30 and np.isnan(out[~valid]).all()  # blinks: NaN rays
    np.testing.assert_allclose(np.linalg.norm(out[valid, 3:], axis=1), 1.0)
    # The same fixation: within the calibration, slippage so far and fixation bias of the true
    # direction (1.4 + 3.1 / 20 + 1 degrees at most) plus the frame noise.
    d = (CUBE - EYE) / np.linalg.norm(CUBE - EYE)
    err = np.degrees(np.arccos(np.clip(out[valid, 3:] @ d, -1, 1)))
    assert np.median(err) < 2.6 + 0.5


def test_object_noise_is_2_5_mm_clipped_at_5_mm_and_confidence_in_range():
    cubes = np.array([CUBE, CUBE + [0.1, 0.0, 0.0]])
    det = ObjectDetector(2, seed=1)
    out = _run(det, {"object_positions": cubes.ravel()}, "object_positions_measured", 3)
    conf = _run(ObjectDetector(2, seed=1), {"object_positions": cubes.ravel()}, "confidence", 3)
    assert np.all((conf >= 0.7) & (conf <= 1.0))
    assert np.all(np.abs(out.reshape(3, 2, 3) - cubes) <= 0.005 + 1e-12)
    np.testing.assert_array_equal(out[-1].reshape(2, 3), detect_frame(1, 2, cubes)[0])
    # the spread, from the same per-frame draws over many frames
    err = np.concatenate([detect_frame(1, k, cubes)[0] - cubes for k in range(5000)])
    assert np.abs(err).max() <= 0.005 + 1e-12
    assert 0.0021 < err.std() < 0.0025  # 2.5 mm before the clip at 2 sigma


def test_torso_tracker_reports_the_pose_with_5_mm_and_1_degree_noise():
    pose = np.array([-0.6, 0.02, 0.1])
    out = _run(TorsoTracker(seed=2), {"torso_pose": pose}, "human_pose", 600)
    err = out - pose
    assert np.all(np.abs(err.mean(axis=0)) < [0.0008, 0.0008, 0.003])
    np.testing.assert_allclose(err.std(axis=0), [0.005, 0.005, math.radians(1.0)], rtol=0.12)


def test_gaze_ray_is_the_bias_ray_then_the_noise_ray_of_gaze_rays():
    """The one-frame ray, against its definition through the vectorised model, bit for bit."""
    rng = np.random.default_rng(3)
    p = GazeParams()
    for k in range(200):
        eye = EYE + rng.normal(size=3) * 0.05
        point = CUBE + rng.normal(size=3) * 0.2
        seed, fid = k % 5, k % 7
        biased = gaze_rays(
            np.random.default_rng([seed, _GAZE_BIAS, fid]),
            eye[None],
            point[None],
            [0],
            GazeParams(bias=p.bias, noise=0.0),
        )
        want = gaze_rays(
            np.random.default_rng([seed, _GAZE, k]),
            eye[None],
            eye[None] + biased[:, 3:],
            [0],
            GazeParams(bias=(0.0, 0.0), noise=p.noise),
        )[0]
        np.testing.assert_array_equal(gaze_ray(seed, k, eye, point, fid), want)
