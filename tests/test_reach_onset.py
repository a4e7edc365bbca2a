"""The reach-onset detector: detection, back-dating, rest and dropouts."""

import numpy as np

from systems.rates import OBSERVATION_RATE
from systems.reach_onset import ARMED, ReachOnsetDetector, minimum_jerk_shape

RATE = OBSERVATION_RATE


def synthetic_reaches(n, noise, seed=0):
    """(points (60, 3), true onset in frames) of minimum-jerk and skewed reaches at 30 Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(60) / RATE
    for i in range(n):
        amplitude, duration, t0 = (
            rng.uniform(0.08, 0.5),
            rng.uniform(0.6, 1.1),
            rng.uniform(0.5, 0.8),
        )
        direction = rng.normal(size=3)
        direction[2] *= 0.2
        direction /= np.linalg.norm(direction)
        tau = np.clip((t - t0) / duration, 0.0, 1.0)
        if i % 2:
            tau = tau**0.8  # speed peaks earlier than mid-movement, as people's do
        s = minimum_jerk_shape(tau)
        points = np.array([0.2, 0.1, 1.0]) + np.outer(amplitude * s, direction)
        yield points + rng.normal(scale=noise, size=points.shape), t0 * RATE


def onset_errors(noise, n=100, seed=0, field="frame"):
    """Detected minus true onset, in frames."""
    detector = ReachOnsetDetector()
    errors = []
    for points, truth in synthetic_reaches(n, noise, seed):
        onsets = detector.run(points)
        assert len(onsets) == 1
        errors.append(getattr(onsets[0], field) - truth)
    return np.array(errors)


def test_onset_is_back_dated_to_within_one_frame_on_noise_free_reaches():
    fitted = onset_errors(0.0, field="time_frames")
    assert np.all(np.abs(fitted) <= 1.0), fitted[np.abs(fitted) > 1.0]
    rounded = onset_errors(0.0)  # the frame the reach is aligned to: rounding adds half a frame
    assert np.mean(np.abs(rounded) <= 1.0) >= 0.95
    assert np.all(np.abs(rounded) <= 1.5)


def test_onset_with_1mm_mocap_noise_is_mostly_within_one_frame():
    errors = onset_errors(0.001)
    assert np.mean(np.abs(errors) <= 1.0) >= 0.8
    assert np.max(np.abs(errors)) <= 3.0


def test_detection_lags_the_onset_but_the_start_is_the_rest_position():
    detector = ReachOnsetDetector()
    points, truth = next(synthetic_reaches(1, 0.0, seed=3))
    (onset,) = detector.run(points)
    assert onset.detected_frame > truth + 2  # detection alone would be late
    assert np.linalg.norm(onset.start - points[0]) < 1e-3


def test_a_hand_at_rest_with_2mm_noise_never_triggers_an_onset():
    rng = np.random.default_rng(1)
    points = np.array([0.2, 0.1, 1.0]) + rng.normal(scale=0.002, size=(600, 3))
    detector = ReachOnsetDetector()
    assert detector.run(points) == []
    state = detector.initial_state()
    for i, p in enumerate(points[:10]):
        state, _ = detector.step(state, i, p)
    assert detector.mode(state) == ARMED


def test_dropouts_are_skipped():
    points, truth = next(synthetic_reaches(1, 0.0, seed=5))
    holed = points.copy()
    holed[[3, 7, 11]] = np.nan  # at rest, before the onset
    (onset,) = ReachOnsetDetector().run(holed)
    (clean,) = ReachOnsetDetector().run(points)
    assert abs(onset.frame - truth) <= 1.0
    assert onset.frame == clean.frame


def test_a_recording_that_starts_mid_reach_has_its_onset_at_the_first_frame():
    detector = ReachOnsetDetector()
    points, truth = next(synthetic_reaches(1, 0.0, seed=3))
    cut = int(truth) + 8  # the hand is well under way at the recording's first frame
    moving = points[cut:]
    onsets = detector.run(moving, start_frame=100)
    assert len(onsets) == 1
    (onset,) = onsets
    assert onset.frame == 100 and onset.detected_frame == 102
    np.testing.assert_array_equal(onset.start, moving[0])


def test_a_recording_that_starts_at_rest_is_not_a_reach_at_its_first_frame():
    detector = ReachOnsetDetector()
    points, truth = next(synthetic_reaches(1, 0.0, seed=3))
    (onset,) = detector.run(points)
    assert abs(onset.frame - truth) <= 1.5  # the usual back-dated onset, not frame 0
