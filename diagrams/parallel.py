"""Runs independent jobs in parallel: a local process pool or Ray tasks, with the same results.

``hrc experiment`` and ``hrc dataset`` hand a picklable top-level function and a list of
jobs to :func:`imap_unordered`, which yields ``fn(job)`` as each finishes. A job may hold a
:class:`~diagrams.scenario.Scenario`: Drake's ``MultibodyPlantConfig`` and ``SimulatorConfig``
in it are pickled by their fields (registered with :mod:`copyreg` here, which both pickle and
Ray's cloudpickle follow). Every worker (a
spawned process, or a Ray task's worker) runs with torch and the BLAS libraries on one
thread (:data:`THREAD_ENV` set before numpy or torch load, then ``torch.set_num_threads(1)``),
so a job's floating-point sums do not depend on the machine or the pool: the same seeds give
the same numbers on either backend. Workers only compute and return; the caller writes files,
so a Ray cluster's nodes need no shared disk (they need this package installed, the same
version; a local Ray instance is given this checkout's path).
"""

from __future__ import annotations

import contextlib
import copyreg
import multiprocessing
import os
import pathlib
from collections.abc import Callable, Iterable, Iterator

from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

# Environment that pins the BLAS/OpenMP libraries (and torch's intra-op pool) to one thread.
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
}
BACKENDS = ("process", "ray")
_REPO = pathlib.Path(__file__).resolve().parents[1]


def _config_from_fields(cls, fields: dict):
    return cls(**fields)


def _reduce_config(config):
    """Pickles a Drake config struct (its ``__fields__`` are plain values) by its fields."""
    fields = {f.name: getattr(config, f.name) for f in type(config).__fields__}
    return _config_from_fields, (type(config), fields)


for _config in (MultibodyPlantConfig, SimulatorConfig):
    copyreg.pickle(_config, _reduce_config)


def init_worker() -> None:
    """A worker's initializer: one BLAS thread (environment) and one torch thread."""
    os.environ.update(THREAD_ENV)
    import torch

    torch.set_num_threads(1)
    with contextlib.suppress(RuntimeError):  # already set, or the pool already started
        torch.set_num_interop_threads(1)


@contextlib.contextmanager
def _environment(values: dict[str, str]):
    """``os.environ`` updated with ``values`` inside the block (spawned children inherit it)."""
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _call(fn, job):
    """What a Ray task runs: the thread settings, then the job."""
    init_worker()
    return fn(job)


def imap_unordered(
    fn: Callable,
    jobs: Iterable,
    workers: int = 2,
    backend: str = "process",
    address: str | None = None,
) -> Iterator:
    """Yields ``fn(job)`` for every job, in the order they finish.

    ``backend="process"``: a spawned pool of ``workers`` processes (at least one, so every
    job runs under the same thread settings). ``backend="ray"``: one Ray task per job
    (``num_cpus=1``) on the cluster at ``address``, or on a local instance of ``workers``
    CPUs started here when ``address`` is None (an already initialised Ray is used as is).
    """
    jobs = list(jobs)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend '{backend}'; one of {', '.join(BACKENDS)}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if not jobs:
        return
    if backend == "ray":
        yield from _ray_imap(fn, jobs, workers, address)
        return
    with _environment(THREAD_ENV):  # the children read it before they import numpy
        pool = multiprocessing.get_context("spawn").Pool(
            min(workers, len(jobs)), initializer=init_worker
        )
    try:
        yield from pool.imap_unordered(fn, jobs)
    finally:
        pool.terminate()
        pool.join()


def _ray_imap(fn, jobs: list, workers: int, address: str | None) -> Iterator:
    try:
        import ray
    except ImportError:
        raise ValueError(
            "--backend ray needs Ray: pip install 'ray' (it is in the test extra)"
        ) from None
    env = dict(THREAD_ENV)
    if address is None:  # a local instance: its workers import this checkout, not a copy
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in [str(_REPO), os.environ.get("PYTHONPATH")] if p
        )
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    remote = ray.remote(num_cpus=1, runtime_env={"env_vars": env})(_call)
    pending = [remote.remote(fn, job) for job in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
