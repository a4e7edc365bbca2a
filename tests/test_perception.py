"""Perception models: mocap noise and dropouts, gaze bias and noise, object pose noise."""

import math

import numpy as np

from systems.perception import (
    GazeParams,
    _perpendicular_basis,
    detect_objects,
    fixation_schedule,
    gaze_rays,
    observe_hand,
    single_gaze_ray,
)
from systems.rates import OBSERVATION_RATE


def angles(rays, points):
    d = points - rays[:, :3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(d * rays[:, 3:], axis=1), -1, 1)))


def test_mocap_has_millimetre_noise_and_dropouts_as_nan_rows():
    hand = np.tile([0.1, 0.2, 0.3], (20_000, 1))
    obs = observe_hand(np.random.default_rng(0), hand)
    dropped = np.isnan(obs).any(axis=1)
    assert np.all(np.isnan(obs[dropped]))
    assert 0.02 < dropped.mean() < 0.07  # 2 % of frames start a dropout of 2 frames on average
    err = obs[~dropped] - hand[~dropped]
    np.testing.assert_allclose(err.std(axis=0), 0.001, rtol=0.05)
    again = observe_hand(np.random.default_rng(0), hand)
    np.testing.assert_array_equal(np.isnan(obs), np.isnan(again))


def test_gaze_has_a_per_fixation_bias_of_two_to_three_degrees_and_per_frame_noise():
    n = 3000
    times = np.arange(n) / OBSERVATION_RATE
    fixations = [(t0, -0.3 + 0.001 * i, 0.1, 0.0225) for i, t0 in enumerate(np.arange(0, 100, 1.0))]
    points, ids = fixation_schedule(times, fixations)
    eyes = np.tile([-0.53, 0.0, 0.68], (n, 1))
    rays = gaze_rays(np.random.default_rng(1), eyes, points, ids)
    np.testing.assert_allclose(np.linalg.norm(rays[:, 3:], axis=1), 1.0)
    err = angles(rays, points)
    # The bias: the mean direction of each fixation is 2-3 degrees off.
    biases = []
    for k in np.unique(ids):
        sel = ids == k
        mean_dir = rays[sel, 3:].mean(axis=0)
        mean_dir /= np.linalg.norm(mean_dir)
        d = points[sel][0] - eyes[0]
        biases.append(math.degrees(math.acos(mean_dir @ d / np.linalg.norm(d))))
    assert 1.8 < min(biases) and max(biases) < 3.2
    # The per-frame noise: about 1 degree RMS around the biased direction.
    no_bias = gaze_rays(np.random.default_rng(1), eyes, points, ids, GazeParams(bias=(0.0, 0.0)))
    rms = math.sqrt(np.mean(angles(no_bias, points) ** 2))
    assert 0.9 < rms < 1.1
    assert err.mean() > 2.0


def test_fixation_schedule_switches_at_the_given_instants():
    points, ids = fixation_schedule([0.0, 0.49, 0.5, 1.2], [(0.0, 1, 2, 3), (0.5, 4, 5, 6)])
    np.testing.assert_array_equal(ids, [0, 0, 1, 1])
    np.testing.assert_array_equal(points[2], [4, 5, 6])


def test_object_poses_have_at_most_five_millimetres_of_noise_and_a_confidence():
    true = np.random.default_rng(2).uniform(-0.3, 0.3, size=(5000, 3))
    noisy, conf = detect_objects(np.random.default_rng(3), true)
    err = noisy - true
    assert np.abs(err).max() <= 0.005 + 1e-12
    assert 0.002 < err.std() < 0.003
    assert conf.min() >= 0.7 and conf.max() <= 1.0


def test_single_gaze_ray_is_gaze_rays_for_one_frame_to_the_last_bit():
    rng = np.random.default_rng(4)
    for k in range(300):
        eye = rng.normal(size=3) * 0.3 + [0.0, 0.0, 1.2]
        # every third one nearly vertical: the basis then uses x as its reference axis
        point = eye + rng.normal(size=3) * [0.01, 0.01, 1.0] if k % 3 == 0 else rng.normal(size=3)
        params = GazeParams(noise=math.radians(k % 4))
        want = gaze_rays(np.random.default_rng(k), eye[None], point[None], [0], params)[0]
        got = single_gaze_ray(np.random.default_rng(k), eye, point, params)
        np.testing.assert_array_equal(np.array(got), want)


def test_perpendicular_basis_is_orthonormal_and_right_handed():
    d = np.random.default_rng(0).normal(size=(500, 3))
    d[::5] = [0.0, 0.01, -1.0]  # steep rays
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e1, e2 = _perpendicular_basis(d)
    np.testing.assert_allclose(np.linalg.norm(e1, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(e2, axis=1), 1.0)
    np.testing.assert_allclose(np.sum(e1 * d, axis=1), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.sum(e2 * e1, axis=1), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(d, e1), e2, atol=1e-15)
