"""Timings of the inference: first inference, later updates, Algorithm 1, physics vs surrogate.

Run: ``.venv/bin/python benchmarks/bench_inference.py`` (prints; asserts nothing on time).

* **The loop's conditions** first (:func:`loop_conditions`): the first inference
  (``make_cache``: one surrogate trajectory per row, the Fitts durations from the start) on the
  paper's 9,100 cells (one nuisance draw each) and on the default grid (its cells x the nuisance
  draws), and a later update (``step`` plus ``posterior``: the scenario's Gaussian kernel over
  positions and velocities), timed as the loop runs them: reaches one after another, each a
  first inference followed by 60 updates (the numba kernels run between first inferences, as
  in :class:`systems.reach_tracker.ReachTracker`). Each condition runs in a fresh process (the
  OpenMP wait policy is read when torch starts): torch on 1 thread, 2 threads, 2 threads with
  ``OMP_WAIT_POLICY=PASSIVE``; each idle and with a busy process spinning on another core.
  Medians (and 90th percentiles) over the reaches.
* ``start_reach`` and ``observe`` (a uniform kernel of 6 cm over 30 points, no fallback) at
  9,100 rows, at the default grid and at 100,000 rows (a 250 x 400 grid at 2 mm, one draw);
  medians of 30, torch on 2 threads. The benchmark grids reach beyond the trained region
  (timing only: ``require_coverage=False``).
* ``abc_reject`` (Algorithm 1) on 9,100 surrogate simulations, one batch.
* The physics generator (``HumanArmCore.reach``, IK start excluded): a few hundred reaches,
  scaled to 9,100, and the ratio to the surrogate.
* The NPE (:mod:`systems.npe_posterior`, when trained): its first answer and a later frame's,
  beside the ABC's, and its training cost from its card.

On a shared 2-core machine, torch's two OpenMP threads spin at their barriers: when another
process holds a core, the 2-thread first inference jumps from about 2 ms to about 40 ms; one
thread (the scenario's ``estimator.threads``) is immune. "Idle" means no process of this
benchmark's own beside it: the load average is printed with each condition.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
import torch

from diagrams.adapters import grid_abc_for
from diagrams.layout import rectangular_grid
from diagrams.scenario import load_scenario
from models import NPE_DIR
from systems.abc_algorithm1 import GridPrior, PhysicsGenerator, SurrogateGenerator, abc_reject
from systems.grid_abc import GridAbc
from systems.npe_posterior import features, load_npe
from systems.reach_surrogate import load_surrogate


def median_ms(fn, repeats: int = 30, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def numpy_observe(traj, sums, k, p, k_old, p_old, threshold, n_dur, n_cells):
    """The same update in plain numpy (no numba): sums, accepted set, normalised weights."""
    d = traj[k] - p[:, None]
    e = traj[k_old] - p_old[:, None]
    sums = sums + np.einsum("ar,ar->r", d, d) - np.einsum("ar,ar->r", e, e)
    accepted = sums <= threshold
    w = accepted.reshape(n_dur, n_cells).sum(axis=0).astype(float)
    return sums, w / w.sum()


def time_numpy_observe(abc: GridAbc, start, observed, repeats: int) -> float:
    cache = abc.make_cache(start)
    sums = np.zeros(abc.n_rows)
    threshold = abc.tolerance**2 * abc.window
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        sums, _w = numpy_observe(
            cache.traj, sums, k + 10, observed[k + 10], k, observed[k], threshold,
            abc.n_durations, abc.n_cells,
        )  # fmt: skip
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def time_grid(abc: GridAbc, start, observed, repeats: int) -> tuple[float, float]:
    """(start_reach ms, observe ms): medians of ``repeats``."""
    start_ms = median_ms(lambda: abc.start_reach(start), repeats)
    abc.start_reach(start)
    times = []
    for point in observed[:repeats]:
        t0 = time.perf_counter()
        post = abc.observe(point)
        times.append(time.perf_counter() - t0)
        assert not post.fallback and post.weights is not None
    return start_ms, 1e3 * float(np.median(times))


def time_npe(observed, start, repeats: int) -> None:
    """The NPE's first answer (features and the flow at 16 cubes, 10 frames after the onset)
    and a later frame's answer (the same work 20 frames on: it has no running sums; timing
    only: the points need not be in the base frame); prints nothing without trained weights (``hrc train-npe``)."""
    if not (NPE_DIR / "card.json").exists():
        print("npe: no trained weights in models/npe (hrc train-npe): not timed")
        return
    npe = load_npe()
    cubes = start + np.random.default_rng(2).uniform(-0.3, 0.3, (16, 3)) * [1, 1, 0]
    times = np.arange(len(observed)) / 30.0

    def answer(frame):
        f = features(times[: frame + 1], observed[: frame + 1], 0.0, start, times[frame])
        return npe.cube_probabilities(f, cubes)

    first = median_ms(lambda: answer(10), repeats)
    later = median_ms(lambda: answer(30), repeats)
    print(
        f"npe ({npe.card['model']['transforms']} MAF transforms, 16 cubes, torch on 1 thread "
        f"for the flow): first answer {first:.2f} ms, a later frame {later:.2f} ms"
    )
    t = npe.card["training"]
    print(
        f"npe training: {t['reaches']} reaches x {t['prefixes']} prefixes, "
        f"{t['epochs_trained']:.0f} epochs, simulate {t['simulate_s']:.0f} s + train "
        f"{t['train_s']:.0f} s"
    )


# The timing cases' kernel: wide enough that a noisy reach has rows within it (no fallback).
UNIFORM = {"kernel": "uniform", "tolerance": 0.06, "window": 30, "velocity_tolerance": 0.0}


def loop_figures(threads: int, reaches: int) -> None:
    """One condition (in this process): the loop's first inferences and updates; prints a line."""
    torch.set_num_threads(threads)
    scenario = load_scenario(None)
    surrogate = load_surrogate()
    default = grid_abc_for(scenario)
    paper = GridAbc(
        surrogate,
        rectangular_grid(scenario),
        nuisance_draws=1,
        tolerance=default.tolerance,
        velocity_tolerance=default.velocity_tolerance,
        window=default.window,
        require_coverage=False,
        threads=None,
    )
    rng = np.random.default_rng(0)
    card = surrogate.card
    line = []
    for name, abc in (("9,100 cells", paper), (f"default {abc_rows(default)}", default)):
        first, update = [], []
        for r in range(reaches + 2):
            start_B = card.start_centre + rng.uniform(-0.5, 0.5, 3) * card.start_half_widths
            start = abc.grid.to_world(start_B[None])[0]
            t0 = time.perf_counter()
            cache = abc.make_cache(start)
            t1 = time.perf_counter()
            row = int(rng.integers(abc.n_rows))
            seen = cache.traj[:, :, row].astype(float) + rng.normal(0, 0.002, (90, 3))
            window, sums = abc.new_window()
            for k in range(60):
                t2 = time.perf_counter()
                window, sums = abc.step(cache, window, sums, seen[k])
                abc.posterior(sums, window)
                t3 = time.perf_counter()
                if r >= 2:
                    update.append(t3 - t2)
            if r >= 2:  # the first two reaches warm up
                first.append(t1 - t0)
        f, u = 1e3 * np.asarray(first), 1e3 * np.asarray(update)
        line.append(
            f"{name}: first inference {np.median(f):.2f} ms (p90 {np.quantile(f, 0.9):.2f}), "
            f"update {1e3 * np.median(u):.1f} us (p90 {1e3 * np.quantile(u, 0.9):.1f})"
        )
    print("; ".join(line), flush=True)


def abc_rows(abc: GridAbc) -> str:
    return f"({abc.n_cells} cells x {abc.n_durations} draws = {abc.n_rows} rows)"


def loop_conditions(reaches: int) -> None:
    """Every condition in its own process: threads 1, 2, 2 passive; idle and loaded."""
    conditions = [("1 thread", 1, {}), ("2 threads", 2, {}),
                  ("2 threads, OMP_WAIT_POLICY=PASSIVE", 2, {"OMP_WAIT_POLICY": "PASSIVE"})]  # fmt: skip
    print(f"the loop's conditions ({reaches} reaches each, 60 updates per reach):")
    for loaded in (False, True):
        busy = None
        if loaded:  # a busy process on another core, for the whole condition
            busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            for name, threads, env in conditions:
                full = {**os.environ, **env}
                full.pop("OMP_WAIT_POLICY", None) if not env else None
                print(
                    f"  {'loaded' if loaded else 'idle'}, {name}, load average "
                    f"{os.getloadavg()[0]:.2f}: ",
                    end="",
                    flush=True,
                )
                subprocess.run(
                    [sys.executable, __file__, "--one-condition", str(threads),
                     "--reaches", str(reaches)],
                    env=full, check=True,
                )  # fmt: skip
        finally:
            if busy is not None:
                busy.kill()
                busy.wait()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--physics", type=int, default=200, help="physics reaches to time")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--reaches", type=int, default=20, help="reaches per loop condition")
    parser.add_argument("--one-condition", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--loop-only", action="store_true", help="only the loop's conditions")
    args = parser.parse_args(argv)
    if args.one_condition:
        loop_figures(args.one_condition, args.reaches)
        return
    loop_conditions(args.reaches)
    if args.loop_only:
        return
    torch.set_num_threads(2)
    scenario = load_scenario(None)
    surrogate = load_surrogate()
    default = GridAbc(surrogate, threads=None, **UNIFORM)
    start = default.grid.to_world(surrogate.card.start_centre[None])[0]
    # an observation: the surrogate's own reach to a cell, 30 frames from the onset
    observed = default.make_cache(start).traj[:, :, default.n_cells + len(default.cells) // 2]
    observed = observed.astype(float) + np.random.default_rng(0).normal(0, 0.003, (90, 3))
    print(
        f"torch threads {torch.get_num_threads()}, cpus {os.cpu_count()}, torch {torch.__version__}, "
        f"OMP_WAIT_POLICY {os.environ.get('OMP_WAIT_POLICY', '(default)')}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(f"surrogate card: test mean {surrogate.card.data['mean_error_cm']:.3f} cm")
    cases = [
        ("9,100 rows (65 x 140 cells, 1 draw)", rectangular_grid(scenario), 1),
        (
            f"default grid ({default.n_cells} cells x {default.n_durations} draws)",
            default.grid,
            default.n_durations,
        ),
        (
            "100,000 rows (250 x 400 cells at 2 mm, 1 draw)",
            rectangular_grid(scenario, (250, 400), 0.002),
            1,
        ),
    ]
    results = {}
    for name, grid, draws in cases:
        abc = GridAbc(
            surrogate, grid, nuisance_draws=draws, require_coverage=False, threads=None, **UNIFORM
        )
        s_ms, o_ms = time_grid(abc, start, observed, args.repeats)
        np_ms = time_numpy_observe(abc, start, observed, args.repeats)
        results[name] = (abc.n_rows, s_ms, o_ms)
        print(
            f"{name}: {abc.n_rows} rows: start_reach {s_ms:.2f} ms, observe {o_ms * 1e3:.1f} us "
            f"(the same update in plain numpy: {np_ms * 1e3:.1f} us)"
        )

    torch.set_num_threads(1)
    one = GridAbc(
        surrogate, cases[0][1], nuisance_draws=1, require_coverage=False, threads=None, **UNIFORM
    )
    one_ms = median_ms(lambda: one.start_reach(start), args.repeats)
    torch.set_num_threads(2)
    print(f"9,100 rows, torch on 1 thread: start_reach {one_ms:.2f} ms")
    est = scenario.estimator  # the scenarios' kernel, tolerance and window
    gaussian = GridAbc(
        surrogate,
        cases[0][1],
        nuisance_draws=1,
        kernel=est.kernel,
        tolerance=est.tolerance,
        velocity_tolerance=est.velocity_tolerance,
        window=est.window,
        require_coverage=False,
        threads=None,
    )
    # an observation from this grid's own cache, so a 1 cm tolerance accepts rows
    own = gaussian.make_cache(start).traj[:, :, gaussian.n_cells // 2].astype(float)
    own = own + np.random.default_rng(0).normal(0, 0.001, (90, 3))
    _s, g_ms = time_grid(gaussian, start, own, args.repeats)
    print(
        f"9,100 rows, the scenarios' kernel ({est.kernel}, {est.tolerance * 100:.1f} cm, "
        f"window {est.window}): observe {g_ms * 1e3:.1f} us"
    )

    # Algorithm 1 on 9,100 surrogate simulations (one batch), prior uniform over the grid
    prior = GridPrior(default.grid, duration_range=surrogate.card.duration_range)
    generator = SurrogateGenerator(surrogate, start, default.grid.X_W_base)
    rng = np.random.default_rng(0)
    seen = observed[:20]

    def reject():
        return abc_reject(
            seen, prior, generator, 0.02, n=9100, budget=9100, batch=9100, window=30, rng=rng
        )

    reject_ms = median_ms(reject, args.repeats)
    result = reject()
    print(
        f"abc_reject, 9,100 surrogate simulations: {reject_ms:.2f} ms "
        f"({result.accepted} accepted within 2 cm)"
    )
    surrogate_ms = median_ms(lambda: generator(prior.sample(rng, 9100)), args.repeats)

    # the physics generator, a few hundred reaches from the same start, scaled to 9,100
    physics = PhysicsGenerator(start, default.grid.X_W_base, surrogate.card.height)
    rows = prior.sample(np.random.default_rng(1), args.physics)
    t0 = time.perf_counter()
    physics(rows)
    per_reach = (time.perf_counter() - t0) / args.physics
    print(
        f"physics generator: {1e3 * per_reach:.2f} ms per reach ({args.physics} timed); "
        f"9,100 reaches {9100 * per_reach:.1f} s (scaled)"
    )
    print(
        f"surrogate, 9,100 trajectories (inputs drawn, prepared and run): {surrogate_ms:.2f} ms; "
        f"physics / surrogate: {9100 * per_reach / (surrogate_ms / 1e3):,.0f}x "
        f"(the paper: 1365 s / 0.01 s = 136,500x)"
    )
    n9100, s9100, o9100 = results[cases[0][0]]
    print(
        f"against the paper at 9,100 rows: first inference {10 / s9100:.1f}x faster (10 ms), "
        f"later update {1 / o9100:.0f}x faster (1 ms)"
    )
    print("(targets: start_reach <= 3 ms, observe <= 0.05 ms; at 100,000 rows observe <= 0.5 ms)")
    time_npe(observed, start, args.repeats)


if __name__ == "__main__":
    main()
