"""The ``hrc`` command line: ``hrc simulate SCENARIO [...]``, ``hrc experiment``, ...

Bad input (a missing file, an unknown field, an absurd value, an output that cannot be
written) ends the command with exit status 2 and a one-line reason per problem on stderr, never
a traceback, before any long work. SIGTERM is handled as SIGINT: workers stopped, a message,
what is finished kept.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import signal
import sys
import threading
import time
from pathlib import Path

from diagrams.errors import ScenarioError
from diagrams.layout import LayoutError
from diagrams.outputs import atomic_path, writable_file, writable_folder
from diagrams.scenario import MAX_DURATION, SCENARIOS_DIR, load_scenario

# What ``hrc --help`` says first (plain text: argparse prints it as it is).
DESCRIPTION = (
    "Simulate a person and a UR5e robot packing cubes into a box, the robot predicting the "
    "person's reaching target (real-time ABC); run the experiments and the estimator's tools."
)


def _simulate(args) -> int:
    from tqdm import tqdm

    from diagrams.collaboration import make_meshcat, simulate

    if args.duration is not None and not (0 < args.duration <= MAX_DURATION):  # NaN fails too
        raise ScenarioError(
            f"--duration: must be a positive finite number of seconds, at most "
            f"{MAX_DURATION:g}, got {args.duration}"
        )
    if args.out:
        writable_folder(args.out, "--out")
    if args.html:
        writable_file(args.html, "--html")
    scenario = load_scenario(args.scenario, args.set)
    duration = scenario.duration if args.duration is None else args.duration
    meshcat = None
    if args.meshcat:
        meshcat = make_meshcat()
        scenario.simulator_config.target_realtime_rate = 1.0
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    bar = tqdm(
        total=round(duration, 3),
        unit="sim s",
        disable=args.quiet or None,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
    )

    def progress(t, total):
        bar.n = round(t, 3)
        bar.refresh()

    written = {}

    def finish(result):
        """The bar ends where the run did (a task done early ends it there); summary.json is
        written before the replay, so a failed replay keeps it."""
        if result.sim_time < bar.total:
            bar.total = round(result.sim_time, 3)
            bar.n = bar.total
            bar.refresh()
        bar.close()
        summary = result.run_summary()
        summary.scenario = str(args.scenario)
        written["summary"] = summary
        if args.out:
            written["path"] = summary.write(Path(args.out) / "summary.json")

    with contextlib.ExitStack() as stack:  # the replay appears whole, or not at all
        html = stack.enter_context(atomic_path(args.html)) if args.html else None
        result = simulate(
            scenario, duration, meshcat=meshcat, html=html, progress=progress, before_replay=finish
        )
    summary = written["summary"]
    print(
        f"{summary.method}: simulated {result.sim_time:.2f} s in {result.wall_time:.2f} s "
        f"(real-time factor {result.real_time_factor:.2f})"
    )
    if summary.method == "hold":
        print("no task under !Hold: both agents hold home (a scene check)")
    elif result.success:
        cubes = f"{summary.cubes_in_box} cube{'s' if summary.cubes_in_box != 1 else ''}"
        print(f"task done: {cubes} in the box, T = {summary.T:.2f} s")
    else:
        print(summary.failure)
    if args.html:
        print(f"replay: {args.html}")
    if args.out:
        print(f"summary: {written['path']}")
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat is still serving; press Enter to quit. ")
    elif args.meshcat:
        time.sleep(1.0)
    return 0


def _dataset(args) -> int:
    from tqdm import tqdm

    from diagrams.dataset import VALID_DISTANCE, generate_dataset

    if args.n < 1 or args.workers < 1 or args.chunk_size < 1:
        raise ScenarioError("--n, --workers and --chunk-size must be at least 1")
    _check_seed("--seed", args.seed)
    writable_file(args.out, "--out")
    scenario = load_scenario(args.scenario or SCENARIOS_DIR / "default.yaml", args.set)
    bar = tqdm(total=args.n, unit="reach", disable=args.quiet or None)

    def progress(done, total):
        bar.n = done
        bar.refresh()

    try:
        summary = generate_dataset(
            scenario,
            args.n,
            args.out,
            args.workers,
            args.seed,
            args.chunk_size,
            progress,
            backend=args.backend,
            address=args.address,
        )
    except ValueError as e:
        raise ScenarioError(f"--out {args.out}: {e}") from None
    finally:
        bar.close()
    print(
        f"reaches: {summary.valid} of {summary.requested} valid "
        f"({100 * summary.valid_fraction:.1f} %); {summary.excluded} excluded (ending more than "
        f"{VALID_DISTANCE * 100:.0f} cm from the target); {summary.resumed_chunks} chunks resumed, "
        f"{summary.computed_chunks} computed in {summary.wall_time:.1f} s; wrote {summary.out}"
    )
    return 0


def _experiment(args) -> int:
    from tqdm import tqdm

    from diagrams import experiment as ex
    from diagrams.table import succeeded

    if args.runs < 1 or args.workers < 1:
        raise ScenarioError("--runs and --workers must be at least 1")
    methods = ex.check_methods(args.methods.split(","))
    writable_folder(args.out, "--out")
    # The estimator's files and coverage are checked before any run when a method uses it.
    scenario = load_scenario(
        args.scenario or SCENARIOS_DIR / "default.yaml", args.set, estimator="intent" in methods
    )
    bar = tqdm(total=args.runs * len(methods), unit="run", disable=args.quiet or None)

    def progress(done, total, failed):
        bar.n = done
        bar.set_postfix(failed=failed, refresh=False)
        bar.refresh()

    try:
        result = ex.run_experiment(
            scenario,
            methods,
            args.runs,
            args.out,
            args.workers,
            args.backend,
            args.address,
            progress,
        )
    except ValueError as e:
        raise ScenarioError(f"--out {args.out}: {e}") from None
    finally:
        bar.close()
    paths = ex.write_outputs(result)
    print(
        f"runs: {result.resumed} resumed, {result.computed} computed ({args.backend}) in "
        f"{result.wall_time:.1f} s; {result.failed} failed"
    )
    for method, runs in result.summaries.items():
        ok = sum(succeeded(s) for s in runs)
        times = [s["T"] for s in runs if succeeded(s) and s.get("T") is not None]
        mean = f", T = {sum(times) / len(times):.2f} s mean" if times else ""
        print(f"{method}: {ok} of {len(runs)} runs with every cube in the box{mean}")
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def _check_seed(flag: str, seed: int) -> None:
    """Seeds are non-negative (numpy's generators refuse others)."""
    if seed < 0:
        raise ScenarioError(f"{flag}: must be non-negative, got {seed}")


# The arrays train-surrogate reads from a dataset (diagrams/dataset.py writes them).
_DATASET_KEYS = ("trajectories", "targets", "duration", "grid_cells", "grid_spacing", "height")


def _check_dataset(path) -> None:
    """A dataset ``.npz`` holding the arrays training needs (its index only: cheap)."""
    import zipfile

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(data.files)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        reason = " ".join(str(e).split())[:120]
        raise ScenarioError(f"--data {path}: not a dataset .npz ({reason})") from None
    missing = [k for k in _DATASET_KEYS if k not in files]
    if missing:
        raise ScenarioError(f"--data {path}: not a dataset of hrc dataset: no {', '.join(missing)}")


def _train_surrogate(args) -> int:
    import dataclasses

    from tqdm import tqdm

    from diagrams.train_surrogate import TrainConfig, train_surrogate

    _check_seed("--seed", args.seed)
    writable_folder(args.out, "--out")
    if not Path(args.data).exists():
        raise ScenarioError(f"--data {args.data}: no such dataset (make one with hrc dataset)")
    _check_dataset(args.data)
    config = TrainConfig(seed=args.seed)
    if args.epochs is not None:
        if args.epochs < 1:
            raise ScenarioError("--epochs must be at least 1")
        config = dataclasses.replace(config, epochs=args.epochs)
    bar = tqdm(total=config.epochs, unit="epoch", disable=args.quiet or None)

    def progress(epoch, epochs, rmse_cm, lr):
        bar.n = epoch
        bar.set_postfix(train_rmse_cm=f"{rmse_cm:.3f}", lr=f"{lr:.1e}", refresh=False)
        bar.refresh()

    try:
        card = train_surrogate(args.data, args.out, config, progress)
    finally:
        bar.close()
    print(
        f"surrogate: test mean {card['mean_error_cm']:.3f} cm, max {card['max_error_cm']:.2f} cm, "
        f"moving part {card['moving_error_cm']:.3f} cm ({card['split']['test']} test reaches); "
        f"wrote {Path(args.out)}"
    )
    return 0


def _train_npe(args) -> int:
    import dataclasses

    from diagrams.train_npe import NpeTrainConfig, train_npe

    _check_seed("--seed", args.seed)
    if args.reaches < 10 or args.epochs < 1 or args.prefixes < 1:
        raise ScenarioError("--reaches must be at least 10, --epochs and --prefixes at least 1")
    writable_folder(args.out, "--out")
    scenario = load_scenario(
        args.scenario or SCENARIOS_DIR / "default.yaml", args.set, estimator=True
    )
    config = dataclasses.replace(
        NpeTrainConfig(), reaches=args.reaches, prefixes=args.prefixes, epochs=args.epochs,
        seed=args.seed,
    )  # fmt: skip
    t0 = time.perf_counter()
    card = train_npe(scenario, args.out, config, log=lambda m: None if args.quiet else print(m))
    t = card["training"]
    print(
        f"npe: {t['epochs_trained']:.0f} epochs, best validation loss "
        f"{t['best_validation_loss']:.3f}, simulate {t['simulate_s']:.0f} s, train "
        f"{t['train_s']:.0f} s ({time.perf_counter() - t0:.0f} s in all); wrote {Path(args.out)}"
    )
    return 0


def _evaluate_intent(args) -> int:
    from tqdm import tqdm

    from diagrams import heldout
    from diagrams import intent_evaluation as ie

    if args.layouts < 1 or args.workers < 1:
        raise ScenarioError("--layouts and --workers must be at least 1")
    _check_seed("--seed-offset", args.seed_offset)
    try:
        families = heldout.families_of(args.family)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    writable_folder(args.out, "--out")
    scenario = load_scenario(
        args.scenario or SCENARIOS_DIR / "default.yaml", args.set, estimator=True
    )
    npe = args.npe
    if npe == "auto":
        from models import NPE_DIR

        npe = str(NPE_DIR) if (NPE_DIR / "card.json").exists() else None
    elif npe == "none":
        npe = None
    if npe is not None:
        from systems.npe_posterior import NpeFileError, load_npe

        try:
            load_npe(npe)  # checked here: a bad folder fails before any layout
        except NpeFileError as e:
            raise ScenarioError(f"--npe: {e}") from None
    config = ie.EvaluationConfig(layouts=args.layouts, seed_offset=args.seed_offset, npe=npe)
    out = Path(args.out)
    results = []
    for family in families:
        bar = tqdm(total=args.layouts, unit="layout", desc=family, disable=args.quiet or None)

        def progress(done, total, bar=bar):
            bar.n = done
            bar.refresh()

        try:
            (result,) = heldout.evaluate_families(
                scenario, config, (family,), lambda f: progress, args.workers
            )
        finally:
            bar.close()
        results.append(result)
        paths = heldout.write_family(result, out)
        print(ie.format_table(result))
        print(heldout.format_motion_table(result))
        for name, ok, detail in ie.checks(result):
            print(f"[{'pass' if ok else 'FAIL'}] {family}: {name}: {detail}")
        print("wrote " + ", ".join(str(p) for p in paths))
    if len(results) > 1:
        heldout.write_families(results, out / "families.csv")
        print(f"wrote {out / 'families.csv'}")
    return 0


def _predict(args) -> int:
    from diagrams.predict import InputError, predict_files
    from systems.npe_posterior import NpeFileError
    from systems.reach_surrogate import SurrogateCoverageError

    writable_file(args.out, "--out")
    scenario = load_scenario(
        args.scenario or SCENARIOS_DIR / "default.yaml", args.set, estimator=True
    )
    try:
        rows, reaches, answered = predict_files(
            scenario, args.trajectory, args.objects, args.gaze, args.out, args.method
        )
    except (InputError, SurrogateCoverageError, NpeFileError) as e:
        raise ScenarioError(str(e)) from None
    print(f"wrote {rows} frames ({answered} of {reaches} reaches answered) to {args.out}")
    return 0


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's default after its help, unless the help already tells it or there is no
    value to tell (a flag off, an empty list, None: those helps say what happens instead)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if "default" in text or default is None or default is False or default == []:
            return text
        return super()._get_help_string(action)


def _version() -> str:
    """The installed package's version (``pip install -e .`` records it)."""
    try:
        return importlib.metadata.version("hrc-intent")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


# hrc predict --help: the files it reads and every column it writes.
_PREDICT_DESCRIPTION = """\
Reach-target probabilities for recorded data, from the simulation's own estimator loop.

Inputs (CSV with a header; world frame: origin at the centre of the table top, z up, +x from
the person's end of the table towards the robot's; metres and seconds):
  --trajectory  t,x,y,z[,reach]: hand positions at any rate, t strictly increasing within a
                reach. The optional reach column tells reaches apart; each is estimated on its
                own and must start with the hand at rest inside the start region the surrogate
                was trained on. Each reach is resampled to the estimator's rate
                (estimator.observation_rate_hz, 30 Hz by default) at t0 + k/rate from its first row:
                linear between consecutive samples, never across a dropout (samples more than
                1.5 sample periods apart, or rows with an empty or NaN value).
  --objects     name,x,y,z: the candidate cubes (centres).
  --gaze        t,ox,oy,oz,dx,dy,dz[,reach]: gaze rays (origin, direction) at any rate,
                resampled onto the same frames (directions normalised); needs a reach column
                when the trajectory has one.

Output (--out), one row per observed estimator frame of every reach:
  reach         the reach's id (only when the trajectory has a reach column)
  t             the frame's time, s
  status        posterior: after the reach's onset, the estimator's posterior;
                prior: before the onset is detected, the prior mixture alone;
                outside_coverage, no_onset, too_short, too_few_frames: the reach is not
                answered (its start lies outside the surrogate's start region; no onset was
                ever detected; fewer frames than the onset detector needs; too many dropouts)
                and its probability cells are empty
  one per cube  the probability that this cube is the target (named as in --objects)
  none          the probability that no listed cube is the target
The probabilities of a row sum to 1. Each reach not answered gets one warning line on stderr
(its index, time span, lines and why, in world coordinates). Exit status 0 when any reach is
answered; 2 with one line when none is or an input is malformed.
"""


class _PredictHelp(_HelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown (where there is one), the description's layout kept."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hrc", description=DESCRIPTION, formatter_class=_HelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # Options several commands share, declared once.
    quiet = argparse.ArgumentParser(add_help=False)
    quiet.add_argument("--quiet", action="store_true", help="no progress bar (default: shown)")
    overrides = argparse.ArgumentParser(add_help=False)
    overrides.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field, e.g. --set human.height=1.62 (repeatable; default: none)",
    )
    scenario = argparse.ArgumentParser(add_help=False, parents=[overrides])
    scenario.add_argument("--scenario", help="scenario YAML (default: scenarios/default.yaml)")
    backend = argparse.ArgumentParser(add_help=False)
    backend.add_argument(
        "--backend",
        choices=["process", "ray"],
        default="process",
        help="local process pool, or Ray tasks (same results for the same seeds)",
    )
    backend.add_argument(
        "--address", help="Ray cluster address (default: start a local Ray of --workers CPUs)"
    )
    sim = sub.add_parser(
        "simulate", help="simulate a scenario YAML file", parents=[overrides, quiet]
    )
    sim.add_argument("scenario", help="scenario YAML file, e.g. scenarios/default.yaml")
    sim.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    sim.add_argument(
        "--meshcat",
        action="store_true",
        help="show the run live in Meshcat at real-time speed and print its URL (default: off)",
    )
    sim.add_argument(
        "--html", help="write a self-contained Meshcat replay to this file (default: none)"
    )
    sim.add_argument("--out", help="directory for summary.json (default: none written)")
    sim.set_defaults(func=_simulate)
    ds = sub.add_parser(
        "dataset",
        help="generate the generator's reach dataset (resumable)",
        parents=[scenario, quiet, backend],
    )
    ds.add_argument("--n", type=int, default=10_000, help="reaches to generate")
    ds.add_argument("--workers", type=int, default=2, help="parallel worker processes")
    ds.add_argument("--out", default="data/reaches.npz", help="output .npz (chunks beside it)")
    ds.add_argument("--seed", type=int, default=0, help="seed of every draw")
    ds.add_argument("--chunk-size", type=int, default=200, help="reaches per saved chunk")
    ds.set_defaults(func=_dataset)
    exp = sub.add_parser(
        "experiment",
        help="every method on the same seeded layouts: Table I and the phase diagram",
        parents=[scenario, quiet, backend],
    )
    exp.add_argument("--runs", type=int, default=10, help="runs per method (run i: seed + i)")
    exp.add_argument(
        "--methods",
        default="solo_human,solo_robot,turn_taking,intent",
        help="comma-separated method names (snake case of the scenario's method tags)",
    )
    exp.add_argument("--workers", type=int, default=2, help="parallel worker processes")
    exp.add_argument(
        "--out",
        default="out/experiment",
        help="folder for runs/, the table, the figure (the committed ones: --out results)",
    )
    exp.set_defaults(func=_experiment)
    tr = sub.add_parser(
        "train-surrogate", help="train the reach surrogate on a dataset", parents=[quiet]
    )
    tr.add_argument("--data", default="data/reaches.npz", help="dataset .npz from hrc dataset")
    tr.add_argument("--out", default="models/surrogate", help="folder for weights and card")
    tr.add_argument(
        "--epochs", type=int, default=None, help="training epochs (default: TrainConfig's, 400)"
    )
    tr.add_argument("--seed", type=int, default=0, help="seed of the split and the training")
    tr.set_defaults(func=_train_surrogate)
    ev = sub.add_parser(
        "evaluate-intent",
        help="prediction accuracy against the fraction of the reach observed",
        parents=[scenario, quiet],
    )
    ev.add_argument("--layouts", type=int, default=50, help="seeded 16-cube layouts")
    ev.add_argument(
        "--out",
        default="out/intent",
        help="folder for accuracy.csv and .png (the committed ones: --out results/intent)",
    )
    ev.add_argument("--seed-offset", type=int, default=10_000, help="layout i uses seed offset + i")
    ev.add_argument("--workers", type=int, default=2, help="parallel worker processes")
    ev.add_argument(
        "--family",
        default="person",
        help="reach family: person (the simulated person's), via_point, second_order, or all",
    )
    ev.add_argument(
        "--npe",
        default="auto",
        help="folder of the NPE method's weights (auto: models/npe if trained; none: no NPE)",
    )
    tn = sub.add_parser(
        "train-npe",
        help="train the neural posterior estimator (sbi NPE) on the ABC's simulator",
        parents=[scenario, quiet],
    )
    tn.add_argument("--reaches", type=int, default=20_000, help="simulated reaches")
    tn.add_argument("--prefixes", type=int, default=4, help="observed prefixes per reach")
    tn.add_argument("--epochs", type=int, default=80, help="most training epochs")
    tn.add_argument("--out", default="models/npe", help="folder for the weights and card")
    tn.add_argument("--seed", type=int, default=0, help="seed of the draws and the training")
    tn.set_defaults(func=_train_npe)
    ev.set_defaults(func=_evaluate_intent)
    pr = sub.add_parser(
        "predict",
        help="reach-target probabilities for recorded data",
        description=_PREDICT_DESCRIPTION,
        formatter_class=_PredictHelp,
        parents=[scenario],
    )
    pr.add_argument("--trajectory", required=True, help="hand CSV: t,x,y,z[,reach], any rate")
    pr.add_argument("--objects", required=True, help="cube CSV: name,x,y,z")
    pr.add_argument("--gaze", help="gaze CSV: t,ox,oy,oz,dx,dy,dz[,reach], any rate")
    pr.add_argument(
        "--out", default="probs.csv", help="output CSV: reach, t, status, one column per cube, none"
    )
    pr.add_argument(
        "--method",
        choices=["abc", "npe"],
        default="abc",
        help="the scenario's ABC, or the trained NPE (models/npe, motion alone)",
    )
    pr.set_defaults(func=_predict)
    # Every command's help shows its defaults and, above its options, what it does.
    summaries = {a.dest: a.help for a in sub._choices_actions}
    for name, command in sub.choices.items():
        if command.formatter_class is argparse.HelpFormatter:
            command.formatter_class = _HelpFormatter
        if command.description is None:
            command.description = summaries.get(name)
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where SIGINT raises KeyboardInterrupt, so both stop the same way."""


def _on_sigterm(signum, frame):
    raise _Terminated


# What an interrupted command keeps (its next run resumes from it).
_KEPT = {
    "experiment": ": finished runs are kept; the same command resumes",
    "dataset": ": finished chunks are kept; the same command resumes",
}


def _report(error: Exception) -> int:
    """Bad input: one line per problem on stderr, exit status 2."""
    for line in str(error).splitlines():
        print(f"hrc: error: {line}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return args.func(args)
    except (ScenarioError, LayoutError) as e:
        return _report(e)
    except ValueError as e:
        # torch comes with this module: imported only on this error path.
        from systems.reach_surrogate import SurrogateCoverageError

        if not isinstance(e, SurrogateCoverageError):
            raise
        return _report(e)
    except KeyboardInterrupt as e:
        terminated = isinstance(e, _Terminated)
        kept = _KEPT.get(args.command, "")
        print(f"hrc: {'terminated' if terminated else 'interrupted'}{kept}", file=sys.stderr)
        return 128 + (signal.SIGTERM if terminated else signal.SIGINT)
    finally:
        if main_thread and previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
