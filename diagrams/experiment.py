"""The paper's experiment (Sections V-VI): every method on the same seeded layouts, then Table I
(:mod:`diagrams.table`) and the phase diagram of Fig. 5 (:mod:`diagrams.figures`).

Pairing: run ``i`` of every method uses the scenario with ``seed = scenario.seed + i`` (the
seed of the layout, the noise and the person's choices), so per-layout differences between
methods are paired. The method replaces the scenario's ``supervisor.method`` by a
default-constructed member of the method registry (:data:`diagrams.methods.METHODS`) whose
snake-case class name is the method's name (``turn_taking`` -> ``TurnTaking``); a scenario
already using that method keeps its parameters. Workers receive the scenario itself
(:mod:`diagrams.parallel` pickles it) and return the run's
:class:`~diagrams.collaboration.RunSummary`.

Files under ``out`` (``results/`` by default):

* ``runs/manifest.json``: the base scenario (YAML); a folder holding another scenario's runs is
  refused, so resumed runs always belong to this experiment;
* ``runs/<method>/run_<i>/summary.json``: the run's summary with ``run`` and
  ``layout_seed``; a failed run (a timeout, or an exception, whose traceback is kept beside it
  as ``traceback.txt``) records ``failure`` and is reported in the table, never dropped. A
  finished run is reused on the next invocation (resumable); a run that raised is run again;
* ``table1.md`` / ``table1.json`` / ``table1.csv`` / ``table1_runs.csv``:
  :func:`diagrams.table.write_table`;
* ``phase_diagram.png`` / ``.svg``: :func:`diagrams.figures.plot_phase_diagram`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses as dc
import json
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from diagrams.collaboration import RunSummary, simulate
from diagrams.figures import plot_phase_diagram
from diagrams.methods import by_name, method_name
from diagrams.outputs import writable_folder
from diagrams.parallel import imap_unordered
from diagrams.scenario import Scenario, ScenarioError, validate_scenario
from diagrams.table import write_table

# ------------------------------------------------------------------------------ methods


def method_classes() -> dict[str, type]:
    """Snake-case name -> scenario class of every method in the registry."""
    return {name: spec.tag for name, spec in by_name().items()}


def check_methods(names: Sequence[str]) -> list[str]:
    """The names, checked against the registry; raises ScenarioError naming the unknown ones."""
    known = method_classes()
    names = [n.strip() for n in names if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ScenarioError(
            f"--methods: unknown method(s) {', '.join(unknown) or '(none given)'}; known: "
            + ", ".join(known)
        )
    if len(set(names)) != len(names):
        raise ScenarioError(f"--methods: a method is named twice in {names}")
    return names


def run_scenario(base: Scenario, method: str, run: int) -> Scenario:
    """The scenario of run ``run`` of ``method`` (a copy): seed ``base.seed + run``, the method
    set."""
    scenario = copy.deepcopy(base)
    scenario.seed = base.seed + run
    if method_name(scenario.supervisor.method) != method:
        scenario.supervisor.method = method_classes()[method]()
    return scenario


@dc.dataclass
class RunOutcome:
    """What a worker returns: the run's summary and, when it raised, the traceback's text."""

    summary: RunSummary
    traceback: str | None = None


def run_one(job: tuple[Scenario, str, int]) -> RunOutcome:
    """Runs one job ``(base scenario, method, run)``. Never raises: an exception becomes a
    failed summary and its traceback text."""
    base, method, run = job
    seed = base.seed + run
    error = None
    try:
        scenario = run_scenario(base, method, run)
        validate_scenario(scenario, f"{method} run {run} (seed {seed})")
        summary = simulate(scenario).run_summary()
    except Exception as e:  # noqa: BLE001 (a failed run is recorded, never lost)
        summary = RunSummary.raised(method, seed, e)
        error = traceback.format_exc()
    summary.run, summary.layout_seed = run, seed
    return RunOutcome(summary, error)


# --------------------------------------------------------------------------- running


@dc.dataclass
class ExperimentResult:
    """What :func:`run_experiment` did; ``summaries[method][run]`` is that run's summary
    (the dict its summary.json holds)."""

    summaries: dict[str, list[dict]]
    resumed: int
    computed: int
    failed: int  # runs without success (timeouts and exceptions), resumed ones included
    wall_time: float  # s, this invocation
    out: Path


def run_path(out: Path, method: str, run: int) -> Path:
    """Where run ``run`` of ``method`` keeps its summary.json."""
    return Path(out) / "runs" / method / f"run_{run:03d}" / "summary.json"


def run_experiment(
    scenario,
    methods: Sequence[str],
    runs: int,
    out,
    workers: int = 2,
    backend: str = "process",
    address: str | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> ExperimentResult:
    """Runs (or resumes) ``runs`` paired runs of every method; ``progress(done, total, failed)``.

    Raises ValueError when ``out/runs`` holds another scenario's runs.
    """
    t0 = time.perf_counter()
    methods = check_methods(methods)
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    out = Path(out)
    for folder in (out, out / "runs", *(out / "runs" / m for m in methods)):
        writable_folder(folder)  # before any run: refused at once
    text = yaml_dump_typed(scenario)
    manifest = out / "runs" / "manifest.json"
    if manifest.exists():
        if json.loads(manifest.read_text()).get("scenario") != text:
            raise ValueError(
                f"{manifest.parent}: holds runs of another scenario (or other --set values); "
                "remove the folder or choose another --out"
            )
    else:
        manifest.parent.mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps({"scenario": text}, indent=1) + "\n")

    summaries: dict[str, list] = {m: [None] * runs for m in methods}
    jobs = []
    for method in methods:
        for i in range(runs):
            path = run_path(out, method, i)
            try:
                old = json.loads(path.read_text())
            except (OSError, ValueError):
                old = None
            if old is not None and not old.get("error"):
                summaries[method][i] = old
            else:
                jobs.append((scenario, method, i))
    resumed = sum(s is not None for ss in summaries.values() for s in ss)
    total = resumed + len(jobs)
    failed = sum(not s.get("success") for ss in summaries.values() for s in ss if s)
    done = resumed
    if progress:
        progress(done, total, failed)
    results = contextlib.closing(imap_unordered(run_one, jobs, workers, backend, address))
    with results as finished:  # an interrupt stops the workers at once
        for result in finished:
            _record(out, result, summaries)
            done += 1
            failed += not result.summary.success
            if progress:
                progress(done, total, failed)
    return ExperimentResult(summaries, resumed, len(jobs), failed, time.perf_counter() - t0, out)


def _record(out: Path, result: RunOutcome, summaries: dict) -> None:
    """Writes a finished run's summary.json (and traceback.txt) and keeps its summary."""
    summary = result.summary
    path = run_path(out, summary.method, summary.run)
    path.parent.mkdir(parents=True, exist_ok=True)
    trace = path.with_name("traceback.txt")
    if result.traceback:
        trace.write_text(result.traceback)
        summary.traceback = str(trace)
    elif trace.exists():
        trace.unlink()
    summary.write(path)
    summaries[summary.method][summary.run] = summary.to_dict()


# ---------------------------------------------------------------------------- outputs


def write_outputs(result: ExperimentResult) -> list[Path]:
    """Table I and the phase diagram of ``result``'s runs, under its ``out``; the paths."""
    tables = write_table(result.summaries, result.out, result.wall_time)
    return tables + plot_phase_diagram(result.summaries, result.out / "phase_diagram")
