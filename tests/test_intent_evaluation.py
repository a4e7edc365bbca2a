"""hrc evaluate-intent on a few layouts: the pipeline, the metrics and the CSV (not the figures)."""

import csv

import numpy as np
import pytest

from diagrams import intent_evaluation as ie
from diagrams.cli import main
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from models import NPE_DIR
from systems.rates import OBSERVATION_RATE


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIOS_DIR / "default.yaml")


def test_simulated_reaches_are_observed_through_perception(scenario):
    records = ie.simulate_layout(scenario, 0, ie.EvaluationConfig(seed_offset=123))
    assert len(records) == 16
    assert sorted(r.target for r in records) == list(range(16))
    for rec in records[:4]:
        assert 0.6 <= rec.duration <= 1.1
        assert ie.REST <= rec.onset_time <= ie.REST + 1 / OBSERVATION_RATE
        valid = np.all(np.isfinite(rec.mocap), axis=1)
        assert valid.mean() > 0.8 and np.isnan(rec.mocap[~valid]).all()
        # At rest before the onset, then the hand ends at the true cube (within its scatter).
        rest = rec.mocap[:25][valid[:25]]
        assert np.ptp(rest, axis=0).max() < 0.01
        end = rec.mocap[valid][-1]
        assert np.linalg.norm(end[:2] - rec.cubes[rec.target, :2]) < 0.03
        # Ideal gaze: on the target cube during the reach; the settings share the eye.
        k = int((rec.onset_time + 0.5 * rec.duration) * OBSERVATION_RATE)
        o, d = rec.gazes["ideal"][k, :3], rec.gazes["ideal"][k, 3:]
        hit = o + (rec.cubes[rec.target, 2] - o[2]) / d[2] * d
        assert np.linalg.norm(hit[:2] - rec.cubes[rec.target, :2]) < 0.08
        assert set(rec.gazes) == {"head", "eye", "ideal"}
        np.testing.assert_array_equal(rec.gaze, rec.gazes["eye"])  # the scenario's tracker
        for rays in rec.gazes.values():
            ok = np.isfinite(rays).all(axis=1)
            np.testing.assert_allclose(rays[ok, :3], rec.gazes["ideal"][ok, :3])

    # Realistic gaze is not an oracle: across the layout's reaches, the eye tracker's ray at
    # mid-reach misses the target by more than 8 cm now and then (glances, blinks, no target
    # fixation), and the head's more often than the eye's.
    def misses(setting):
        out = 0
        for rec in records:
            k = int((rec.onset_time + 0.5 * rec.duration) * OBSERVATION_RATE)
            o, d = rec.gazes[setting][k, :3], rec.gazes[setting][k, 3:]
            if not np.isfinite(d).all():
                out += 1
                continue
            hit = o + (rec.cubes[rec.target, 2] - o[2]) / d[2] * d
            out += np.linalg.norm(hit[:2] - rec.cubes[rec.target, :2]) > 0.03
        return out

    assert misses("ideal") <= misses("eye") <= misses("head")
    assert misses("head") >= 2
    # Layouts keep the 5 cm edge gap (centres at least 9.5 cm apart).
    c = records[0].cubes[:, :2]
    d = np.linalg.norm(c[:, None] - c[None], axis=2) + np.eye(16)
    assert d.min() > 0.095 - 0.011  # detection noise up to 5 mm per axis


def test_velocity_baseline_follows_the_ray_and_nearest_hand_the_position():
    cubes = np.array([[0.0, 0.0, 0.02], [0.3, 0.0, 0.02], [0.3, 0.3, 0.02]])
    mocap = np.array([[0.0, 0.3, 0.1], [0.05, 0.25, 0.1], [0.1, 0.2, 0.1], [0.15, 0.15, 0.1]])
    assert ie.nearest_hand(mocap, 3, cubes) == 0
    assert ie.velocity_ray(mocap, 3, cubes, 3, OBSERVATION_RATE, 0.05) == 1
    still = np.tile([0.25, 0.28, 0.1], (4, 1))
    assert (
        ie.velocity_ray(still, 3, cubes, 3, OBSERVATION_RATE, 0.05) == 2
    )  # too slow: nearest the hand


@pytest.mark.slow
def test_evaluate_intent_writes_the_csv_and_plot_with_every_method_and_fraction(tmp_path, capsys):
    out = tmp_path / "intent"
    code = main(
        ["evaluate-intent", "--layouts", "2", "--out", str(out), "--workers", "1", "--quiet",
         "--seed-offset", "321"]
    )  # fmt: skip
    assert code == 0
    assert (out / "accuracy.png").stat().st_size > 10_000
    with (out / "accuracy.csv").open() as f:
        rows = list(csv.DictReader(f))
    methods = {r["method"] for r in rows}
    assert set(ie.METHODS) <= methods
    assert "abc_objects - velocity_ray" in methods
    for m in ie.METHODS:
        mine = [r for r in rows if r["method"] == m]
        assert [float(r["fraction"]) for r in mine] == list(ie.FRACTIONS)
        for r in mine:
            assert 0.0 <= float(r["top1_lo"]) <= float(r["top1"]) <= float(r["top1_hi"]) <= 1.0
            assert float(r["p_true_lo"]) <= float(r["p_true"]) <= float(r["p_true_hi"])
            assert float(r["brier_lo"]) <= float(r["brier"]) <= float(r["brier_hi"])
            assert 0.0 <= float(r["p_true"]) <= 1.0 and 0.0 <= float(r["brier"]) <= 2.0
            assert int(r["reaches"]) == 32
    band = [
        r
        for r in rows
        if r["method"] == "abc_objects - velocity_ray" and r["fraction"] == "0.30-0.80"
    ]
    assert len(band) == 1
    # Sanity of the measurement itself: with the whole reach seen, the mixture knows the cube,
    # and before the onset the ABC is its prior (the gaze prior already points at the target).
    by = {(r["method"], r["fraction"]): float(r["top1"]) for r in rows}
    assert by[("abc_mixture:eye", "1.00")] >= 0.9
    assert by[("gaze_alone:none", "0.50")] == pytest.approx(1 / 16, abs=1e-4)  # chance
    assert by[("nearest_hand", "1.00")] >= 0.9
    assert by[("abc_uniform", "0.10")] < 0.3
    printed = capsys.readouterr().out
    assert "abc_mixture:head" in printed and "objects-prior ABC" in printed


def test_an_unknown_family_is_refused(capsys):
    assert main(["evaluate-intent", "--family", "robot", "--layouts", "1"]) == 2
    assert (
        "--family must be one of person, via_point, second_order or all" in capsys.readouterr().err
    )


@pytest.mark.slow
def test_a_held_out_family_writes_its_files_with_calibration_and_the_npe(tmp_path):
    out = tmp_path / "intent"
    args = ["evaluate-intent", "--layouts", "1", "--out", str(out), "--workers", "1", "--quiet"]
    assert main([*args, "--family", "second_order", "--seed-offset", "10321"]) == 0
    for name in ("accuracy_second_order.csv", "accuracy_second_order.png"):
        assert (out / name).stat().st_size > 1000
    assert (out / "reliability_second_order.png").stat().st_size > 10_000
    assert not (out / "accuracy.csv").exists()
    with (out / "accuracy_second_order.csv").open() as f:
        rows = list(csv.DictReader(f))
    methods = {r["method"] for r in rows}
    assert ("npe" in methods) == (NPE_DIR / "card.json").exists()
    for r in rows:
        if r["method"] in ie.METHODS:
            assert 0.0 <= float(r["ece_lo"]) <= float(r["ece"]) <= float(r["ece_hi"]) <= 1.0
            assert 0.0 <= float(r["ece_all"]) <= 1.0
    # A deterministic baseline's top-cube calibration error is 1 - its accuracy.
    vr = [r for r in rows if r["method"] == "velocity_ray"]
    for r in vr:
        assert float(r["ece"]) == pytest.approx(1.0 - float(r["top1"]), abs=1e-4)


def _plotted(monkeypatch, settings, family):
    """The figure :func:`ie.plot` makes for rows of the given gaze settings and family."""
    fractions = (0.2, 0.5)
    config = ie.EvaluationConfig(gaze_settings=settings, family=family, fractions=fractions)
    methods = ["abc_uniform", "velocity_ray"] + [f"abc_mixture:{s}" for s in settings]
    methods += [f"gaze_alone:{s}" for s in settings if s != "none"]
    rows = [
        {"method": m, "fraction": f"{f:.2f}", "top1": 0.5, "top1_lo": 0.4, "top1_hi": 0.6}
        for m in methods
        for f in fractions
    ]
    result = ie.EvaluationResult(config, np.zeros(4), {}, {}, {}, rows)
    made = {}
    monkeypatch.setattr(ie, "save_figure", lambda fig, path, dpi: made.update(fig=fig))
    ie.plot(result, "unused.png")
    return made["fig"]


def test_a_family_scored_without_gaze_is_plotted_without_an_empty_gaze_panel(monkeypatch):
    fig = _plotted(monkeypatch, ("none",), "second_order")
    assert len(fig.axes) == 1
    assert "second_order family" in fig._suptitle.get_text()
    fig = _plotted(monkeypatch, ("none", "eye"), "person")
    assert len(fig.axes) == 2 and "person family" in fig._suptitle.get_text()
    assert [line.get_label() for line in fig.axes[1].get_lines()][0].startswith("gaze alone")
