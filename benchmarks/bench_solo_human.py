"""The simulated person alone: T for 16 cubes against the paper's 57.05 +- 4.49 s.

Runs ``scenarios/solo_human.yaml`` for seeds 0..N-1 (each seed its own layout and choices) and
prints T, the mean phase durations and the real-time factor. The acceptance band is 57 s +- 10 %
(51.3-62.8 s) for the mean.

    python benchmarks/bench_solo_human.py [--runs 4]
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from diagrams.collaboration import simulate
from diagrams.scenario import load_scenario

PAPER_T = 57.05


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--scenario", default="scenarios/solo_human.yaml")
    args = parser.parse_args()
    times, durations, rtf = [], collections.defaultdict(list), []
    for seed in range(args.runs):
        scenario = load_scenario(args.scenario, [f"seed={seed}"])
        summary = simulate(scenario).summary()
        rtf.append(summary["real_time_factor"])
        T = summary["T"]
        times.append(np.nan if T is None else T)
        for name, start, end, _cube in summary["phases"]["human"]:
            durations[name].append(end - start)
        state = "ok" if summary["success"] else summary.get("failure", "failed")
        carried = [c for name, _s, _e, c in summary["phases"]["human"] if name == "transport"]
        state += f", {len(carried)} transports"
        print(f"seed {seed}: T = {T} s, {summary['cubes_in_box']} cubes in the box ({state}), "
              f"real-time factor {summary['real_time_factor']:.2f}")  # fmt: skip
    t = np.array(times)
    print(f"T = {np.nanmean(t):.2f} +- {np.nanstd(t, ddof=1) if len(t) > 1 else 0:.2f} s over "
          f"{len(t)} runs (paper {PAPER_T} s; band {0.9 * PAPER_T:.1f}-{1.1 * PAPER_T:.1f} s), "
          f"{np.nanmean(t) / 16:.2f} s per cube")  # fmt: skip
    for name in ("idle", "reach", "grasp", "transport", "release", "retreat"):
        d = durations.get(name, [])
        if d:
            print(f"  {name:9s} {np.mean(d):.2f} s mean over {len(d)}")
    print(f"real-time factor {np.mean(rtf):.2f} mean")


if __name__ == "__main__":
    main()
