"""``hrc evaluate-intent --family``: the evaluation on one or every reach family, its files.

For each family (:mod:`diagrams.reach_families`) the evaluation of
:mod:`diagrams.intent_evaluation` runs on the same seeded layouts; the person's own family
writes ``accuracy.csv``, ``accuracy.png`` and ``reliability.png``, another family the same
names with ``_<family>`` before the suffix. With several families, ``families.csv`` holds every
family's method rows side by side (a ``family`` column first).
"""

from __future__ import annotations

import csv
import dataclasses as dc
import pathlib

import numpy as np

from diagrams import intent_evaluation as ie
from diagrams.calibration import plot_reliability, top_cube
from diagrams.outputs import atomic_path
from diagrams.reach_families import FAMILIES

# The methods that read motion alone (no gaze), shown in the reliability diagram and table.
MOTION_ALONE = (
    "abc_objects",
    "abc_uniform",
    "abc_proximity",
    "npe",
    "velocity_ray",
    "nearest_hand",
)
RELIABILITY_RANGE = (0.2, 0.8)  # fractions pooled in the reliability diagram


def families_of(name: str) -> tuple[str, ...]:
    """``name`` as a tuple of families (``all``: every one)."""
    if name == "all":
        return FAMILIES
    if name not in FAMILIES:
        raise ValueError(f"--family must be one of {', '.join(FAMILIES)} or all, got {name!r}")
    return (name,)


def suffix(family: str) -> str:
    return "" if family == "person" else f"_{family}"


def reliability_curves(result: ie.EvaluationResult, methods=MOTION_ALONE) -> dict:
    """Method -> (top probability, hit), pooled over :data:`RELIABILITY_RANGE`."""
    fr = np.asarray(result.config.fractions)
    lo, hi = RELIABILITY_RANGE
    band = (fr >= lo - 1e-9) & (fr <= hi + 1e-9)
    out = {}
    for m in methods:
        if result.probs is not None and m in result.probs:
            conf, hit = top_cube(result.probs[m][:, band], result.targets)
            out[m] = (conf, hit)
    return out


def write_family(result: ie.EvaluationResult, out) -> list[pathlib.Path]:
    """The family's CSV, accuracy plot and reliability diagram; returns their paths."""
    out = pathlib.Path(out)
    fam = result.config.family
    paths = [out / f"accuracy{suffix(fam)}.csv", out / f"accuracy{suffix(fam)}.png"]
    paths.append(out / f"reliability{suffix(fam)}.png")
    ie.write_csv(result.rows, paths[0])
    ie.plot(result, paths[1])
    lo, hi = RELIABILITY_RANGE
    title = f"{fam} family: top cube, {lo:.0%}-{hi:.0%} of the reach observed"
    plot_reliability(reliability_curves(result), title, paths[2])
    return paths


def write_families(results: list[ie.EvaluationResult], path) -> None:
    """Every family's method rows in one CSV (``family`` first)."""
    path = pathlib.Path(path)
    fields = ("family", *ie.CSV_FIELDS)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in results:
            for row in r.rows:
                cells = {k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()}
                w.writerow({"family": r.config.family, **cells})


def format_motion_table(result: ie.EvaluationResult, fractions=(0.2, 0.3, 0.5, 0.8)) -> str:
    """Motion-alone top-1 (95 % interval) and top-cube ECE at ``fractions``."""
    fr = [f for f in fractions if any(abs(f - g) < 1e-9 for g in result.config.fractions)]
    head = f"{result.config.family:<14}" + "".join(f"{f:>22.0%}" for f in fr)
    lines = [head + "   (top-1 % [95 % CI] / ECE)"]
    for m in MOTION_ALONE:
        if m not in result.top1:
            continue
        cells = []
        for f in fr:
            row = next(r for r in result.rows if r["method"] == m and r["fraction"] == f"{f:.2f}")
            cells.append(
                f"{100 * row['top1']:5.1f} [{100 * row['top1_lo']:4.1f},"
                f"{100 * row['top1_hi']:5.1f}]/{row['ece']:.2f}"
            )
        lines.append(f"{m:<14}" + "".join(f"{c:>22}" for c in cells))
    return "\n".join(lines)


def _settings(family: str) -> dict:
    """A held-out family is scored on motion: its gaze settings cut to ``none`` (the gaze
    behaviour is the person's own, so only the person's family is scored with gaze)."""
    return {} if family == "person" else {"gaze_settings": ("none",)}


def evaluate_families(scenario, config: ie.EvaluationConfig, families, progress_for, workers):
    """One evaluation per family (``progress_for(family)`` gives its progress callback)."""
    return [
        ie.evaluate_intent(
            scenario, dc.replace(config, family=f, **_settings(f)), progress_for(f), workers
        )
        for f in families
    ]
