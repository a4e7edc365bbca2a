"""Prints the time per inverse-kinematics call of the person's hand and of the UR5e's tool-down
TCP (the calls behind layouts, reachability checks and the scripted motions).

Usage: python benchmarks/bench_ik.py [--calls 100] [--repeats 3]
Figures only; nothing here asserts on time (the machines are shared and noisy).
"""

import argparse
import statistics
import time

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from models import human_model, ur5e_model


def _per_call_ms(fn, targets, repeats: int) -> tuple[float, int]:
    """Median over ``repeats`` of the mean ms per call of ``fn`` on ``targets``, and how many
    of the last repeat's calls succeeded."""
    times, ok = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        results = [fn(t) for t in targets]
        times.append((time.perf_counter() - start) / len(targets) * 1000)
        ok = sum(bool(r[0]) for r in results)
    return statistics.median(times), ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(1)

    X_human = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.2, -0.1, 0.0])
    human_targets = [
        X_human.multiply([rng.uniform(0.25, 0.5), rng.uniform(0.0, 0.4), rng.uniform(0.93, 1.05)])
        for _ in range(args.calls)
    ]
    human_model.human_hand_ik(human_targets[0], X_human)  # builds the cached plant
    ms, ok = _per_call_ms(
        lambda p: human_model.human_hand_ik(p, X_human), human_targets, args.repeats
    )
    print(f"person's hand IK: {ms:.2f} ms per call ({ok} of {args.calls} reached)")

    X_robot = ur5e_model.default_X_W_base()
    lo, hi = np.array([-0.40, -0.15, 0.0225]), np.array([0.05, 0.50, 0.10])
    robot_targets = rng.uniform(lo, hi, size=(args.calls, 3))
    ur5e_model.ur5e_tool_down_ik(robot_targets[0], X_robot)  # builds the cached plant
    ms, ok = _per_call_ms(
        lambda p: ur5e_model.ur5e_tool_down_ik(p, X_robot), robot_targets, args.repeats
    )
    print(f"UR5e tool-down IK: {ms:.2f} ms per call ({ok} of {args.calls} reached)")


if __name__ == "__main__":
    main()
