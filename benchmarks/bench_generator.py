"""Prints the generator's cost: median ms per 90-point reach, and 10,000 reaches on 2 workers.

Usage: python benchmarks/bench_generator.py [--reaches 200] [--n 10000] [--workers 2]
Figures only; nothing here asserts on time (the machines are shared and noisy). Targets:
<= 15 ms per reach (the paper: 150 ms; the authors' pybullet code: 181 ms here) and
10,000 reaches in <= 5 minutes on 2 workers.
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from diagrams.dataset import generate_dataset
from diagrams.layout import reach_grid
from diagrams.reach_generation import make_reach_generation_diagram, simulate_reach
from diagrams.scenario import load_scenario
from models import human_model
from systems.human_arm_generator import HumanArmCore

REPO = Path(__file__).resolve().parents[1]


def _median_ms(fn, items) -> float:
    times = []
    for item in items:
        t = time.perf_counter()
        fn(item)
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(REPO / "scenarios/default.yaml"))
    parser.add_argument("--reaches", type=int, default=200, help="reaches timed one by one")
    parser.add_argument(
        "--n", type=int, default=10_000, help="reaches of the parallel run (0: skip)"
    )
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    grid = reach_grid(scenario)
    core = HumanArmCore(scenario.human.height)
    rng = np.random.default_rng(0)
    targets = grid.cells_base[rng.choice(len(grid), args.reaches)]
    home = np.asarray(human_model.HOME_POSTURE)
    start = core.hand_position(home) + np.array([0.02, -0.02, 0.01])
    core.reach(targets[0])  # warm up

    steps = 89 * core.params.substeps
    ms = _median_ms(lambda t: core.reach(t, q0=home), targets)
    print(
        f"plain core, one 90-point reach ({steps} steps at {1 / core.params.time_step:.0f} Hz): "
        f"median {ms:.2f} ms ({1000 * ms / steps:.1f} us per step)"
    )
    ms_ik = _median_ms(lambda t: core.reach(t, start=start), targets[:50])
    print(f"plain core from a hand start (Drake IK for the start posture): median {ms_ik:.2f} ms")
    diagram, _gen, logger = make_reach_generation_diagram(grid.cells_base[0])
    ms_diagram = _median_ms(lambda _i: simulate_reach(diagram, logger), range(20))
    print(f"reach Diagram (LeafSystem in a Simulator): median {ms_diagram:.2f} ms")

    print(f"grid: {len(grid)} cells of {grid.spacing * 100:.0f} cm")
    if args.n < 1:
        return
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        summary = generate_dataset(scenario, args.n, Path(tmp) / "r.npz", workers=args.workers)
        wall = time.perf_counter() - t
    print(
        f"{args.n} reaches on {args.workers} workers (IK start + reach + save): {wall:.1f} s "
        f"({wall / 60:.2f} min); valid {100 * summary.valid_fraction:.2f} % "
        f"({summary.excluded} excluded)"
    )


if __name__ == "__main__":
    main()
