"""Whole-task simulation speed with recording off: the real-time factor of each method on the
default 16-cube scene (target: >= 2, i.e. at least twice faster than real time).

    python benchmarks/bench_task.py [--methods solo_human,solo_robot,turn_taking,intent] [--seed 0]
        [--repeats 1]

With ``--repeats N`` each method runs N times and the median factor is printed too (the machines
are shared: one run's wall time can be 20 % off).
"""

from __future__ import annotations

import argparse
import statistics

from diagrams.collaboration import simulate
from diagrams.experiment import run_scenario
from diagrams.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="solo_human,solo_robot,turn_taking,intent")
    parser.add_argument("--scenario", default="scenarios/default.yaml")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    base = load_scenario(args.scenario)
    medians = {}
    for method in args.methods.split(","):
        scenario = run_scenario(base, method, args.seed)
        factors = []
        for _ in range(args.repeats):
            s = simulate(scenario).summary()
            factors.append(s["real_time_factor"])
            print(f"{method:12s} T = {s['T']} s  simulated {s['sim_time']:.1f} s in "
                  f"{s['wall_time']:.1f} s: real-time factor {s['real_time_factor']:.2f}",
                  flush=True)  # fmt: skip
        medians[method] = statistics.median(factors)
    if args.repeats > 1:
        print("median real-time factor: "
              + ", ".join(f"{m} {f:.2f}" for m, f in medians.items()))  # fmt: skip


if __name__ == "__main__":
    main()
