"""Chooses the heading likelihood's width and spread on tuning seeds (``python -m diagrams.heading_tuning``).

Procedure: the reaches of ``--layouts`` layouts with seeds ``--seed-offset + i`` (default
70,000-70,047: tuning seeds, far from the evaluation's 10,000-10,999 and the development seeds
0-999), the simulated person's own family only (the held-out families are never looked at),
observed as ``hrc evaluate-intent`` observes them (:mod:`diagrams.intent_evaluation`), motion
alone (no prior, no gaze). The scenario's grid ABC runs once with no heading term; for each
candidate pair the heading likelihood (:meth:`systems.grid_abc.GridAbc.heading_weights`) weighs its
posterior over the cells, as the prior would, and the probability of the true cube is taken at every fraction from
20 % to 80 % of the reach observed. The chosen pair maximises the mean log probability of the
true cube (probabilities floored at 1e-4, so one confident miss cannot decide alone). Prints the
score and the top-1 accuracy at 30 % and 50 % per candidate (with no heading term first) and the
chosen pair as ``estimator`` lines of a scenario.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import itertools
import math
import time

import numpy as np

from diagrams import intent_evaluation as ie
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.posterior import cube_probabilities

WIDTHS = (0.02, 0.03, 0.04, 0.06)  # m
SPREADS = (0.0, 0.1, 0.2, 0.3, 0.5)  # rad
FRACTIONS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
FLOOR = 1e-4
SEED_OFFSET = 70_000
EVALUATION_SEEDS = range(ie.DEFAULT_SEED_OFFSET, ie.DEFAULT_SEED_OFFSET + 1000)


def tune(
    scenario, layouts: int = 48, seed_offset: int = SEED_OFFSET, widths=WIDTHS, spreads=SPREADS
):
    """(candidate -> (mean log p, top-1 at 30 %, top-1 at 50 %), the chosen (width, spread));
    candidate (0, 0) is no heading term."""
    plain = dc.replace(scenario, estimator=dc.replace(scenario.estimator, heading_width=0.0))
    config = ie.EvaluationConfig(
        layouts=layouts, seed_offset=seed_offset, fractions=FRACTIONS, gaze_settings=("none",)
    )
    sim = ie._Simulator(plain)
    est = ie._Estimator(plain, config)
    abc = est.abc
    candidates = [(0.0, 0.0)] + list(itertools.product(widths, spreads))
    logp = {c: [] for c in candidates}
    hits = {c: {f: [] for f in FRACTIONS} for c in candidates}
    for i in range(layouts):
        for record in ie._layout_records(sim, plain, i, config):
            frames = est.frames(record)
            states = est.track(record, frames)
            for f, frame in zip(FRACTIONS, frames, strict=True):
                state = states[frame]
                post = est.tracker.posterior(state)
                for c in candidates:
                    w = post.weights
                    h = (
                        abc.heading_weights(state.window, *c)
                        if c[0] > 0 and state.reaching
                        else None
                    )
                    if h is not None:
                        w = w * h / np.dot(w, h)
                    p = cube_probabilities(
                        w, est.cells, record.cubes, est.radius, est.cells[int(np.argmax(w))]
                    )
                    logp[c].append(math.log(max(p[record.target], FLOOR)))
                    hits[c][f].append(int(np.argmax(p)) == record.target)
    table = {
        c: (float(np.mean(logp[c])), float(np.mean(hits[c][0.3])), float(np.mean(hits[c][0.5])))
        for c in candidates
    }
    best = max(candidates[1:], key=lambda c: table[c][0])
    return table, best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(SCENARIOS_DIR / "default.yaml"))
    parser.add_argument("--layouts", type=int, default=48, help="tuning layouts (default 48)")
    parser.add_argument(
        "--seed-offset", type=int, default=SEED_OFFSET, help="layout i: seed offset + i"
    )
    args = parser.parse_args(argv)
    if args.layouts < 1:
        parser.error(f"--layouts must be at least 1, got {args.layouts}")
    seeds = range(args.seed_offset, args.seed_offset + args.layouts)
    if seeds.start < EVALUATION_SEEDS.stop and EVALUATION_SEEDS.start < seeds.stop:
        parser.error(
            f"tuning seeds {seeds.start}-{seeds.stop - 1} overlap the evaluation's "
            f"{EVALUATION_SEEDS.start}-{EVALUATION_SEEDS.stop - 1}"
        )
    scenario = load_scenario(args.scenario, estimator=True)
    start = time.perf_counter()
    table, (width, spread) = tune(scenario, args.layouts, args.seed_offset)
    print(" width  spread   mean log p   top-1 30 %   top-1 50 %")
    for (w, s), (lp, t30, t50) in table.items():
        label = "  none        " if w == 0 else f"{w:6.2f} {s:7.2f}"
        print(f"{label}   {lp:10.3f}   {100 * t30:9.1f}   {100 * t50:9.1f}")
    print(f"chosen: estimator.heading_width: {width:g}, estimator.heading_spread: {spread:g}")
    print(f"{args.layouts} layouts, {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
