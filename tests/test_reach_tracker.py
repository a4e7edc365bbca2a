"""The per-frame loop of the estimator (plain, no Simulator): onset, replay, sums, gate."""

import copy

import numpy as np
import pytest

from systems.grid_abc import GridAbc
from systems.rates import OBSERVATION_RATE
from systems.reach_onset import OnsetParams, ReachOnsetDetector, minimum_jerk_shape
from systems.reach_tracker import REPLAY_FRAMES, ReachTracker, StartNotCovered
from systems.surrogate_card import SurrogateCoverageError


@pytest.fixture(scope="module")
def tracker():
    return ReachTracker(GridAbc(), OnsetParams())


@pytest.fixture(scope="module")
def hand(tracker):
    """Rest at the card's start, a reach to cell 1800 from 0.5 s (0.8 s long), two dropouts."""
    abc = tracker.abc
    start = abc.grid.to_world(abc.surrogate.card.start_centre[None])[0]
    t = np.arange(60) / OBSERVATION_RATE
    s = minimum_jerk_shape((t - 0.5) / 0.8)[:, None]
    frames = start + s * (abc.cells[1800] - start)
    frames += np.random.default_rng(3).normal(0.0, 0.0005, frames.shape)
    frames[[5, 33]] = np.nan
    return frames


def test_the_onset_starts_a_reach_whose_sums_are_the_replayed_frames(tracker, hand):
    states = tracker.run(hand)
    onset = ReachOnsetDetector(OnsetParams()).run(hand)[0]
    reaching = [s.reaching for s in states]
    assert not any(reaching[: onset.detected_frame]) and all(reaching[onset.detected_frame :])
    assert states[-1].onset_frame == onset.frame and abs(onset.frame - 15) <= 1
    assert states[-1].onset_time == pytest.approx(onset.time_frames / OBSERVATION_RATE)
    assert abs(states[-1].onset_time - 0.5) <= 1.0 / OBSERVATION_RATE
    # The same as the grid ABC fed from the onset frame on, the frames before detection included.
    abc = tracker.abc
    cache = abc.make_cache(onset.start)
    window, sums = abc.new_window()
    for k in range(onset.frame, len(hand)):
        window, sums = abc.step(cache, window, sums, hand[k])
        if k >= onset.detected_frame:
            np.testing.assert_array_equal(states[k].window, window)
            np.testing.assert_array_equal(states[k].sums, sums)
    post = tracker.posterior(states[-1])
    assert post.frames == len(hand) - onset.frame and post.skipped == 1  # frame 33
    assert np.linalg.norm(post.map_target - abc.cells[1800]) < 0.03


def test_a_step_leaves_its_state_unchanged_and_copies_are_free(tracker, hand):
    states = tracker.run(hand[:40])
    before = states[30]
    saved = {k: copy.copy(getattr(before, k)) for k in ("detector", "replay")}
    saved_sums = before.sums.copy()
    tracker.step(before, hand[40])
    np.testing.assert_array_equal(before.detector, saved["detector"])
    np.testing.assert_array_equal(before.replay, saved["replay"])
    np.testing.assert_array_equal(before.sums, saved_sums)
    assert copy.deepcopy(before) is before and copy.copy(before) is before
    with pytest.raises(ValueError):
        before.replay[0, 0] = 1.0  # read-only


def test_the_prior_until_an_onset_and_while_the_gate_is_closed(tracker, hand):
    abc = tracker.abc
    lw = np.random.default_rng(0).normal(size=abc.n_cells)
    closed = tracker.run(hand, gate=np.zeros(len(hand)))
    assert not any(s.reaching for s in closed)
    prior = abc.prior_posterior(lw).weights
    np.testing.assert_array_equal(tracker.posterior(closed[-1], lw).weights, prior)
    gate = np.ones(len(hand))
    gate[45:] = 0.0
    states = tracker.run(hand, gate)
    assert states[44].reaching and not states[45].reaching
    assert (states[45].onset_frame, states[45].onset_time) == (-1, -1.0)
    np.testing.assert_array_equal(tracker.posterior(states[-1], lw).weights, prior)
    assert not np.array_equal(tracker.posterior(states[44], lw).weights, prior)


def test_a_back_dating_longer_than_the_replay_is_refused(tracker):
    with pytest.raises(ValueError, match="max_backdate_frames"):
        ReachTracker(tracker.abc, OnsetParams(max_backdate_frames=REPLAY_FRAMES))


def test_an_onset_outside_the_start_region_is_refused_naming_the_onset(tracker, hand):
    shifted = hand + [0.30, 0.0, 0.0]  # the same reach, 30 cm along x: outside the region
    state = tracker.initial_state()
    with pytest.raises(StartNotCovered, match="outside the start region") as caught:
        for point in shifted:
            state = tracker.step(state, point)
    assert isinstance(caught.value, SurrogateCoverageError)  # what callers already catch
    onset = caught.value.onset
    assert state.frame == onset.detected_frame and abs(onset.frame - 15) <= 1
    start = tracker.abc.grid.to_world(tracker.abc.surrogate.card.start_centre[None])[0]
    np.testing.assert_allclose(onset.start, start + [0.30, 0.0, 0.0], atol=0.002)
    assert not state.reaching  # the frames before stay answered by the prior
