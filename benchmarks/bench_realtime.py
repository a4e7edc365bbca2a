"""Prints the real-time factor of the default scene (both agents holding home, 16 cubes at rest).

Usage: python benchmarks/bench_realtime.py [--duration 10] [--repeats 3]
Figures only; nothing here asserts on time (the machines are shared and noisy).
"""

import argparse
import statistics
from pathlib import Path

from diagrams.collaboration import simulate
from diagrams.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(REPO / "scenarios/default.yaml"))
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    factors = []
    for i in range(args.repeats):
        result = simulate(scenario, args.duration)
        factors.append(result.real_time_factor)
        print(
            f"run {i}: {result.sim_time:.1f} s simulated in {result.wall_time:.2f} s "
            f"(real-time factor {result.real_time_factor:.2f})"
        )
    print(
        f"median real-time factor: {statistics.median(factors):.2f} "
        f"(time step {scenario.plant_config.time_step * 1000:.1f} ms, "
        f"{scenario.scene.cube_count} cubes)"
    )


if __name__ == "__main__":
    main()
