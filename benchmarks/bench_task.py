"""Whole-task simulation speed with recording off: the real-time factor of each method on the
default 16-cube scene (target: >= 2, i.e. at least twice faster than real time).

    python benchmarks/bench_task.py [--methods solo_human,solo_robot,turn_taking,intent] [--seed 0]
"""

from __future__ import annotations

import argparse

from diagrams.collaboration import simulate
from diagrams.experiment import run_scenario
from diagrams.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="solo_human,solo_robot,turn_taking,intent")
    parser.add_argument("--scenario", default="scenarios/default.yaml")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    base = load_scenario(args.scenario)
    for method in args.methods.split(","):
        scenario = run_scenario(base, method, args.seed)
        s = simulate(scenario).summary()
        print(f"{method:12s} T = {s['T']} s  simulated {s['sim_time']:.1f} s in "
              f"{s['wall_time']:.1f} s: real-time factor {s['real_time_factor']:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
