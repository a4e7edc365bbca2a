"""``hrc experiment``: paired seeded runs, resuming, failures kept, Ray = processes, Table I,
the phase diagram, and the statistics on hand-computed examples."""

import dataclasses as dc
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scripts import run_hrc

from diagrams import dataset, methods, statistics, table
from diagrams import experiment as ex
from diagrams.collaboration import scenario_sha256
from diagrams.figures import method_name, plot_phase_diagram
from diagrams.scenario import (
    Hold,
    Intent,
    Oracle,
    PhaseOnly,
    ScenarioError,
    SoloRobot,
    TurnTaking,
    load_scenario,
)

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "scenarios/test_experiment_4.yaml"
# The methods the end-to-end test runs; adding one here is the only change a new method needs.
METHODS = ("solo_human", "solo_robot", "turn_taking", "intent")
RUNS = 2


def _hrc(*args):
    return run_hrc(*args, timeout=600)


def _experiment(out):
    return _hrc(
        "experiment",
        "--scenario",
        str(SCENARIO),
        "--runs",
        str(RUNS),
        "--methods",
        ",".join(METHODS),
        "--workers",
        "2",
        "--out",
        str(out),
        "--quiet",
    )


@pytest.fixture(scope="module")
def experiment_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiment")
    result = _experiment(out)
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def _comparable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("wall_time", "real_time_factor")}


# ------------------------------------------------------------------------ end to end


@pytest.mark.slow  # runs experiments
def test_experiment_writes_the_table_and_the_figure_with_every_method(experiment_dir):
    out, stdout = experiment_dir
    assert f"0 resumed, {RUNS * len(METHODS)} computed" in stdout
    table = json.loads((out / "table1.json").read_text())
    assert list(table["methods"]) == list(METHODS)
    for method in METHODS:
        row = table["methods"][method]
        assert (row["runs"], row["success"], row["failed"]) == (RUNS, RUNS, [])
        t = row["metrics"]["T"]
        assert t["n"] == RUNS and math.isfinite(t["mean"]) and t["mean"] > 0
        assert math.isfinite(t["std"])
        assert row["metrics"]["min_separation"]["mean"] > 0
        for i in range(RUNS):
            summary = json.loads(ex.run_path(out, method, i).read_text())
            assert (summary["run"], summary["seed"], summary["method"]) == (i, i, method)
            run_scenario = ex.run_scenario(load_scenario(SCENARIO), method, i)
            assert summary["scenario_sha256"] == scenario_sha256(run_scenario)
            assert summary["cubes_in_box"] == 4
    text = (out / "table1.md").read_text()
    for method in METHODS:
        assert f"**{method}**" in text
    assert "64.55 ± 1.33" in text  # the paper's solo robot time beside ours
    svg = (out / "phase_diagram.svg").read_text()
    assert (out / "phase_diagram.png").stat().st_size > 10_000
    for method in METHODS:
        assert f"{method_name(method)}: run" in svg  # the run shown is named
    for phase in ("reach", "transport", "retreat", "waiting, holding a cube"):
        assert phase in svg
    assert "Each method's best run" in svg


@pytest.mark.slow  # runs experiments
def test_paired_runs_use_one_layout_per_run_index(experiment_dir):
    out, _ = experiment_dir
    for method in METHODS:
        seeds = [json.loads(ex.run_path(out, method, i).read_text())["seed"] for i in range(RUNS)]
        assert seeds == [load_scenario(SCENARIO).seed + i for i in range(RUNS)]
    a = json.loads(ex.run_path(out, METHODS[0], 0).read_text())
    b = json.loads(ex.run_path(out, METHODS[0], 1).read_text())
    assert a["T"] != b["T"]  # two layouts, two task times


@pytest.mark.slow  # runs experiments
def test_a_second_invocation_resumes_every_run(experiment_dir):
    out, _ = experiment_dir
    before = {m: ex.run_path(out, m, 0).read_text() for m in METHODS}
    result = _experiment(out)
    assert result.returncode == 0, result.stderr
    assert f"{RUNS * len(METHODS)} resumed, 0 computed" in result.stdout
    assert {m: ex.run_path(out, m, 0).read_text() for m in METHODS} == before


@pytest.mark.slow  # runs experiments
def test_another_scenario_in_the_same_folder_is_refused(experiment_dir):
    out, _ = experiment_dir
    result = _hrc(
        "experiment", "--scenario", str(SCENARIO), "--set", "duration=25", "--runs", "1",
        "--methods", METHODS[0], "--out", str(out), "--quiet",
    )  # fmt: skip
    assert result.returncode == 2
    assert "holds runs of another scenario" in result.stderr


@pytest.mark.slow  # runs experiments
def test_a_timed_out_run_is_reported_not_dropped(tmp_path):
    scenario = load_scenario(SCENARIO, ["duration=1"])
    result = ex.run_experiment(scenario, ["solo_robot"], 1, tmp_path, workers=1)
    assert (result.computed, result.failed) == (1, 1)
    summary = result.summaries["solo_robot"][0]
    assert summary["success"] is False and summary["T"] is None
    assert summary["failure"].startswith("timeout")
    table.write_table(result.summaries, tmp_path)
    written = json.loads((tmp_path / "table1.json").read_text())
    row = written["methods"]["solo_robot"]
    assert (row["runs"], row["success"]) == (1, 0)
    assert row["failed"][0]["failure"].startswith("timeout")
    assert row["metrics"]["T"]["mean"] is None  # NaN in the table, null in the JSON
    assert "solo_robot run 0 (seed 0): timeout" in (tmp_path / "table1.md").read_text()


def test_an_exception_becomes_a_failed_summary_with_its_traceback():
    scenario = load_scenario(SCENARIO)
    scenario.robot.tcp_speed = 50.0  # rejected by the validation inside the run
    result = ex.run_one((scenario, "solo_robot", 3))
    summary = result.summary.to_dict()
    assert (summary["success"], summary["run"], summary["seed"]) == (False, 3, 3)
    assert summary["error"] and "ScenarioError" in summary["failure"]
    assert list(summary) == ["method", "seed", "success", "T", "failure", "error", "run"] + [
        "layout_seed",
        "scenario_sha256",  # the run's own scenario, so a resume knows what the run was made for
    ]
    assert summary["scenario_sha256"] == scenario_sha256(ex.run_scenario(scenario, "solo_robot", 3))
    assert "robot.tcp_speed" in result.traceback and "Traceback" in result.traceback


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow  # runs experiments
def test_ray_backend_gives_the_process_backends_summaries(experiment_dir, local_ray, tmp_path):
    out, _ = experiment_dir
    scenario = load_scenario(SCENARIO)
    result = ex.run_experiment(scenario, METHODS, RUNS, tmp_path, backend="ray")
    assert result.computed == RUNS * len(METHODS)
    for method in METHODS:
        for i in range(RUNS):
            process = json.loads(ex.run_path(out, method, i).read_text())
            assert _comparable(result.summaries[method][i]) == _comparable(process)


@pytest.mark.slow  # runs experiments
def test_dataset_on_ray_matches_the_process_pool(local_ray, tmp_path):
    scenario = load_scenario(REPO / "scenarios/default.yaml")
    a = dataset.generate_dataset(scenario, 6, tmp_path / "p.npz", workers=2, chunk_size=3)
    b = dataset.generate_dataset(
        scenario, 6, tmp_path / "r.npz", workers=2, chunk_size=3, backend="ray"
    )
    assert (a.computed_chunks, b.computed_chunks) == (2, 2)
    with np.load(a.out) as x, np.load(b.out) as y:
        assert x.files == y.files
        for key in x.files:
            np.testing.assert_array_equal(x[key], y[key], err_msg=key)


# -------------------------------------------------------------------------- methods


def test_methods_are_found_by_their_snake_case_class_name(monkeypatch):
    names = {"hold", "scripted", "solo_robot", "solo_human", "turn_taking", "intent"}
    assert names | {"phase_only", "oracle"} == set(ex.method_classes())
    with pytest.raises(ScenarioError, match="unknown method.*nope.*solo_robot"):
        ex.check_methods(["solo_robot", "nope"])

    @dc.dataclass
    class HandOver:
        gap: float = 0.5

    # A method added to the registry is available at once.
    monkeypatch.setitem(methods.METHODS, HandOver, methods.MethodSpec(HandOver, methods.hold_home))
    assert ex.method_classes()["hand_over"] is HandOver
    assert ex.check_methods(["hand_over", "solo_robot"]) == ["hand_over", "solo_robot"]
    assert ex.run_scenario(load_scenario(SCENARIO), "hand_over", 0).supervisor.method == HandOver()


def test_the_method_replaces_the_scenarios_and_keeps_its_own_parameters():
    base = load_scenario(SCENARIO)
    base.supervisor.method = SoloRobot(max_attempts=5)
    same = ex.run_scenario(base, "solo_robot", 2)
    assert same.supervisor.method == SoloRobot(max_attempts=5) and same.seed == base.seed + 2
    other = ex.run_scenario(base, "hold", 1)
    assert isinstance(other.supervisor.method, Hold) and other.seed == base.seed + 1
    assert base.seed == load_scenario(SCENARIO).seed  # the base is left as it was


def test_phase_only_intent_and_oracle_share_the_scenarios_rules():
    base = load_scenario(SCENARIO)
    base.supervisor.method = Intent(conflict_distance=0.15, strict_box_gate=True)
    for name, cls in [("phase_only", PhaseOnly), ("oracle", Oracle)]:
        method = ex.run_scenario(base, name, 0).supervisor.method
        assert type(method) is cls
        assert method.conflict_distance == 0.15 and method.strict_box_gate
        assert method.threshold == Intent().threshold
    # Other methods start from their own defaults.
    assert ex.run_scenario(base, "turn_taking", 0).supervisor.method == TurnTaking()


# ----------------------------------------------------------------------- statistics


def test_betainc_matches_closed_forms():
    for x in (0.1, 0.37, 0.8):
        assert statistics.betainc(1, 1, x) == pytest.approx(x, abs=1e-12)
        assert statistics.betainc(3, 1, x) == pytest.approx(x**3, abs=1e-12)
        assert statistics.betainc(1, 4, x) == pytest.approx(1 - (1 - x) ** 4, abs=1e-12)
        assert statistics.betainc(2.5, 0.5, x) == pytest.approx(
            1 - statistics.betainc(0.5, 2.5, 1 - x), abs=1e-12
        )


def test_paired_t_p_values_match_closed_forms_and_the_textbook():
    # df = 2: P(|T| > t) = 1 - t / sqrt(t^2 + 2). d = [1, 2, 6]: mean 3, sd sqrt(7).
    t, df, p = statistics.paired_t([1.0, 2.0, 6.0])
    assert t == pytest.approx(3 / (math.sqrt(7) / math.sqrt(3)))
    assert df == 2
    assert p == pytest.approx(1 - t / math.sqrt(t * t + 2), abs=1e-12)
    # df = 1 (Cauchy): P(|T| > t) = 1 - 2 atan(t) / pi. d = [1, 3]: t = 2 / (sqrt(2)/sqrt(2)) = 2.
    t, df, p = statistics.paired_t([1.0, 3.0])
    assert (t, df) == (pytest.approx(2.0), 1)
    assert p == pytest.approx(1 - 2 * math.atan(2.0) / math.pi, abs=1e-12)
    # Tables: t = 2.228 at 10 degrees of freedom is the two-sided 5 % point.
    assert statistics.betainc(5.0, 0.5, 10 / (10 + 2.228**2)) == pytest.approx(0.05, abs=2e-4)


def test_exact_wilcoxon_p_values_counted_by_hand():
    # n = 5, all positive: W+ = 15, the one most extreme of 32 sign patterns, two-sided 2/32.
    assert statistics.wilcoxon_signed_rank([0.5, 1, 2, 3, 4]) == (15.0, 5, pytest.approx(2 / 32))
    # One rank-2 difference negative: W+ = 13; W+ >= 13 in 3 of 32 patterns -> p = 6/32.
    assert statistics.wilcoxon_signed_rank([1, -2, 3, 4, 5]) == (13.0, 5, pytest.approx(6 / 32))
    # Zeros are dropped: the same as n = 5 all positive.
    assert statistics.wilcoxon_signed_rank([0, 1, 2, 3, 4, 5])[1:] == (5, pytest.approx(2 / 32))
    # Ties: |d| = 1, 1, 1, 2 -> midranks 2, 2, 2, 4; W+ = 8; W+ >= 8 in 4 of 16 -> p = 0.5.
    assert statistics.wilcoxon_signed_rank([1, 1, -1, 2]) == (8.0, 4, pytest.approx(0.5))
    assert statistics.wilcoxon_signed_rank([0, 0]) == (0.0, 0, 1.0)


# ---------------------------------------------------------------------------- table


def _summary(run, T, FD=None, **extra):
    s = {"run": run, "seed": run, "success": T is not None, "T": T, "cubes": 4}
    s["cubes_in_box"] = 4 if T is not None else 2
    if FD is not None:
        s["FD"] = FD
    if T is None:
        s["failure"] = "timeout: 2 of 4 cubes rest in the box after 60.0 s"
    return {**s, **extra}


def test_table_of_handcrafted_summaries():
    summaries = {
        "intent": [
            _summary(0, 30.0, -3.0, conflicts=0, min_separation=0.2, safety_violations=0),
            _summary(1, 34.0, -2.0, conflicts=0, min_separation=0.1, safety_violations=2),
            _summary(2, 32.0, -2.5, conflicts=0, min_separation=0.3, safety_violations=0),
        ],
        "turn_taking": [
            _summary(0, 40.0, -1.0, conflicts=1),
            _summary(1, 41.0, -0.5, conflicts=0),
            _summary(2, None),  # a timeout: no T, no FD, no metric keys at all
        ],
    }
    aggregated = table.aggregate(summaries)
    intent, turn = aggregated["methods"]["intent"], aggregated["methods"]["turn_taking"]
    assert intent["metrics"]["T"] == pytest.approx(
        {"mean": 32.0, "std": 2.0, "n": 3, "min": 30.0, "max": 34.0}
    )
    assert math.isnan(intent["metrics"]["H_IDLE"]["mean"])  # never reported: absent
    assert (turn["success"], turn["metrics"]["T"]["n"]) == (2, 2)
    assert turn["failed"] == [
        {"run": 2, "seed": 2, "failure": "timeout: 2 of 4 cubes rest in the box after 60.0 s"}
    ]
    paired = aggregated["paired"]["T"]  # layouts 0 and 1 only: differences -10, -7
    assert paired["n"] == 2 and paired["mean_difference"] == pytest.approx(-8.5)
    assert paired["wilcoxon_w_plus"] == 0.0 and paired["p_wilcoxon"] == pytest.approx(0.5)
    results = {c["check"]: c["result"] for c in aggregated["checks"]}
    assert results["FD: intent < turn-taking"] == "pass"
    assert results["zero same-cube conflicts in intent"] == "pass"
    assert results["every run ends with every cube in the box"] == "FAIL"
    # Intent's run 1 moved inside S_p for 2 ticks; turn_taking has no monitor's figures.
    safety = "zero protective-separation violations (ISO/TS 15066 S_p) in every run of every method"
    assert results[safety] == "FAIL"
    details = {c["check"]: c["detail"] for c in aggregated["checks"]}
    assert details[safety] == "turn_taking no monitor, intent 2 (most ticks in a run)"
    for run in summaries["intent"]:
        run["safety_violations"] = 0
    results = {c["check"]: c["result"] for c in table.aggregate(summaries)["checks"]}
    assert results[safety] == "pass"
    assert results["T: intent < turn-taking < solo human < solo robot"] == "not run"
    text = table.format_table(aggregated, wall_time=12.5)
    assert (
        "| T, task time (s) | 40.50 ± 0.71 | 40.69 ± 6.68 | 32.00 ± 2.00 | 36.49 ± 2.78 |" in text
    )
    assert "| H-IDLE (share of T) | NaN |  | NaN |  |" in text
    assert "- turn_taking run 2 (seed 2): timeout" in text
    assert "| T | 2 | -8.500 |" in text
    assert "12.5 s" in text


def _six_methods():
    """Three layouts of each of the six methods, given out of order; worked figures below."""
    t = {
        "oracle": [30.0, 31.0, 32.0],
        "intent": [30.6, 31.0, 33.6],
        "phase_only": [33.0, 34.0, 35.0],
        "turn_taking": [40.0, 41.0, 42.0],
        "solo_robot": [64.0, 64.5, 65.0],
        "solo_human": [58.0, 59.0, 60.0],
    }
    extra = {
        "intent": {"aborts": 2, "retargets": 1, "mind_changes": 3, "conflicts": 0},
        "phase_only": {"aborts": 0, "retargets": 2, "mind_changes": 3, "conflicts": 1},
    }
    return {
        m: [_summary(i, v, **extra.get(m, {})) for i, v in enumerate(ts)] for m, ts in t.items()
    }


def test_table_orders_the_six_methods_and_tests_intent_against_phase_only_and_the_oracle():
    aggregated = table.aggregate(_six_methods())
    assert list(aggregated["methods"]) == list(table.METHOD_ORDER)
    # intent minus phase_only: -2.4, -3.0, -1.4 (mean -2.267, sd 0.808: t -4.857 on 2 df).
    paired = aggregated["paired_phase_only"]["T"]
    assert paired["n"] == 3 and paired["mean_difference"] == pytest.approx(-6.8 / 3)
    assert paired["t"] == pytest.approx(-34 / 7) and paired["df"] == 2
    # Student's t on 2 df, two-sided: p = 1 - |t| / sqrt(t^2 + 2) = 0.0399.
    assert paired["p_t"] == pytest.approx(1 - (34 / 7) / math.sqrt((34 / 7) ** 2 + 2))
    # intent over oracle: 1.02, 1.0, 1.05; the means 31.733 / 31.0.
    ratio = aggregated["oracle_ratio"]
    assert ratio["n"] == 3 and ratio["mean_ratio"] == pytest.approx((1.02 + 1.0 + 1.05) / 3)
    assert ratio["max_ratio"] == pytest.approx(1.05)
    assert ratio["ratio_of_means"] == pytest.approx(95.2 / 93.0)
    results = {c["check"]: c["result"] for c in aggregated["checks"]}
    assert results["T: phase-only minus intent > 0, paired p < 0.01"] == "FAIL"  # p 0.04
    assert results["T intent within 3 % of the oracle's"] == "pass"  # 1.024
    assert results["same-cube conflicts: intent no more than phase-only"] == "pass"
    assert results["aborts: intent no more than phase-only"] == "FAIL"  # 2 against 0
    rows = aggregated["methods"]
    assert rows["intent"]["metrics"]["mind_changes"]["mean"] == 3.0
    assert math.isnan(rows["oracle"]["metrics"]["aborts"]["mean"])  # not written: NaN
    text = table.format_table(aggregated)
    assert "| metric | **solo_human** | paper | **solo_robot** | paper | **turn_taking** |" in text
    assert "**oracle** (upper bound)" in text
    assert "| robot aborts | NaN |  | NaN |  | NaN |  | 0.00 ± 0.00 |  | 2.00 ± 0.00 |" in text
    assert "## Paired test: intent minus phase_only, per layout" in text
    assert "| T | 3 | -2.267 | -4.857 (2) | 0.0399 |" in text
    assert "| 3 | 1.024 | 1.023 | 1.050 | 0.733 |" in text


def test_table_copes_with_any_subset_of_the_methods(tmp_path):
    six = _six_methods()
    for subset in (["intent"], ["oracle", "turn_taking"], ["phase_only", "solo_human"]):
        summaries = {m: six[m] for m in subset}
        aggregated = table.aggregate(summaries)
        assert list(aggregated["methods"]) == [m for m in table.METHOD_ORDER if m in subset]
        text = table.format_table(aggregated)
        results = {c["check"]: c["result"] for c in aggregated["checks"]}
        assert results["T: phase-only minus intent > 0, paired p < 0.01"] == "not run"
        assert results["T intent within 3 % of the oracle's"] == "not run"
        assert ("phase_only" in subset) == ("intent minus phase_only" in text)
        assert ("oracle" in subset) == ("(an upper bound)" in text)
        assert all(p.exists() for p in table.write_table(summaries, tmp_path / "_".join(subset)))
    # An unknown method goes after the six.
    assert table.ordered(["hold", "intent", "solo_robot"]) == ["solo_robot", "intent", "hold"]


def test_table_has_both_idle_forms():
    runs = [_summary(0, 30.0, RI=0.5, RI_with_waiting=0.9, H_IDLE=0.2, H_IDLE_with_waiting=0.3)]
    text = table.format_table(table.aggregate({"intent": runs}))
    assert "| RI, robot idle per cycle (s) | 0.50 |" in text
    assert "| RI, waiting as idle (s) | 0.90 |" in text
    assert "| H-IDLE, waiting as idle (share of T) | 0.300 |" in text


def test_missing_methods_and_metrics_never_crash(tmp_path):
    summaries = {"solo_robot": [None, {"T": None, "success": False}], "hold": []}
    paths = table.write_table(summaries, tmp_path)
    assert all(p.exists() for p in paths)
    assert "not run (needs both intent and turn_taking)" in paths[0].read_text()
    figures = plot_phase_diagram(summaries, tmp_path / "fig")
    assert [p.suffix for p in figures] == [".png", ".svg"]
