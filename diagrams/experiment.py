"""The paper's experiment (Sections V-VI): every method on the same seeded layouts, then Table I
(:mod:`diagrams.table`) and the phase diagram of Fig. 5 (:mod:`diagrams.figures`).

Pairing: run ``i`` of every method uses the scenario with ``seed = scenario.seed + i`` (the
seed of the layout, the noise and the person's choices), so per-layout differences between
methods are paired. The method replaces the scenario's ``supervisor.method`` by a
default-constructed member of the method registry (:data:`diagrams.methods.METHODS`) whose
snake-case class name is the method's name (``turn_taking`` -> ``TurnTaking``); a scenario
already using that method keeps its parameters, and ``phase_only``, ``intent`` and ``oracle``
(one set of rules on three posteriors) take the scenario's rules from whichever of them it
names. Workers receive the scenario itself
(:mod:`diagrams.parallel` pickles it) and return the run's
:class:`~diagrams.collaboration.RunSummary`.

Files under ``out`` (``results/`` by default):

* ``runs/manifest.json``: the base scenario (YAML); a folder holding another scenario's runs is
  refused, so resumed runs always belong to this experiment;
* ``runs/<method>/run_<i>/summary.json``: the run's summary with ``run``, ``layout_seed``
  and ``scenario_sha256`` (the hash of the run's own scenario); a failed run (a timeout, or an
  exception, whose traceback is kept beside it as ``traceback.txt``) records ``failure`` and is
  reported in the table, never dropped. A finished run is reused on the next invocation
  (resumable) only when its summary is the run's: a JSON object with the folder's method, the
  run's index and seed, a boolean ``success`` and ``T``, and the run's scenario hash
  (:func:`reusable`). A summary that is damaged or belongs to another run (unreadable, a list,
  ``{}``, another method or seed) is run again with a warning line; one made for another
  scenario refuses the folder, as the manifest does. A summary written before summaries held
  the hash is trusted when the manifest's scenario matches (the manifest is the authority);
  without a manifest it cannot be told apart from another scenario's and is refused. A run
  that raised is run again;
* ``table1.md`` / ``table1.json`` / ``table1.csv`` / ``table1_runs.csv``:
  :func:`diagrams.table.write_table`;
* ``phase_diagram.png`` / ``.svg``: :func:`diagrams.figures.plot_phase_diagram`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses as dc
import json
import logging
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from diagrams.collaboration import RunSummary, scenario_sha256, simulate
from diagrams.figures import plot_phase_diagram
from diagrams.methods import by_name, method_name
from diagrams.outputs import writable_folder
from diagrams.parallel import imap_unordered
from diagrams.scenario import IntentRules, Scenario, ScenarioError, validate_scenario
from diagrams.table import write_table

_log = logging.getLogger(__name__)  # unconfigured: Python prints its warnings as bare lines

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
    current = scenario.supervisor.method
    if method_name(current) != method:
        cls = method_classes()[method]
        if isinstance(current, IntentRules) and issubclass(cls, IntentRules):
            # The same rules on another posterior: the thresholds and options carry over.
            rules = {f.name: getattr(current, f.name) for f in dc.fields(IntentRules)}
            scenario.supervisor.method = cls(**rules)
        else:
            scenario.supervisor.method = cls()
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
    scenario = run_scenario(base, method, run)
    try:
        validate_scenario(scenario, f"{method} run {run} (seed {seed})")
        summary = simulate(scenario).run_summary()
    except Exception as e:  # noqa: BLE001 (a failed run is recorded, never lost)
        summary = RunSummary.raised(method, seed, e)
        error = traceback.format_exc()
    summary.run, summary.layout_seed = run, seed
    summary.scenario_sha256 = scenario_sha256(scenario)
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


RAISED = "the run raised"  # why a raised run is run again (no warning: that is the rule)


class ForeignRunError(ValueError):
    """A run folder holding a summary made for another scenario."""


def reusable(old, base: Scenario, method: str, run: int, manifest_trusted: bool) -> str | None:
    """None when ``old`` (a summary.json's parsed JSON) is run ``run`` of ``method`` on ``base``
    and finished (reusable); otherwise why not.

    Raises :class:`ForeignRunError` for a summary made for another scenario, or one without a
    scenario hash when ``manifest_trusted`` is False (no manifest vouches for it).
    """
    if not isinstance(old, dict):
        return f"not a JSON object (a {type(old).__name__})"
    if old.get("error"):
        return RAISED
    missing = [k for k in ("method", "seed", "success", "T") if k not in old]
    if missing:
        return f"holds no {', '.join(missing)}"
    seed = base.seed + run
    if old["method"] != method:
        return f"a summary of method {old['method']!r}, not {method!r}"
    if old["seed"] != seed or old.get("run", run) != run:
        return (
            f"a summary of seed {old['seed']!r} (run {old.get('run')!r}), not of seed {seed} "
            f"(run {run})"
        )
    if not isinstance(old.get("success"), bool) or not (
        old.get("T") is None or isinstance(old.get("T"), int | float)
    ):
        return "no boolean 'success' and numeric or null 'T'"
    sha = old.get("scenario_sha256")
    if sha is None and not manifest_trusted:
        raise ForeignRunError(
            "records no scenario hash and no manifest.json says which scenario the folder's "
            "runs belong to; remove the folder or choose another --out"
        )
    if sha is not None and sha != scenario_sha256(run_scenario(base, method, run)):
        raise ForeignRunError(
            "made for another scenario (its scenario_sha256 differs); remove the folder or "
            "choose another --out"
        )
    return None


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
    trusted = manifest.exists()
    if trusted:
        try:
            recorded = json.loads(manifest.read_text())
        except ValueError as e:
            raise ValueError(f"{manifest}: not valid JSON ({e}); remove the folder") from None
        if not isinstance(recorded, dict) or recorded.get("scenario") != text:
            raise ValueError(
                f"{manifest.parent}: holds runs of another scenario (or other --set values); "
                "remove the folder or choose another --out"
            )

    summaries: dict[str, list] = {m: [None] * runs for m in methods}
    jobs = []
    for method in methods:
        for i in range(runs):
            path = run_path(out, method, i)
            if not path.exists():
                jobs.append((scenario, method, i))
                continue
            try:
                old = json.loads(path.read_text())
            except (OSError, ValueError) as e:
                old, why = None, f"unreadable ({type(e).__name__})"
            else:
                try:
                    why = reusable(old, scenario, method, i, trusted)
                except ForeignRunError as e:
                    raise ValueError(f"{path}: {e}") from None
            if why is None:
                summaries[method][i] = old
            else:
                if why != RAISED:
                    _log.warning("hrc: warning: %s: %s; the run is made again", path, why)
                jobs.append((scenario, method, i))
    if not trusted:  # after the check: a refused folder gets no manifest vouching for it
        manifest.parent.mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps({"scenario": text}, indent=1) + "\n")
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
