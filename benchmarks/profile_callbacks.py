"""Where a whole-task run's time goes: the exclusive wall time of every Python LeafSystem
callback (events and output calculations; nested callbacks subtracted), per call and per
simulated second, and what is left for Drake's C++ (the plant, the framework).

    python benchmarks/profile_callbacks.py [--method intent] [--duration 12] [--seed 0]

The timing wrapper adds a few microseconds per call: compare runs of this script with each other,
not with ``bench_task.py``.
"""

from __future__ import annotations

import argparse
import collections
import functools
import importlib
import inspect
import pkgutil
import time

from pydrake.systems.framework import LeafSystem

import systems
from diagrams.collaboration import simulate
from diagrams.experiment import run_scenario
from diagrams.scenario import load_scenario

_CALLBACK_PREFIXES = ("_update", "_calc", "_out", "_latch", "_init", "_record", "_publish")


def instrument() -> tuple[collections.Counter, collections.Counter]:
    """Wraps every callback-like method of the LeafSystems in ``systems`` with an exclusive
    timer; returns (seconds, calls) counters keyed ``Class.method``."""
    seconds, calls = collections.Counter(), collections.Counter()
    stack: list[float] = []

    def wrap(cls, name):
        f = cls.__dict__[name]
        key = f"{cls.__name__}.{name}"

        @functools.wraps(f)
        def timed(*args, **kwargs):
            start = time.perf_counter()
            stack.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                nested = stack.pop()
                seconds[key] += elapsed - nested
                calls[key] += 1
                if stack:
                    stack[-1] += elapsed

        setattr(cls, name, timed)

    for info in pkgutil.iter_modules(systems.__path__):
        module = importlib.import_module(f"systems.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ != module.__name__ or not issubclass(cls, LeafSystem):
                continue
            for name, value in list(cls.__dict__.items()):
                if callable(value) and name.startswith(_CALLBACK_PREFIXES):
                    wrap(cls, name)
    return seconds, calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="intent")
    parser.add_argument("--scenario", default="scenarios/default.yaml")
    parser.add_argument("--duration", type=float, default=12.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    seconds, calls = instrument()
    scenario = run_scenario(load_scenario(args.scenario), args.method, args.seed)
    result = simulate(scenario, duration=args.duration)
    sim = result.sim_time
    print(f"{args.method}: {sim:.1f} s simulated in {result.wall_time:.2f} s "
          f"(real-time factor {result.real_time_factor:.2f}, with the timing wrapper)")  # fmt: skip
    print(f"{'callback':48s} {'calls/s':>8s} {'ms/call':>8s} {'ms per sim-s':>13s}")
    for key, total in seconds.most_common():
        if total * 1e3 / sim < 0.05:
            continue
        print(f"{key:48s} {calls[key] / sim:8.0f} {1e3 * total / calls[key]:8.3f} "
              f"{1e3 * total / sim:13.1f}")  # fmt: skip
    python = sum(seconds.values())
    print(f"{'all Python callbacks':48s} {'':8s} {'':8s} {1e3 * python / sim:13.1f}")
    print(f"{'the rest (C++: plant, framework)':48s} {'':8s} {'':8s} "
          f"{1e3 * (result.wall_time - python) / sim:13.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
