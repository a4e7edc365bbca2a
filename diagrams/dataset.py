"""The offline reach dataset: generator trajectories over the reach grid, made in parallel.

Each reach is one run of the plain core (:class:`systems.human_arm_generator.HumanArmCore`):

* target: a reach-grid cell drawn uniformly, then a point drawn uniformly inside that cell
  (so the data cover the region, not only the cell centres), at the grasp height;
* start: uniform in a box of :data:`START_HALF_WIDTHS` around the home hand position plus
  :data:`START_OFFSET` (base frame): the person's workspace above the table and the box, where
  a retreat or a release leaves the hand; the arm put there by Drake IK (a start it cannot
  reach is counted as excluded);
* reference: the generator's human-like reference (:func:`systems.human_arm_generator.shaped`:
  a time-warped minimum jerk with a lift, a lateral bow and a corrective submovement); its kind
  is recorded in the file (``reference``, JSON) and in the chunks' fingerprint;
* nuisances: drawn from the literature priors of :mod:`systems.reach_nuisance`
  (:data:`PRIORS`): the speed peak at 30-55 % of the movement, a lift of 0-12 cm, a bow of
  -4..4 cm, a corrective submovement of -3..3 cm, and the duration given the start-target
  distance by Fitts' law with a log-normal scatter, 0.4-2 s; the gains are the paper's and are
  not varied;
* obstacle-free: a documented assumption of the estimator built on these data.

Everything is in the human's **base frame** (the grid's frame), so the data hold for any
placement of the person. Reaches ending more than :data:`VALID_DISTANCE` from their target are
counted, reported and left out. Work is split in seeded chunks saved under
``<out>.chunks/``; an interrupted run keeps its finished chunks and resumes where it stopped.
Each chunk records its index and the dataset's fingerprint; a chunk that cannot be read, lacks
an array, has the wrong size, or is not chunk ``k`` of this dataset (another index, another
fingerprint, other draws) is made again with a warning line (:func:`chunk_problem`).
"""

from __future__ import annotations

import dataclasses as dc
import json
import logging
import pathlib
import time
import zipfile
from collections.abc import Callable

import numpy as np

from diagrams.layout import reach_grid
from diagrams.outputs import atomic_path, writable_file, writable_folder
from diagrams.parallel import imap_unordered
from models import human_model
from systems.human_arm_generator import (
    DEFAULT_REFERENCE,
    N_SAMPLES,
    SAMPLE_RATE,
    GeneratorParams,
    HumanArmCore,
)
from systems.reach_nuisance import DEFAULT_PRIORS, SHAPE_NAMES, NuisancePriors, draw

REFERENCE = DEFAULT_REFERENCE  # the generator reference the reaches follow
PRIORS: NuisancePriors = DEFAULT_PRIORS  # the nuisances' priors
DURATION_RANGE = PRIORS.duration_range  # s, the reference's duration (nuisance)
# The start box (base frame): its centre is the home hand position plus START_OFFSET, so it
# holds home, the box's rim and the space above the table between them.
START_OFFSET = (0.20, 0.0, 0.07)  # m
START_HALF_WIDTHS = (0.25, 0.32, 0.10)  # m
VALID_DISTANCE = 0.03  # m: a reach ending farther than this from its target is excluded
CHUNK_SIZE = 200
_RNG_STREAM_DATASET = 4
_FORMAT = 2
# A chunk's arrays (merged into the dataset) and its integrity records (not merged).
CHUNK_ARRAYS = (
    "targets", "starts", "duration", "shape", "cell_index", "trajectories", "final_error"
)  # fmt: skip
DRAWN = ("targets", "starts", "duration", "shape", "cell_index")  # what draw_chunk(spec, k) fixes
_log = logging.getLogger(__name__)  # unconfigured: Python prints its warnings as bare lines


@dc.dataclass(frozen=True)
class DatasetSpec:
    """What a dataset is made from; chunks are reused only under the same fingerprint.

    Chunk k's draws depend on the seed and k only, so a larger ``n`` reuses every full chunk.
    """

    n: int
    seed: int
    height: float
    cells: tuple  # the grid's cell centres (base frame), rows (x, y, z)
    spacing: float
    chunk_size: int = CHUNK_SIZE

    @property
    def n_chunks(self) -> int:
        return -(-self.n // self.chunk_size)

    def chunk_rows(self, k: int) -> int:
        return min(self.chunk_size, self.n - k * self.chunk_size)

    def fingerprint(self) -> dict:
        cells = np.asarray(self.cells)
        return {
            "format": _FORMAT,
            "seed": self.seed,
            "height": self.height,
            "spacing": self.spacing,
            "chunk_size": self.chunk_size,
            "cells": len(cells),
            "cells_sum": round(float(cells.sum()), 6),
            "priors": json.loads(json.dumps(dc.asdict(PRIORS))),
            "start_half_widths": list(START_HALF_WIDTHS),
            "gains": dc.asdict(GeneratorParams()),
            "reference": reference_parameters(),
            "start_centre": [round(float(v), 6) for v in start_centre(self.height)],
        }


def home_hand_position(height: float) -> np.ndarray:
    """The hand at the home posture, base frame, m."""
    return human_model.hand_position(human_model.HOME_POSTURE, height)


def start_centre(height: float) -> np.ndarray:
    """The centre of the start box, base frame, m."""
    return home_hand_position(height) + np.asarray(START_OFFSET)


def reference_parameters() -> dict:
    """The reference's kind and nuisance priors (recorded with a dataset)."""
    return {"kind": REFERENCE, "shape": list(SHAPE_NAMES), "priors": dc.asdict(PRIORS)}


def draw_chunk(spec: DatasetSpec, k: int) -> dict[str, np.ndarray]:
    """Seeded targets, starts, durations and shapes of chunk ``k`` (independent of the others)."""
    rng = np.random.default_rng([spec.seed, _RNG_STREAM_DATASET, k])
    m = spec.chunk_rows(k)
    cells = np.asarray(spec.cells)
    cell = rng.integers(len(cells), size=m)
    jitter = rng.uniform(-0.5, 0.5, size=(m, 2)) * spec.spacing
    targets = cells[cell].copy()
    targets[:, :2] += jitter
    half = np.asarray(START_HALF_WIDTHS)
    starts = start_centre(spec.height) + rng.uniform(-half, half, size=(m, 3))
    durations, shapes = draw(rng, np.linalg.norm(targets - starts, axis=1), PRIORS)
    return {
        "targets": targets,
        "starts": starts,
        "duration": durations,
        "shape": shapes,
        "cell_index": cell,
    }


_worker_core: HumanArmCore | None = None


def _core(height: float) -> HumanArmCore:
    global _worker_core  # one core (plant and scratch Context) per worker process
    if _worker_core is None or _worker_core.height != height:
        _worker_core = HumanArmCore(height)
    return _worker_core


def generate_chunk(spec: DatasetSpec, k: int) -> dict[str, np.ndarray]:
    """Runs chunk ``k``: its draws plus ``trajectories`` (m, 90, 3) and ``final_error`` (m,)."""
    core = _core(spec.height)
    out = draw_chunk(spec, k)
    m = len(out["targets"])
    trajectories = np.full((m, N_SAMPLES, 3), np.nan)
    q_seed = np.asarray(human_model.HOME_POSTURE, dtype=float)
    for i in range(m):
        try:
            q0 = core.start_posture(out["starts"][i], q_seed)
        except ValueError:
            continue  # an unreachable start: counted as excluded
        result = core.reach(
            out["targets"][i],
            q0=q0,
            duration=float(out["duration"][i]),
            reference_kind=REFERENCE,
            shape=out["shape"][i],
        )
        trajectories[i] = result.hand
    out["trajectories"] = trajectories
    out["final_error"] = np.linalg.norm(trajectories[:, -1] - out["targets"], axis=1)
    out["final_error"][np.isnan(out["final_error"])] = np.inf
    return out


def _run_chunk(job) -> tuple[int, dict]:
    spec, k = job
    data = generate_chunk(spec, k)
    data["chunk_index"] = np.array(k)
    data["fingerprint"] = np.array(json.dumps(spec.fingerprint(), sort_keys=True))
    return k, data


def load_chunk(path: pathlib.Path) -> dict[str, np.ndarray]:
    """A chunk file's arrays; ValueError (naming what failed) when it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        raise ValueError(f"unreadable ({type(e).__name__}: {e})") from None


def chunk_problem(chunk: dict, spec: DatasetSpec, k: int) -> str | None:
    """Why ``chunk`` is not chunk ``k`` of ``spec`` (None: it is).

    Its index and fingerprint, where recorded, must be ``k``'s and ``spec``'s; its arrays must
    all be there with ``spec.chunk_rows(k)`` rows, and its draws must be ``draw_chunk(spec, k)``
    (which also tells a chunk of another index from this one without the records).
    """
    missing = [key for key in CHUNK_ARRAYS if key not in chunk]
    if missing:
        return f"lacks {', '.join(missing)}"
    if "chunk_index" in chunk and int(chunk["chunk_index"]) != k:
        return f"is chunk {int(chunk['chunk_index'])}, not {k}"
    if "fingerprint" in chunk and json.loads(str(chunk["fingerprint"])) != json.loads(
        json.dumps(spec.fingerprint())
    ):
        return "belongs to another dataset (its fingerprint differs)"
    m = spec.chunk_rows(k)
    shapes = {
        "trajectories": (m, N_SAMPLES, 3),
        "targets": (m, 3),
        "starts": (m, 3),
        "shape": (m, len(SHAPE_NAMES)),
    }
    for key in CHUNK_ARRAYS:
        want = shapes.get(key, (m,))
        if chunk[key].shape != want:
            return f"{key} has shape {chunk[key].shape}, not {want}"
    drawn = draw_chunk(spec, k)
    if not all(np.array_equal(chunk[key], drawn[key]) for key in DRAWN):
        return f"its targets, starts, durations or shapes are not chunk {k}'s draws"
    return None


def _save_atomic(path: pathlib.Path, arrays: dict) -> None:
    with atomic_path(path, ".npz") as tmp:  # np.savez keeps a name ending in .npz
        np.savez(tmp, **arrays)


def chunk_dir(out: pathlib.Path) -> pathlib.Path:
    """Where the chunks of ``out`` are kept (``data/reaches.npz`` -> ``data/reaches.chunks``)."""
    return out.with_name(out.stem + ".chunks")


@dc.dataclass
class DatasetSummary:
    """What :func:`generate_dataset` did."""

    out: pathlib.Path
    requested: int
    valid: int
    excluded: int
    resumed_chunks: int  # chunks found on disk from an earlier run
    computed_chunks: int
    wall_time: float

    @property
    def valid_fraction(self) -> float:
        return self.valid / self.requested if self.requested else 0.0


def dataset_spec(scenario, n: int, seed: int = 0, chunk_size: int = CHUNK_SIZE) -> DatasetSpec:
    """The spec for ``n`` reaches over the scenario's reach grid."""
    grid = reach_grid(scenario)
    return DatasetSpec(
        n=int(n),
        seed=int(seed),
        height=float(scenario.human.height),
        cells=tuple(map(tuple, grid.cells_base)),
        spacing=grid.spacing,
        chunk_size=int(chunk_size),
    )


def generate_dataset(
    scenario,
    n: int,
    out,
    workers: int = 2,
    seed: int = 0,
    chunk_size: int = CHUNK_SIZE,
    progress: Callable[[int, int], None] | None = None,
    backend: str = "process",
    address: str | None = None,
) -> DatasetSummary:
    """Generates (or resumes) ``n`` reaches and writes them to ``out`` (an ``.npz``).

    ``progress(done, total)`` is called as reaches finish. Arrays written: ``trajectories``
    (N, 90, 3), ``targets`` (N, 3), ``starts`` (N, 3), ``duration`` (N,), ``shape`` (N, 4) (the
    nuisances of :data:`systems.reach_nuisance.SHAPE_NAMES`, and their ``shape_names`` and
    ``shape_ranges``), ``cell_index`` (N,),
    ``final_error`` (N,), the grid (``grid_cells``, ``grid_spacing``), the reference's kind and
    parameters (``reference``, a JSON string), the placement of the
    base frame used (``X_W_base``), the ranges and the gains; valid reaches only.
    Chunks run in ``workers`` spawned processes, or as Ray tasks (``backend="ray"``, on the
    cluster at ``address`` or a local instance; :mod:`diagrams.parallel`): the same data
    either way. Each finished chunk is saved here, as it arrives.
    """
    if n < 1 or chunk_size < 1:
        raise ValueError(f"n and chunk_size must be at least 1, got {n} and {chunk_size}")
    t0 = time.perf_counter()
    out = writable_file(out)  # before the grid and the reaches: refused at once
    folder = writable_folder(chunk_dir(out))
    spec = dataset_spec(scenario, n, seed, chunk_size)
    manifest = folder / "manifest.json"
    fingerprint = json.loads(json.dumps(spec.fingerprint()))
    if manifest.exists():
        if json.loads(manifest.read_text()) != fingerprint:
            raise ValueError(
                f"{folder}: holds chunks of another dataset (other seed, person, grid or chunk "
                "size); "
                "remove the folder or choose another --out"
            )
    else:
        manifest.write_text(json.dumps(fingerprint, indent=1) + "\n")

    paths = [folder / f"chunk_{k:05d}.npz" for k in range(spec.n_chunks)]
    chunks: dict[int, dict] = {}
    for k, path in enumerate(paths):
        if path.exists():
            try:
                chunk = load_chunk(path)
            except ValueError as e:
                why = str(e)
            else:
                try:
                    why = chunk_problem(chunk, spec, k)
                except (ValueError, TypeError) as e:  # a record of the wrong type
                    why = f"malformed ({type(e).__name__}: {e})"
            if why is None:
                chunks[k] = chunk
            elif not (k == spec.n_chunks - 1 and why.startswith("targets has shape")):
                _log.warning("hrc: warning: %s: %s; the chunk is made again", path, why)
            # else: the last chunk of a smaller n, resized: made again without a warning
    resumed = len(chunks)
    done = sum(len(c["targets"]) for c in chunks.values())
    if progress:
        progress(done, spec.n)
    jobs = [(spec, k) for k in range(spec.n_chunks) if k not in chunks]
    if backend == "process" and (workers <= 1 or len(jobs) <= 1):
        results = map(_run_chunk, jobs)
    else:
        results = imap_unordered(_run_chunk, jobs, workers, backend, address)
    for k, data in results:
        _save_atomic(paths[k], data)
        chunks[k] = data
        done += len(data["targets"])
        if progress:
            progress(done, spec.n)

    merged = {
        key: np.concatenate([chunks[k][key] for k in range(spec.n_chunks)]) for key in CHUNK_ARRAYS
    }
    valid = merged["final_error"] <= VALID_DISTANCE
    grid = reach_grid(scenario)
    arrays = {key: value[valid] for key, value in merged.items()}
    arrays.update(
        frame=np.array("human_base"),
        height=np.array(spec.height),
        sample_rate=np.array(SAMPLE_RATE),
        grid_cells=grid.cells_base,
        grid_spacing=np.array(grid.spacing),
        X_W_base=grid.X_W_base.GetAsMatrix4(),
        duration_range=np.array(DURATION_RANGE),
        shape_names=np.array(list(SHAPE_NAMES)),
        shape_ranges=np.array([getattr(PRIORS, name) for name in SHAPE_NAMES]),
        reference=np.array(json.dumps(reference_parameters())),
        start_centre=start_centre(spec.height),
        start_half_widths=np.array(START_HALF_WIDTHS),
        valid_distance=np.array(VALID_DISTANCE),
        gains=np.array([GeneratorParams().kp, GeneratorParams().ki, GeneratorParams().kd]),
        requested=np.array(spec.n),
        excluded=np.array(int((~valid).sum())),
        seed=np.array(spec.seed),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    _save_atomic(out, arrays)
    return DatasetSummary(
        out=out,
        requested=spec.n,
        valid=int(valid.sum()),
        excluded=int((~valid).sum()),
        resumed_chunks=resumed,
        computed_chunks=len(jobs),
        wall_time=time.perf_counter() - t0,
    )
