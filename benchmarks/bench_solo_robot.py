"""Prints the solo_robot task time T on the default scene (the paper: 64.55 s for 16 cubes) and
the real-time factor of the whole run.

Usage: python benchmarks/bench_solo_robot.py [--scenario scenarios/solo_robot.yaml] [--repeats 1]
Figures only; nothing here asserts on time (the machines are shared and noisy). T is simulated
time and the same on every machine; the real-time factor is wall-clock and is not, so it is also
given on the process's CPU time, which other jobs on a busy machine disturb much less.
"""

import argparse
import statistics
import time
from pathlib import Path

from diagrams.collaboration import simulate
from diagrams.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
PAPER_T = 64.55  # s, Table I, solo robot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(REPO / "scenarios/solo_robot.yaml"))
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario, args.set)
    factors = []
    for i in range(args.repeats):
        cpu = time.process_time()
        result = simulate(scenario)
        cpu = time.process_time() - cpu
        log = result.log
        factors.append(result.real_time_factor)
        cubes = scenario.scene.cube_count
        if result.success:
            print(
                f"run {i}: T = {log.T:.2f} s for {log.cubes_in_box} cubes "
                f"({log.T / cubes:.3f} s per pick-and-place; paper {PAPER_T:.2f} s, "
                f"{100 * (log.T / PAPER_T - 1):+.1f} %)"
            )
        else:
            print(f"run {i}: {result.run_summary().failure}")
        print(
            f"run {i}: {result.sim_time:.1f} s simulated in {result.wall_time:.2f} s "
            f"(real-time factor {result.real_time_factor:.2f}; on CPU time, build included, "
            f"{result.sim_time / cpu:.2f})"
        )
    if result.success:
        phases = {}
        for name, start, end, _ in log.phases["robot"]:
            phases.setdefault(name, []).append(end - start)
        print(
            "mean robot phase durations (s): "
            + ", ".join(f"{k} {statistics.mean(v):.2f}" for k, v in phases.items() if k != "idle")
        )
    print(f"median real-time factor: {statistics.median(factors):.2f}")


if __name__ == "__main__":
    main()
