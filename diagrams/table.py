"""Table I of the paper from the runs' summaries: Markdown, JSON and CSV.

:func:`aggregate` gathers, per method (in :data:`METHOD_ORDER`, any subset), the runs, the
successes, the failures and every metric's statistics (:func:`diagrams.statistics.describe`),
the paired tests per layout (:func:`diagrams.statistics.paired_t`, exact
:func:`diagrams.statistics.wilcoxon_signed_rank`) of intent minus turn-taking and, where those
methods ran, intent minus phase-only and intent against the oracle (an upper bound: the
ratio of their T), and the checks of the paper's claims and of prediction's;
:func:`format_table` writes it as Markdown beside the paper's values; :func:`write_table` writes
``table1.md``, ``table1.json`` (null for NaN), ``table1.csv`` and ``table1_runs.csv``.

Metrics are read from the summaries with ``.get``: one a summary lacks (or holds as None) is
absent (NaN in the table).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from diagrams.outputs import atomic_path
from diagrams.statistics import describe, paired_t, wilcoxon_signed_rank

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
# The methods' column order; others follow in the order given.
METHOD_ORDER = ("solo_human", "solo_robot", "turn_taking", "phase_only", "intent", "oracle")
UPPER_BOUND = "oracle"  # reads the simulated person's committed cube: not a robot's method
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
    ("RI_with_waiting", "RI, waiting as idle (s)", ".2f"),
    ("HI_with_waiting", "HI, waiting as idle (s)", ".2f"),
    ("H_IDLE_with_waiting", "H-IDLE, waiting as idle (share of T)", ".3f"),
    ("R_IDLE_with_waiting", "R-IDLE, waiting as idle (share of T)", ".3f"),
    ("C_ACT", "C-ACT (share of T)", ".3f"),
    ("robot_idle_at_reach_onset", "share of the person's reach onsets, robot idle", ".3f"),
    ("robot_starts_in_human_reach", "share of robot cycles started in a human reach", ".3f"),
    ("F_DEL", "F-DEL (share of T)", ".3f"),
    ("conflicts", "same-cube conflicts", ".2f"),
    ("box_conflicts", "box conflicts", ".2f"),
    ("aborts", "robot aborts", ".2f"),
    ("retargets", "person's re-targets (the robot took its cube)", ".2f"),
    ("mind_changes", "person's mind changes mid-reach", ".2f"),
    ("min_separation", "min. hand point-link axis separation (m)", ".3f"),
    ("safety_violations", "protective-separation violations (ticks)", ".1f"),
    ("unbraked_violations", "of which unbraked (ticks)", ".1f"),
    ("min_surface_separation", "min. surface separation (m)", ".3f"),
    ("min_moving_separation", "min. surface separation, robot moving (m)", ".3f"),
    ("slowed_share", "share of time slowed", ".3f"),
    ("stopped_share", "share of time stopped", ".3f"),
]
PAIRED = ("intent", "turn_taking")  # the paired test: first minus second, per layout
PAIRED_PHASE_ONLY = ("intent", "phase_only")  # the same, against the rules without prediction
PAIRED_KEYS = ("T", "FD")


def metric(summary: dict | None, key: str) -> float:
    """A summary's metric as a float; NaN when absent, None or not a number."""
    if not summary:
        return math.nan
    value = summary.get(key)
    try:
        return float(value) if value is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def succeeded(summary: dict | None) -> bool:
    """Every cube ended in the box (and the run says it succeeded)."""
    if not summary or not summary.get("success"):
        return False
    cubes, inside = summary.get("cubes"), summary.get("cubes_in_box")
    return cubes is None or inside is None or inside == cubes


def ordered(methods) -> list[str]:
    """``methods`` in :data:`METHOD_ORDER`, any others after them in their given order."""
    methods = list(methods)
    known = [m for m in METHOD_ORDER if m in methods]
    return known + [m for m in methods if m not in METHOD_ORDER]


def aggregate(summaries: dict[str, list[dict]]) -> dict:
    """Per method: runs, successes, failures and every metric's statistics; the paired tests;
    the checks of the paper's claims."""
    table = {"methods": {}, "paper": PAPER}
    summaries = {m: summaries[m] for m in ordered(summaries)}
    for method, runs in summaries.items():
        runs = list(runs)
        metrics = {key: describe(metric(s, key) for s in runs) for key, _, _ in METRICS}
        failures = [
            {"run": s.get("run", i), "seed": s.get("seed"), "failure": s.get("failure", "")}
            for i, s in enumerate(runs)
            if s is not None and not succeeded(s)
        ]
        table["methods"][method] = {
            "runs": len(runs),
            "success": sum(succeeded(s) for s in runs),
            "failed": failures,
            "conflicts_total": int(np.nansum([metric(s, "conflicts") for s in runs] or [0])),
            "wall_time": float(np.nansum([metric(s, "wall_time") for s in runs] or [0])),
            "metrics": metrics,
        }
    table["paired"] = paired_tests(summaries)
    table["paired_phase_only"] = paired_tests(summaries, *PAIRED_PHASE_ONLY)
    table["oracle_ratio"] = oracle_ratio(summaries)
    table["checks"] = checks(table)
    return table


def oracle_ratio(summaries: dict, a: str = "intent", bound: str = UPPER_BOUND) -> dict:
    """``a``'s T over the oracle's per layout (same run index), with the paired test of their
    difference; {} when either is missing."""
    if a not in summaries or bound not in summaries:
        return {}
    pairs = [
        (metric(x, "T"), metric(y, "T"))
        for x, y in zip(summaries[a], summaries[bound], strict=False)
    ]
    pairs = [(x, y) for x, y in pairs if math.isfinite(x) and math.isfinite(y) and y > 0]
    ratios = np.array([x / y for x, y in pairs])
    d = np.array([x - y for x, y in pairs])
    t, df, p_t = paired_t(d)
    return {
        "n": len(pairs),
        "mean_ratio": float(ratios.mean()) if len(pairs) else math.nan,
        "max_ratio": float(ratios.max()) if len(pairs) else math.nan,
        "ratio_of_means": (
            float(np.mean([x for x, _ in pairs]) / np.mean([y for _, y in pairs]))
            if pairs
            else math.nan
        ),
        "mean_difference": float(d.mean()) if len(d) else math.nan,
        "t": t,
        "df": df,
        "p_t": p_t,
    }


def paired_tests(summaries: dict, a: str = PAIRED[0], b: str = PAIRED[1]) -> dict:
    """``a`` minus ``b`` per layout (same run index), for T and FD; {} when either is missing."""
    if a not in summaries or b not in summaries:
        return {}
    out = {}
    for key in PAIRED_KEYS:
        pairs = [
            (metric(x, key), metric(y, key))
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
    """The paper's claims, each passed, failed or not run."""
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
    # ISO/TS 15066 speed and separation monitoring: no tick with the robot moving nearer to
    # the person than the protective separation distance S_p, in any run of any method.
    # A method without a monitor (no figures) is named but not judged.
    worst = {k: v["metrics"]["safety_violations"]["max"] for k, v in m.items()}
    judged = [x for x in worst.values() if math.isfinite(x)]
    add(
        "zero protective-separation violations (ISO/TS 15066 S_p) in every run of every method",
        judged or [math.nan],
        all(x == 0 for x in judged),
        ", ".join(
            f"{k} {x:.0f}" if math.isfinite(x) else f"{k} no monitor" for k, x in worst.items()
        )
        + " (most ticks in a run)",
    )
    # Prediction's claims, where phase_only and oracle ran (the contested scene's).
    paired = table.get("paired_phase_only", {}).get("T", {})
    gain, p = paired.get("mean_difference", math.nan), paired.get("p_t", math.nan)
    add(
        "T: phase-only minus intent > 0, paired p < 0.01",
        [gain, p],
        gain < 0 and p < 0.01,
        f"intent minus phase-only {gain:.2f} s, p {_p(p)}",
    )
    ratio = table.get("oracle_ratio", {}).get("ratio_of_means", math.nan)
    add("T intent within 3 % of the oracle's", [ratio], ratio <= 1.03, f"ratio {ratio:.3f}")
    for key, label in (("conflicts", "same-cube conflicts"), ("aborts", "aborts")):
        pair = [mean("intent", key), mean("phase_only", key)]
        add(
            f"{label}: intent no more than phase-only",
            pair,
            pair[0] <= pair[1],
            f"{pair[0]:.2f} vs {pair[1]:.2f} per run",
        )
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


def column_name(method: str) -> str:
    """A method's column head (the oracle's says it is an upper bound)."""
    return f"**{method}** (upper bound)" if method == UPPER_BOUND else f"**{method}**"


def _paired_lines(paired: dict, a: str, b: str) -> list[str]:
    lines = ["", f"## Paired test: {a} minus {b}, per layout", ""]
    if not paired:
        return lines + [f"not run (needs both {a} and {b})"]
    lines += [
        "| metric | pairs | mean difference | t (df) | p (t-test) | W+ | p (exact Wilcoxon) |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, r in paired.items():
        lines.append(
            f"| {key} | {r['n']} | {r['mean_difference']:.3f} | {r['t']:.3f} ({r['df']}) | "
            f"{_p(r['p_t'])} | {r['wilcoxon_w_plus']:g} | {_p(r['p_wilcoxon'])} |"
        )
    return lines + [
        "",
        "Two-sided p-values; the Wilcoxon test is exact (zero differences dropped).",
    ]


def format_table(table: dict, wall_time: float | None = None) -> str:
    """Markdown: Table I beside the paper's, the failures, the paired tests, the checks."""
    methods = list(table["methods"])
    header = ["metric"] + [c for m in methods for c in (column_name(m), "paper")]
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
    for label, key, stat, fmt in [
        (
            "most protective-separation violations in a run (ticks)",
            "safety_violations",
            "max",
            ".0f",
        ),
        ("min. surface separation over runs (m)", "min_surface_separation", "min", ".3f"),
        ("the same, robot moving (m)", "min_moving_separation", "min", ".3f"),
        ("share of time slowed, most in a run", "slowed_share", "max", ".3f"),
        ("share of time stopped, most in a run", "stopped_share", "max", ".3f"),
    ]:
        cells = [label]
        for m in methods:
            value = table["methods"][m]["metrics"][key][stat]
            cells += ["NaN" if not math.isfinite(value) else f"{value:{fmt}}", ""]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Paper columns: " + "; ".join(f"{m} = {PAPER_NAMES[m]}" for m in PAPER) + ". FD, RI, HI "
        "in signed seconds (RI, HI: mean idle gap per pick-and-place cycle); H-IDLE, R-IDLE, "
        "C-ACT, F-DEL: Hoffman's fractions of the task time. The paper's idle counts an "
        "agent's waiting (holding a cube until the box is free) as activity; the rows "
        "'waiting as idle' count it as idle. NaN: no run has the metric.",
        "",
    ]
    failed = [(m, f) for m in methods for f in table["methods"][m]["failed"]]
    lines.append("## Failed runs")
    lines.append("")
    lines += [f"- {m} run {f['run']} (seed {f['seed']}): {f['failure']}" for m, f in failed] or [
        "none"
    ]
    lines += _paired_lines(table["paired"], *PAIRED)
    if "phase_only" in methods:
        lines += _paired_lines(table.get("paired_phase_only", {}), *PAIRED_PHASE_ONLY)
    if UPPER_BOUND in methods:
        lines += ["", f"## Intent against the {UPPER_BOUND} (an upper bound), per layout", ""]
        r = table.get("oracle_ratio") or {}
        if r:
            lines += [
                "| pairs | T ratio of means | mean T ratio | largest T ratio | mean difference "
                "(s) | t (df) | p (t-test) |",
                "|---|---|---|---|---|---|---|",
                f"| {r['n']} | {r['ratio_of_means']:.3f} | {r['mean_ratio']:.3f} | "
                f"{r['max_ratio']:.3f} | {r['mean_difference']:.3f} | {r['t']:.3f} ({r['df']}) "
                f"| {_p(r['p_t'])} |",
                "",
                f"The {UPPER_BOUND} reads the simulated person's committed cube, which no robot "
                "can: its T bounds what prediction could give.",
            ]
        else:
            lines.append(f"not run (needs both intent and {UPPER_BOUND})")
    lines += ["", "## Checks (the paper's claims, and prediction's)", ""]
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
    with atomic_path(paths[0]) as tmp:
        tmp.write_text(format_table(table, wall_time))
    with atomic_path(paths[1]) as tmp:
        tmp.write_text(json.dumps(_jsonable(table), indent=2) + "\n")
    with atomic_path(paths[2]) as tmp, tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "metric", "mean", "std", "n", "paper_mean", "paper_std"])
        for m, row in table["methods"].items():
            for key, _, _ in METRICS:
                s = row["metrics"][key]
                paper = PAPER.get(m, {}).get(key, ("", ""))
                writer.writerow([m, key, s["mean"], s["std"], s["n"], *paper])
    keys = [k for k, _, _ in METRICS]
    with atomic_path(paths[3]) as tmp, tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "run", "seed", "success", *keys, "failure"])
        for m in ordered(summaries):
            for i, s in enumerate(summaries[m]):
                s = s or {}
                writer.writerow(
                    [m, s.get("run", i), s.get("seed"), succeeded(s)]
                    + [metric(s, k) for k in keys]
                    + [s.get("failure", "")]
                )
    return paths
