"""Choosing the likelihood's tolerances on the generator's own held-out reaches (rerunnable).

``python -m diagrams.calibrate_likelihood --data data/reaches.npz`` takes reaches of the
dataset's **test split** (the 20 % the surrogate never trained on, :func:`split` with the card's
seed), adds the scenario's mocap noise (seeded by ``--seed``, a tuning seed below 1000), puts
them in the world as the scenario's person stands, and runs the scenario's grid ABC on each
from its true onset, at the observed fractions :data:`FRACTIONS` of the reach's duration. For
each candidate pair (``tolerance``, ``velocity_tolerance``) it scores the posterior's mass
within ``estimator.object_radius`` of the true target: the mean log of that mass (a proper
score: highest when the stated probabilities match the frequencies), and its calibration: the
mass the posterior puts within the radius of its MAP cell (the probability it states that the
target lies there) against the frequency with which the target does, per bin of stated mass. The pair with the best mean log score is printed as the choice. Nothing here
reads the intent evaluation's families, layouts or seeds.
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
import time

import numpy as np

from diagrams.adapters import grid_abc_for
from diagrams.scenario import load_scenario
from diagrams.train_surrogate import load_dataset, split
from systems.grid_abc import GridAbc

FRACTIONS = (0.3, 0.5)
TOLERANCES = (0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06)  # m
VELOCITY_TOLERANCES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.4)  # m/s (0: positions only)
MASS_FLOOR = 1e-6  # the log score's floor on the mass near the truth


def held_out_reaches(data: dict, n: int, seed: int, split_seed: int = 0):
    """``n`` test-split reaches (indices into ``data``), drawn with ``seed``."""
    _train, test = split(len(data["trajectories"]), split_seed)
    rng = np.random.default_rng([seed, 7])
    return np.sort(rng.choice(test, size=min(n, len(test)), replace=False))


def score(abcs: dict, data: dict, idx, noise: float, seed: int, radius: float, fractions=FRACTIONS):
    """Per candidate key of ``abcs`` and fraction: (log mass near the truth, mass near the MAP
    cell, target near the MAP cell), each an array over the reaches."""
    rng = np.random.default_rng([seed, 11])
    first = next(iter(abcs.values()))
    out = {(key, f): ([], [], []) for key in abcs for f in fractions}
    cells = first.cells
    for i in idx:
        traj_W = first.grid.to_world(data["trajectories"][i])
        target_W = first.grid.to_world(data["targets"][i][None])[0]
        seen = traj_W + rng.normal(0.0, noise, traj_W.shape)
        near = np.linalg.norm(cells[:, :2] - target_W[:2], axis=1) <= radius
        cache = first.make_cache(traj_W[0])  # the cache does not depend on the tolerances
        stops = {f: max(1, round(f * float(data["duration"][i]) * first.rate)) for f in fractions}
        for key, abc in abcs.items():
            window, sums = abc.new_window()
            for k in range(max(stops.values()) + 1):
                window, sums = abc.step(cache, window, sums, seen[k])
                for f, stop in stops.items():
                    if k == stop:
                        post = abc.posterior(sums, window)
                        mass = float(post.weights[near].sum())
                        m = post.map_index
                        around = np.linalg.norm(cells[:, :2] - cells[m, :2], axis=1) <= radius
                        logs, stated, hit = out[(key, f)]
                        logs.append(np.log(max(mass, MASS_FLOOR)))
                        stated.append(float(post.weights[around].sum()))
                        hit.append(bool(np.linalg.norm(cells[m, :2] - target_W[:2]) <= radius))
    return {k: tuple(np.asarray(v) for v in vals) for k, vals in out.items()}


def calibration_table(stated, hit, bins=(0.0, 0.2, 0.4, 0.6, 0.8, 1.0001)) -> list[str]:
    rows = []
    for lo, hi in itertools.pairwise(bins):
        sel = (stated >= lo) & (stated < hi)
        if sel.any():
            rows.append(
                f"  stated {lo:.1f}-{min(hi, 1):.1f}: {sel.sum():4d} reaches, mean stated "
                f"{stated[sel].mean():.2f}, target within the radius {hit[sel].mean():.2f}"
            )
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/reaches.npz")
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--n", type=int, default=200, help="held-out reaches")
    parser.add_argument("--seed", type=int, default=1, help="tuning seed (< 1000)")
    args = parser.parse_args(argv)
    if not 0 <= args.seed < 1000:
        parser.error("--seed must be a tuning seed in [0, 1000)")
    if not pathlib.Path(args.data).is_file():
        parser.error(f"--data {args.data}: no such dataset (make one with hrc dataset)")
    t0 = time.perf_counter()
    scenario = load_scenario(args.scenario)
    est = scenario.estimator
    data = load_dataset(args.data)
    idx = held_out_reaches(data, args.n, args.seed)
    base: GridAbc = grid_abc_for(scenario)
    abcs = {}
    for tol, vtol in itertools.product(TOLERANCES, VELOCITY_TOLERANCES):
        abcs[(tol, vtol)] = GridAbc(
            base.surrogate,
            base.grid,
            durations=base.durations,
            tolerance=tol,
            velocity_tolerance=vtol,
            rate=base.rate,
            nuisance_draws=base.n_durations,
            nuisance_seed=base.nuisance_seed,
            window=est.window,
            kernel=est.kernel,
            fallback_quantile=est.fallback_quantile,
            heading_width=est.heading_width,
            heading_spread=est.heading_spread,
        )
    noise = float(scenario.perception.mocap_noise)
    results = score(abcs, data, idx, noise, args.seed, float(est.object_radius))
    print(
        f"{len(idx)} held-out generator reaches (test split of {args.data}), mocap noise "
        f"{noise * 1000:.1f} mm, seed {args.seed}; mass within {est.object_radius * 100:.0f} cm "
        f"of the true target at {', '.join(f'{f:.0%}' for f in FRACTIONS)} of the duration"
    )
    print("tolerance_cm velocity_tolerance_m_s " + " ".join(
        f"log_score@{f:.0%} map_hit@{f:.0%}" for f in FRACTIONS
    ) + " mean_log_score")  # fmt: skip
    best, best_key = -np.inf, None
    for key in abcs:
        parts, total = [], 0.0
        for f in FRACTIONS:
            logs, _stated, hit = results[(key, f)]
            parts.append(f"{logs.mean():8.3f} {hit.mean():6.3f}")
            total += logs.mean() / len(FRACTIONS)
        print(f"{key[0] * 100:6.2f} {key[1]:5.2f} " + " ".join(parts) + f" {total:8.3f}")
        if total > best:
            best, best_key = total, key
    print(
        f"choice: tolerance {best_key[0]} m, velocity_tolerance {best_key[1]} m/s "
        f"(mean log score {best:.3f})"
    )
    for f in FRACTIONS:
        _logs, stated, hit = results[(best_key, f)]
        print(f"calibration at {f:.0%} (mass near the MAP cell vs the target there):")
        print("\n".join(calibration_table(stated, hit)))
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
