"""Chooses the gaze prior's weight in the mixture on tuning seeds (``python -m diagrams.gaze_tuning``).

Procedure: the reaches of ``--layouts`` layouts with seeds ``--seed-offset + i`` (default 0-9:
tuning seeds, never the evaluation's 10,000+), observed as ``hrc evaluate-intent`` observes them
(:mod:`diagrams.intent_evaluation`) with the realistic eye tracker and with head pose only. For
each candidate gaze weight ``w`` the mixture's weights are ``[(1 - w) r_p, w, (1 - w) r_o]``
(``r_p : r_o`` the scenario's proximity-to-objects ratio, kept), and the fused posterior's
probability of the true cube is computed at every fraction from 10 % to 80 % of the reach
observed. The chosen weight maximises the mean log probability of the true cube (a proper
score: it rewards confidence only where it is right), pooled over both gaze settings, with
probabilities floored at 1e-4 so one confident miss cannot decide alone. Prints the score per
candidate and the chosen weights as the ``estimator.prior_weights`` line of a scenario.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import math
import time

import numpy as np

from diagrams import intent_evaluation as ie
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.posterior import cube_probabilities
from systems.priors import PriorWeights

CANDIDATES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98)
SETTINGS = ("eye", "head")
FRACTIONS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
FLOOR = 1e-4


def _mix(parts: dict, weights: dict) -> np.ndarray:
    """The mixture's log density from its components' (a None part drops out)."""
    used = [(weights[k], lw) for k, lw in parts.items() if lw is not None and weights[k] > 0]
    total = sum(w for w, _ in used)
    stack = np.stack([math.log(w / total) + lw for w, lw in used])
    top = stack.max(axis=0)
    return top + np.log(np.exp(stack - top).sum(axis=0))


def tune(scenario, layouts: int = 10, seed_offset: int = 0, candidates=CANDIDATES):
    """(candidate -> mean log p of the true cube per setting, the chosen weights)."""
    config = ie.EvaluationConfig(
        layouts=layouts, seed_offset=seed_offset, fractions=FRACTIONS, gaze_settings=SETTINGS
    )
    sim = ie._Simulator(scenario)
    est = ie._Estimator(scenario, config)
    base = scenario.estimator.prior_weights
    ratio = base[0] / (base[0] + base[2])
    scores = {w: {s: [] for s in SETTINGS} for w in candidates}
    for i in range(layouts):
        for record in ie._layout_records(sim, scenario, i, config):
            frames = est.frames(record)
            states = est.track(record, frames)
            for setting in SETTINGS:
                for frame in frames:
                    priors = est.priors(record, frame, record.gazes[setting], setting)
                    parts = {k: priors[k] for k in ("proximity", "gaze", "objects")}
                    for w in candidates:
                        weights = {
                            "proximity": (1 - w) * ratio,
                            "gaze": w,
                            "objects": (1 - w) * (1 - ratio),
                        }
                        post = est.tracker.posterior(states[frame], _mix(parts, weights))
                        p = cube_probabilities(
                            post.weights, est.cells, record.cubes, est.radius, post.map_target
                        )
                        scores[w][setting].append(math.log(max(p[record.target], FLOOR)))
    table = {w: {s: float(np.mean(v)) for s, v in by.items()} for w, by in scores.items()}
    best = max(candidates, key=lambda w: np.mean(list(table[w].values())))
    chosen = PriorWeights((1 - best) * ratio, best, (1 - best) * (1 - ratio))
    return table, chosen


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(SCENARIOS_DIR / "default.yaml"))
    parser.add_argument("--layouts", type=int, default=10, help="tuning layouts (default 10)")
    parser.add_argument("--seed-offset", type=int, default=0, help="layout i: seed offset + i")
    args = parser.parse_args(argv)
    if args.seed_offset + args.layouts > ie.DEFAULT_SEED_OFFSET:
        parser.error("tuning seeds must stay below the evaluation's seed offset")
    scenario = load_scenario(args.scenario, estimator=True)
    start = time.perf_counter()
    table, chosen = tune(scenario, args.layouts, args.seed_offset)
    print("gaze weight   " + "".join(f"{s:>10}" for s in SETTINGS) + "      mean  (mean log p)")
    for w, by in table.items():
        mean = np.mean(list(by.values()))
        print(f"{w:>11.2f}   " + "".join(f"{by[s]:>10.3f}" for s in SETTINGS) + f"{mean:>10.3f}")
    w = dc.astuple(chosen)
    print(f"chosen gaze weight {chosen.gaze:.2f}: estimator.prior_weights: "
          f"[{w[0]:.3g}, {w[1]:.3g}, {w[2]:.3g}]")  # fmt: skip
    print(f"{args.layouts} layouts, {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
