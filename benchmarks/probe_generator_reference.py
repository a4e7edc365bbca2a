"""Probe: how much of the motion-only accuracy gap is the generator's reference shape?

It was written when the estimator's generator followed a straight minimum-jerk ramp (speed peak
at 50 %), unlike the simulated person's hand (earlier peak, a lift); its gamma 0.8 and 6 cm lift
are now the generator's default reference (``human_like``). This probe replaces the surrogate's
per-reach cache by analytic trajectories of a candidate generator reference, evaluated directly
(the arm tracks its reference within a few millimetres, so the reference stands in for the
arm), and runs the intent evaluation's reaches through it:

    s(tau) = MJ(tau^gamma)              time-warped minimum jerk (gamma 1: the shipped ramp;
                                        0.8: the speed peaks at 39 % of the duration)
    x(t)   = start + s (target - start) + lift sin^2(pi s) z

It is a diagnostic, not an estimator: it shows what refreshing the generator's reference (and
then the dataset, the surrogate and its card) would buy. It uses tuning seeds (layout seeds
500 + i by default), never the evaluation's (10,000 + i).

    python benchmarks/probe_generator_reference.py --gamma 0.8 --lift 0.06 --layouts 10 \\
        --set estimator.kernel=gaussian --set estimator.tolerance=0.01 --set estimator.window=10
"""

from __future__ import annotations

import argparse

import numpy as np

from diagrams import intent_evaluation as ie
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.grid_abc import TrajectoryCache


def minimum_jerk_shape(x):
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def reference_cache(start, targets, durations, gamma: float, lift: float) -> np.ndarray:
    """``(90, 3, rows)`` float32 trajectories of the candidate reference from ``start``."""
    t = np.arange(90) / 30.0
    tau = np.clip(t[:, None] / durations[None, :], 0.0, 1.0)
    s = minimum_jerk_shape(tau**gamma)
    x = start[None, :, None] + s[:, None, :] * (targets.T[None] - start[None, :, None])
    x[:, 2, :] += lift * np.sin(np.pi * s) ** 2
    return x.astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gamma", type=float, default=0.8, help="time warp (1: minimum jerk)")
    parser.add_argument("--lift", type=float, default=0.06, help="lift of the path, m")
    parser.add_argument("--layouts", type=int, default=10)
    parser.add_argument("--seed-offset", type=int, default=500, help="tuning seeds")
    parser.add_argument("--surrogate", action="store_true", help="use the shipped surrogate")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    scenario = load_scenario(SCENARIOS_DIR / "default.yaml", args.set)
    config = ie.EvaluationConfig(layouts=args.layouts, seed_offset=args.seed_offset)
    sim, est = ie._Simulator(scenario), ie._Estimator(scenario, config)
    abc = est.abc
    targets = np.tile(abc.cells, (abc.n_durations, 1))
    durations = np.repeat(abc.durations, abc.n_cells)
    if not args.surrogate:
        abc.make_cache = lambda start, out=None: TrajectoryCache(
            np.asarray(start),
            reference_cache(np.asarray(start), targets, durations, args.gamma, args.lift),
        )
    hits = {m: [] for m in ie.METHODS}
    for i in range(args.layouts):
        for record in ie._layout_records(sim, scenario, i, config):
            for m, p in est.run(record).items():
                hits[m].append(np.argmax(p, axis=1) == record.target)
    fr = np.asarray(config.fractions)
    band = (fr >= 0.3 - 1e-9) & (fr <= 0.8 + 1e-9)
    source = "shipped surrogate" if args.surrogate else f"gamma {args.gamma}, lift {args.lift} m"
    print(f"{source}; {args.set}; {len(hits['abc_objects'])} reaches")
    print(f"{'top-1 %':<14}" + "".join(f"{100 * f:>6.0f}" for f in fr) + "   30-80 %")
    for m in ("abc_objects", "abc_uniform", "velocity_ray", "nearest_hand"):
        a = np.asarray(hits[m], dtype=float)
        row = "".join(f"{100 * v:>6.1f}" for v in a.mean(axis=0))
        print(f"{m:<14}{row}   {100 * a[:, band].mean():.1f}")


if __name__ == "__main__":
    main()
