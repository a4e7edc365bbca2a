"""The paper's experiment (Sections V-VI): every method on the same seeded layouts, Table I,
the phase diagram of Fig. 5.

Pairing: run ``i`` of every method uses the scenario with ``seed = scenario.seed + i`` (the
seed of the layout, the noise and the person's choices), so per-layout differences between
methods are paired. The method replaces the scenario's ``supervisor.method`` by a
default-constructed member of :data:`diagrams.scenario.SupervisorMethod` whose snake-case
class name is the method's name (``turn_taking`` -> ``TurnTaking``); a scenario already using
that method keeps its parameters. A method added to the union is available here at once.

Files under ``out`` (``results/`` by default):

* ``runs/manifest.json``: the base scenario (YAML); a folder holding another scenario's runs is
  refused, so resumed runs always belong to this experiment;
* ``runs/<method>/run_<i>/summary.json``: :meth:`SimulationResult.summary` plus ``run`` and
  ``layout_seed``; a failed run (a timeout, or an exception, whose traceback is kept beside it
  as ``traceback.txt``) records ``failure`` and is reported in the table, never dropped. A
  finished run is reused on the next invocation (resumable); a run that raised is run again;
* ``table1.md`` / ``table1.json`` / ``table1.csv`` / ``table1_runs.csv``: :func:`write_table`;
* ``phase_diagram.png`` / ``.svg``: :func:`plot_phase_diagram`.

Metrics are read from the summaries with ``.get``: one a summary lacks (or holds as None) is
absent (NaN in the table). Statistics: mean and sample standard deviation (ddof 1) over the
runs that have the metric; intent against turn-taking by an exact Wilcoxon signed-rank test
(the signed-rank sum's null distribution counted over all 2^n sign patterns, midranks for
ties, zero differences dropped) and a paired t-test (p from the regularized incomplete beta
function, evaluated here by its continued fraction; scipy is not a dependency).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses as dc
import json
import math
import time
import traceback
import typing
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from diagrams import scenario as scenario_module
from diagrams.parallel import imap_unordered

# Table I of the paper: method -> metric -> (mean, std), s.
PAPER = {
    "solo_human": {"T": (57.05, 4.49)},
    "solo_robot": {"T": (64.55, 1.33)},
    "turn_taking": {
        "T": (40.69, 6.68),
        "FD": (-0.85, 0.07),
        "RI": (1.09, 0.62),
        "HI": (2.02, 0.74),
    },
    "intent": {"T": (36.49, 2.78), "FD": (-2.91, 0.26), "RI": (0.62, 0.22), "HI": (0.97, 0.28)},
}
PAPER_NAMES = {
    "solo_human": "Solo human",
    "solo_robot": "Solo robot",
    "turn_taking": "Collab. baseline (turn-taking)",
    "intent": "Intent",
}
# (summary key, label, format) in table order.
METRICS = [
    ("T", "T, task time (s)", ".2f"),
    ("FD", "FD, functional delay (s)", ".2f"),
    ("RI", "RI, robot idle per cycle (s)", ".2f"),
    ("HI", "HI, human idle per cycle (s)", ".2f"),
    ("H_IDLE", "H-IDLE (share of T)", ".3f"),
    ("R_IDLE", "R-IDLE (share of T)", ".3f"),
    ("C_ACT", "C-ACT (share of T)", ".3f"),
    ("F_DEL", "F-DEL (share of T)", ".3f"),
    ("conflicts", "same-cube conflicts", ".2f"),
    ("box_conflicts", "box conflicts", ".2f"),
    ("min_separation", "min. hand-robot separation (m)", ".3f"),
]
PAIRED = ("intent", "turn_taking")  # the paired test: first minus second, per layout
PAIRED_KEYS = ("T", "FD")


# ------------------------------------------------------------------------------ methods


def method_classes() -> dict[str, type]:
    """Snake-case name -> class of every member of the scenario's method union."""
    from diagrams.collaboration import method_name

    return {method_name(cls()): cls for cls in typing.get_args(scenario_module.SupervisorMethod)}


def check_methods(names: Sequence[str]) -> list[str]:
    """The names, checked against the union; raises ScenarioError naming the unknown ones."""
    known = method_classes()
    names = [n.strip() for n in names if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise scenario_module.ScenarioError(
            f"--methods: unknown method(s) {', '.join(unknown) or '(none given)'}; known: "
            + ", ".join(known)
        )
    if len(set(names)) != len(names):
        raise scenario_module.ScenarioError(f"--methods: a method is named twice in {names}")
    return names


def run_scenario(base, method: str, run: int):
    """The scenario of run ``run`` of ``method``: seed ``base.seed + run``, the method set."""
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    from diagrams.collaboration import method_name

    scenario = yaml_load_typed(schema=scenario_module.Scenario, data=yaml_dump_typed(base))
    scenario.seed = base.seed + run
    if method_name(scenario.supervisor.method) != method:
        scenario.supervisor.method = method_classes()[method]()
    return scenario


def run_one(job) -> dict:
    """Runs one job ``(scenario_yaml, method, run)``; returns ``{"summary", "traceback"}``.

    Never raises: an exception becomes a failed summary and its traceback text.
    """
    from pydrake.common.yaml import yaml_load_typed

    from diagrams.collaboration import simulate

    text, method, run = job
    base = yaml_load_typed(schema=scenario_module.Scenario, data=text)
    seed = base.seed + run
    try:
        scenario = run_scenario(base, method, run)
        scenario_module.validate_scenario(scenario, f"{method} run {run} (seed {seed})")
        summary = simulate(scenario).summary()
        error = None
    except Exception as e:  # noqa: BLE001 (a failed run is recorded, never lost)
        summary = {
            "method": method,
            "seed": seed,
            "success": False,
            "T": None,
            "failure": f"error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
            "error": True,
        }
        error = traceback.format_exc()
    summary.update(run=run, layout_seed=seed)
    return {"summary": summary, "traceback": error}


# --------------------------------------------------------------------------- running


@dc.dataclass
class ExperimentResult:
    """What :func:`run_experiment` did; ``summaries[method][run]`` is that run's summary."""

    summaries: dict[str, list[dict]]
    resumed: int
    computed: int
    failed: int  # runs without success (timeouts and exceptions), resumed ones included
    wall_time: float  # s, this invocation
    out: Path


def run_path(out: Path, method: str, run: int) -> Path:
    """Where run ``run`` of ``method`` keeps its summary.json."""
    return Path(out) / "runs" / method / f"run_{run:03d}" / "summary.json"


def run_experiment(
    scenario,
    methods: Sequence[str],
    runs: int,
    out,
    workers: int = 2,
    backend: str = "process",
    address: str | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> ExperimentResult:
    """Runs (or resumes) ``runs`` paired runs of every method; ``progress(done, total, failed)``.

    Raises ValueError when ``out/runs`` holds another scenario's runs.
    """
    from pydrake.common.yaml import yaml_dump_typed

    t0 = time.perf_counter()
    methods = check_methods(methods)
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    out = Path(out)
    text = yaml_dump_typed(scenario)
    manifest = out / "runs" / "manifest.json"
    if manifest.exists():
        if json.loads(manifest.read_text()).get("scenario") != text:
            raise ValueError(
                f"{manifest.parent}: holds runs of another scenario (or other --set values); "
                "remove the folder or choose another --out"
            )
    else:
        manifest.parent.mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps({"scenario": text}, indent=1) + "\n")

    summaries: dict[str, list] = {m: [None] * runs for m in methods}
    jobs = []
    for method in methods:
        for i in range(runs):
            path = run_path(out, method, i)
            try:
                old = json.loads(path.read_text())
            except (OSError, ValueError):
                old = None
            if old is not None and not old.get("error"):
                summaries[method][i] = old
            else:
                jobs.append((text, method, i))
    resumed = sum(s is not None for ss in summaries.values() for s in ss)
    total = resumed + len(jobs)
    failed = sum(not s.get("success") for ss in summaries.values() for s in ss if s)
    done = resumed
    if progress:
        progress(done, total, failed)
    results = contextlib.closing(imap_unordered(run_one, jobs, workers, backend, address))
    with results as finished:  # an interrupt stops the workers at once
        for result in finished:
            _record(out, result, summaries)
            done += 1
            failed += not result["summary"].get("success")
            if progress:
                progress(done, total, failed)
    return ExperimentResult(summaries, resumed, len(jobs), failed, time.perf_counter() - t0, out)


def _record(out: Path, result: dict, summaries: dict) -> None:
    """Writes a finished run's summary.json (and traceback.txt) and keeps its summary."""
    summary = result["summary"]
    path = run_path(out, summary["method"], summary["run"])
    path.parent.mkdir(parents=True, exist_ok=True)
    trace = path.with_name("traceback.txt")
    if result["traceback"]:
        trace.write_text(result["traceback"])
        summary["traceback"] = str(trace)
    elif trace.exists():
        trace.unlink()
    _write_atomic(path, json.dumps(summary, indent=2) + "\n")
    summaries[summary["method"]][summary["run"]] = summary


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


# ------------------------------------------------------------------------ statistics


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz evaluation)."""
    tiny, eps = 1e-300, 1e-15
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        for num in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < eps:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b), for a, b > 0 and 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(log_front) * _betacf(b, a, 1.0 - x) / b


def paired_t(d) -> tuple[float, int, float]:
    """Paired t-test on differences ``d``: (t, degrees of freedom, two-sided p)."""
    d = np.asarray(d, dtype=float)
    n = len(d)
    if n < 2:
        return math.nan, max(n - 1, 0), math.nan
    sd = float(np.std(d, ddof=1))
    mean = float(np.mean(d))
    if sd == 0.0:  # every difference equal: certain unless all are zero
        return (math.copysign(math.inf, mean) if mean else math.nan), n - 1, float(mean == 0)
    t = mean / (sd / math.sqrt(n))
    df = n - 1
    return t, df, betainc(df / 2.0, 0.5, df / (df + t * t))


def wilcoxon_signed_rank(d) -> tuple[float, int, float]:
    """Exact Wilcoxon signed-rank test: (W+, pairs used, two-sided p).

    Zero differences are dropped; tied magnitudes get their mean rank; the null distribution
    of W+ is counted exactly over all 2^n sign patterns (a sum-count recursion).
    """
    d = np.asarray(d, dtype=float)
    d = d[d != 0.0]
    n = len(d)
    if n == 0:
        return 0.0, 0, 1.0
    magnitude = np.abs(d)
    order = np.argsort(magnitude, kind="stable")
    ranks = np.empty(n)
    i = 0
    while i < n:  # midranks over runs of equal magnitudes
        j = i
        while j + 1 < n and magnitude[order[j + 1]] == magnitude[order[i]]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    doubled = np.rint(2 * ranks).astype(int)  # midranks are halves: count in half units
    counts = np.zeros(int(doubled.sum()) + 1)
    counts[0] = 1.0
    for r in doubled:
        counts[r:] = counts[r:] + counts[: len(counts) - r].copy()
    probabilities = counts / counts.sum()
    w = int(doubled[d > 0].sum())
    low, high = probabilities[: w + 1].sum(), probabilities[w:].sum()
    return w / 2.0, n, float(min(1.0, 2.0 * min(low, high)))


# --------------------------------------------------------------------------- the table


def _value(summary: dict | None, key: str) -> float:
    """A summary's metric as a float; NaN when absent, None or not a number."""
    if not summary:
        return math.nan
    value = summary.get(key)
    try:
        return float(value) if value is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def _stats(values) -> dict:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return {"mean": math.nan, "std": math.nan, "n": 0, "min": math.nan, "max": math.nan}
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if len(v) > 1 else math.nan,
        "n": len(v),
        "min": float(v.min()),
        "max": float(v.max()),
    }


def succeeded(summary: dict | None) -> bool:
    """Every cube ended in the box (and the run says it succeeded)."""
    if not summary or not summary.get("success"):
        return False
    cubes, inside = summary.get("cubes"), summary.get("cubes_in_box")
    return cubes is None or inside is None or inside == cubes


def aggregate(summaries: dict[str, list[dict]]) -> dict:
    """Per method: runs, successes, failures and every metric's statistics; the paired tests;
    the checks of the paper's claims."""
    table = {"methods": {}, "paper": PAPER}
    for method, runs in summaries.items():
        runs = list(runs)
        metrics = {key: _stats(_value(s, key) for s in runs) for key, _, _ in METRICS}
        failures = [
            {"run": s.get("run", i), "seed": s.get("seed"), "failure": s.get("failure", "")}
            for i, s in enumerate(runs)
            if s is not None and not succeeded(s)
        ]
        table["methods"][method] = {
            "runs": len(runs),
            "success": sum(succeeded(s) for s in runs),
            "failed": failures,
            "conflicts_total": int(np.nansum([_value(s, "conflicts") for s in runs] or [0])),
            "wall_time": float(np.nansum([_value(s, "wall_time") for s in runs] or [0])),
            "metrics": metrics,
        }
    table["paired"] = paired_tests(summaries)
    table["checks"] = checks(table)
    return table


def paired_tests(summaries: dict, a: str = PAIRED[0], b: str = PAIRED[1]) -> dict:
    """``a`` minus ``b`` per layout (same run index), for T and FD; {} when either is missing."""
    if a not in summaries or b not in summaries:
        return {}
    out = {}
    for key in PAIRED_KEYS:
        pairs = [
            (_value(x, key), _value(y, key))
            for x, y in zip(summaries[a], summaries[b], strict=False)
        ]
        d = np.array([x - y for x, y in pairs if math.isfinite(x) and math.isfinite(y)])
        t, df, p_t = paired_t(d)
        w, n_w, p_w = wilcoxon_signed_rank(d) if len(d) else (math.nan, 0, math.nan)
        out[key] = {
            "n": len(d),
            "mean_difference": float(d.mean()) if len(d) else math.nan,
            "t": t,
            "df": df,
            "p_t": p_t,
            "wilcoxon_w_plus": w,
            "wilcoxon_n": n_w,
            "p_wilcoxon": p_w,
        }
    return out


def checks(table: dict) -> list[dict]:
    """The paper's claims (issue 9's "Show"), each passed, failed or not run."""
    m = table["methods"]

    def mean(method, key):
        return m[method]["metrics"][key]["mean"] if method in m else math.nan

    order = ["intent", "turn_taking", "solo_human", "solo_robot"]
    t = [mean(x, "T") for x in order]
    rows = []

    def add(name, values, ok, detail):
        if any(not math.isfinite(v) for v in values):
            rows.append({"check": name, "result": "not run", "detail": detail})
        else:
            rows.append({"check": name, "result": "pass" if ok else "FAIL", "detail": detail})

    add(
        "T: intent < turn-taking < solo human < solo robot",
        t,
        all(x < y for x, y in zip(t, t[1:], strict=False)),
        " < ".join(f"{name} {v:.2f}" for name, v in zip(order, t, strict=True)),
    )
    fd = [mean("intent", "FD"), mean("turn_taking", "FD")]
    add("FD: intent < turn-taking", fd, fd[0] < fd[1], f"{fd[0]:.2f} vs {fd[1]:.2f} s")
    add(
        "T intent <= 0.92 x T turn-taking (paper 0.90)",
        t[:2],
        t[0] <= 0.92 * t[1],
        f"ratio {t[0] / t[1]:.3f}" if t[1] else "",
    )
    conflicts = m["intent"]["conflicts_total"] if "intent" in m else math.nan
    add("zero same-cube conflicts in intent", [conflicts], conflicts == 0, f"{conflicts}")
    lows = [v["metrics"]["min_separation"]["min"] for v in m.values()]
    lows = [x for x in lows if math.isfinite(x)]
    low = min(lows, default=math.nan)
    add("hand-robot separation >= 10 cm in every run", [low], low >= 0.10, f"min {low:.3f} m")
    runs = sum(v["runs"] for v in m.values())
    ok = sum(v["success"] for v in m.values())
    add("every run ends with every cube in the box", [runs], ok == runs, f"{ok} of {runs} runs")
    return rows


def _cell(stats: dict, fmt: str) -> str:
    mean, std = stats["mean"], stats["std"]
    if not math.isfinite(mean):
        return "NaN"
    return f"{mean:{fmt}} ± {std:{fmt}}" if math.isfinite(std) else f"{mean:{fmt}}"


def _p(p: float) -> str:
    return "NaN" if not math.isfinite(p) else (f"{p:.4f}" if p >= 1e-4 else f"{p:.1e}")


def format_table(table: dict, wall_time: float | None = None) -> str:
    """Markdown: Table I beside the paper's, the failures, the paired tests, the checks."""
    methods = list(table["methods"])
    header = ["metric"] + [c for m in methods for c in (f"**{m}**", "paper")]
    lines = [
        "# Table I: task performance and fluency (mean ± std over runs)",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for key, label, fmt in METRICS:
        cells = [label]
        for m in methods:
            cells.append(_cell(table["methods"][m]["metrics"][key], fmt))
            paper = PAPER.get(m, {}).get(key)
            cells.append(f"{paper[0]:.2f} ± {paper[1]:.2f}" if paper else "")
        lines.append("| " + " | ".join(cells) + " |")
    for label, field in [("runs", "runs"), ("success (every cube in the box)", "success")]:
        cells = [label] + [c for m in methods for c in (str(table["methods"][m][field]), "")]
        lines.append("| " + " | ".join(cells) + " |")
    cells = ["min. separation over runs (m)"]
    for m in methods:
        low = table["methods"][m]["metrics"]["min_separation"]["min"]
        cells += ["NaN" if not math.isfinite(low) else f"{low:.3f}", ""]
    lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Paper columns: " + "; ".join(f"{m} = {PAPER_NAMES[m]}" for m in PAPER) + ". FD, RI, HI "
        "in signed seconds (RI, HI: mean idle gap per pick-and-place cycle); H-IDLE, R-IDLE, "
        "C-ACT, F-DEL: Hoffman's fractions of the task time. NaN: no run has the metric.",
        "",
    ]
    failed = [(m, f) for m in methods for f in table["methods"][m]["failed"]]
    lines.append("## Failed runs")
    lines.append("")
    lines += [f"- {m} run {f['run']} (seed {f['seed']}): {f['failure']}" for m, f in failed] or [
        "none"
    ]
    lines += ["", f"## Paired test: {PAIRED[0]} minus {PAIRED[1]}, per layout", ""]
    if table["paired"]:
        lines += [
            "| metric | pairs | mean difference | t (df) | p (t-test) | W+ | p (exact Wilcoxon) |",
            "|---|---|---|---|---|---|---|",
        ]
        for key, r in table["paired"].items():
            lines.append(
                f"| {key} | {r['n']} | {r['mean_difference']:.3f} | {r['t']:.3f} ({r['df']}) | "
                f"{_p(r['p_t'])} | {r['wilcoxon_w_plus']:g} | {_p(r['p_wilcoxon'])} |"
            )
        lines += ["", "Two-sided p-values; the Wilcoxon test is exact (zero differences dropped)."]
    else:
        lines.append(f"not run (needs both {PAIRED[0]} and {PAIRED[1]})")
    lines += ["", "## Checks (the paper's claims)", ""]
    lines += [f"- [{c['result']}] {c['check']}: {c['detail']}" for c in table["checks"]]
    simulated = sum(v["wall_time"] for v in table["methods"].values())
    lines += ["", f"Simulation wall time, summed over runs: {simulated:.1f} s."]
    if wall_time is not None:
        lines.append(f"Wall time of the invocation that wrote this table: {wall_time:.1f} s.")
    return "\n".join(lines) + "\n"


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


def write_table(summaries: dict, out, wall_time: float | None = None) -> list[Path]:
    """Writes table1.md, table1.json (null for NaN), table1.csv and table1_runs.csv."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = aggregate(summaries)
    table["wall_time"] = wall_time
    paths = [out / f"table1.{ext}" for ext in ("md", "json", "csv")] + [out / "table1_runs.csv"]
    paths[0].write_text(format_table(table, wall_time))
    paths[1].write_text(json.dumps(_jsonable(table), indent=2) + "\n")
    with paths[2].open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "metric", "mean", "std", "n", "paper_mean", "paper_std"])
        for m, row in table["methods"].items():
            for key, _, _ in METRICS:
                s = row["metrics"][key]
                paper = PAPER.get(m, {}).get(key, ("", ""))
                writer.writerow([m, key, s["mean"], s["std"], s["n"], *paper])
    keys = [k for k, _, _ in METRICS]
    with paths[3].open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "run", "seed", "success", *keys, "failure"])
        for m, runs in summaries.items():
            for i, s in enumerate(runs):
                s = s or {}
                writer.writerow(
                    [m, s.get("run", i), s.get("seed"), succeeded(s)]
                    + [_value(s, k) for k in keys]
                    + [s.get("failure", "")]
                )
    return paths


# -------------------------------------------------------------------------- the figure

PHASE_COLOURS = {  # the paper's reach / transport / retreat colour code; grasp and release thin
    "reach": "#4C72B0",
    "transport": "#DD8452",
    "retreat": "#55A868",
    "grasp": "#7F7F7F",
    "release": "#7F7F7F",
}


def best_run(runs: list[dict]) -> dict | None:
    """The successful run with the smallest T; else the run with the most cubes boxed."""
    done = [s for s in runs if s and succeeded(s) and math.isfinite(_value(s, "T"))]
    if done:
        return min(done, key=lambda s: _value(s, "T"))
    rest = [s for s in runs if s]
    return max(rest, key=lambda s: _value(s, "cubes_in_box") or 0, default=None)


def _origin_and_end(summary: dict) -> tuple[float, float]:
    """The task's start (first motion) and its length T, from the summary or its phases."""
    rows = [r for agent in summary.get("phases", {}).values() for r in agent if r[0] != "idle"]
    start = _value(summary, "first_motion")
    if not math.isfinite(start):
        start = min((r[1] for r in rows), default=0.0)
    length = _value(summary, "T")
    if not math.isfinite(length):
        length = max((r[2] for r in rows), default=start) - start
    return start, length


def plot_phase_diagram(summaries: dict[str, list[dict]], path) -> list[Path]:
    """The paper's Fig. 5: one row per method (its best run), human and robot lanes,
    colour-coded reach/transport/retreat blocks labelled with their durations; PNG and SVG
    (``path`` with either suffix; SVG text kept as text)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    paths = [path.with_suffix(".png"), path.with_suffix(".svg")]
    with plt.rc_context({"svg.fonttype": "none"}):
        fig = _draw_phase_diagram(summaries, plt)
        for p in paths:
            fig.savefig(p, dpi=150)
    plt.close(fig)
    return paths


def _draw_phase_diagram(summaries: dict[str, list[dict]], plt):
    from matplotlib.patches import Patch

    methods = list(summaries)
    best = {m: best_run(summaries[m]) for m in methods}
    spans = {m: _origin_and_end(s) if s else (0.0, 0.0) for m, s in best.items()}
    x_max = max([length for _, length in spans.values()] + [1.0]) * 1.02
    fig, axes = plt.subplots(
        len(methods), 1, figsize=(16, 1.4 * len(methods) + 0.9), sharex=True, squeeze=False
    )
    for ax, m in zip(axes[:, 0], methods, strict=True):
        summary = best[m]
        ax.set_yticks([1, 0], ["human", "robot"])
        ax.set_ylim(-0.6, 1.6)
        ax.set_xlim(0, x_max)
        if summary is None:
            ax.set_title(f"{m}: no run", loc="left", fontsize=9)
            continue
        start, length = spans[m]
        for lane, agent in [(1, "human"), (0, "robot")]:
            for name, s, e, _cube in summary.get("phases", {}).get(agent, []):
                if name not in PHASE_COLOURS:
                    continue  # idle: blank
                thin = name in ("grasp", "release")
                height = 0.3 if thin else 0.8
                ax.broken_barh(
                    [(s - start, e - s)],
                    (lane - height / 2, height),
                    facecolor=PHASE_COLOURS[name],
                    edgecolor="white",
                    linewidth=0.5,
                )
                if not thin and (e - s) >= 0.01 * x_max:
                    wide = (e - s) >= 0.035 * x_max  # room for the label across the block
                    ax.text(
                        (s + e) / 2 - start,
                        lane,
                        f"{e - s:.2f}",
                        ha="center",
                        va="center",
                        fontsize=6 if wide else 5,
                        rotation=0 if wide else 90,
                        color="white",
                    )
        ax.axvline(length, color="k", lw=0.8, ls="--")
        title = (
            f"{m}: run {summary.get('run', '?')} (seed {summary.get('seed')}), T = {length:.2f} s"
        )
        fd = _value(summary, "FD")
        if math.isfinite(fd):
            title += f", FD = {fd:.2f} s"
        if not succeeded(summary):
            title += f" - FAILED: {summary.get('failure', '')}"
        ax.set_title(title, loc="left", fontsize=9)
    axes[-1, 0].set_xlabel("time since the first motion (s)")
    fig.legend(
        handles=[Patch(color=PHASE_COLOURS[k], label=k) for k in ("reach", "transport", "retreat")]
        + [Patch(color=PHASE_COLOURS["grasp"], label="grasp / release")],
        loc="upper right",
        ncol=4,
        fontsize=8,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig
