"""Integration: the collaborative methods on a seeded 6-cube scene, the whole chain in the loop
(perception, segmenter, priors, ABC estimator, anticipation supervisor, safety, both agents)."""

import json

import pytest
from test_intent_overlay import _animation

from diagrams.collaboration import simulate
from diagrams.scenario import Intent, Oracle, PhaseOnly, TurnTaking, load_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    html = tmp_path_factory.mktemp("replay") / "intent.html"
    for method in (TurnTaking(), Intent(), PhaseOnly(), Oracle()):
        scenario = load_scenario("scenarios/test_collab_6.yaml")
        scenario.supervisor.method = method
        result = simulate(scenario, html=html if isinstance(method, Intent) else None)
        out[type(method).__name__] = result.summary()
    return out, html


def test_every_method_packs_every_cube(runs):
    summaries, _ = runs
    for name, summary in summaries.items():
        assert summary["success"], (name, summary.get("failure"))
        assert summary["cubes_in_box"] == summary["cubes"] == 6
        assert summary["robot_cycles"] >= 1 and summary["human_cycles"] >= 1  # both worked
        json.dumps(summary)  # summary.json-ready: no NaN, no numpy types
        assert isinstance(summary["aborts"], int) and summary["aborts"] >= 0


def test_the_oracle_knowing_the_target_never_takes_it(runs):
    summaries, _ = runs
    assert summaries["Oracle"]["conflicts"] == 0


def test_intent_has_no_same_cube_conflicts_and_anticipates(runs):
    summaries, _ = runs
    intent, turn = summaries["Intent"], summaries["TurnTaking"]
    assert intent["conflicts"] == 0
    # Turn-taking starts at the person's retreat (FD about minus a retreat); intent no later.
    assert -1.5 < turn["FD"] < 0.0
    assert intent["FD"] <= turn["FD"] + 0.2


def test_every_run_keeps_the_protective_separation(runs):
    summaries, _ = runs
    for name, summary in summaries.items():
        # No tick with the robot moving nearer than S_p, whose least is C + Z_d + Z_r = 0.02 m
        # (the person may still come nearer to a robot at rest).
        assert summary["safety_violations"] == 0, (name, summary["safety_violations"])
        assert summary["min_moving_separation"] >= 0.02, (name, summary)


def test_intent_replay_with_overlays_stays_small(runs):
    summaries, html = runs
    size = html.stat().st_size

    text = html.read_text()
    animated = _animation(text)
    # The replay carries the overlay's legend, and its camera looks down on the table.
    assert 'id="hrc-intent-legend"' in text and "<b>heat</b>" in text
    # The overlay's tiles and markers are animated in the replay, beside the scene's bodies.
    assert any(path.startswith("/intent/heat") for path in animated), sorted(animated)[:5]
    assert any(path.startswith("/intent/map") for path in animated)
    # A 6-cube run; per simulated minute this extrapolates a 70 s 16-cube run well under 25 MB.
    per_minute = (size - 3.3e6) / (summaries["Intent"]["sim_time"] / 60.0)
    assert size < 25e6 and 3.3e6 + per_minute * 70 / 60 < 25e6, (size, per_minute)
