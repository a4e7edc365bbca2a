"""Prediction accuracy against the fraction of the reach observed (``hrc evaluate-intent``).

The paper claims its predictions are good enough to act early but never measures them; this
measures them on motion the estimator was not built from:

* **Layouts**: the scenario (default: ``scenarios/default.yaml``) with seed
  ``seed_offset + i`` for layout ``i``: 16 cubes inside the reach grid, edge gap >= 5 cm.
* **Reaches**: one per cube from the home posture, every cube on the table (the hardest case:
  all 16 candidates present). The hand reference is the simulated person's
  (:mod:`systems.human_reach`: asymmetric bell-shaped speed, lift, bow, scatter), tracked by the
  full 9-DoF arm (:class:`systems.human_arm_generator.HumanArmCore` with velocity feed-forward).
  The hand rests at home for :data:`REST` s (plus a random part of a frame, so onsets fall
  between mocap frames), then reaches.
* **Observations** (:mod:`systems.perception`): mocap at 30 Hz with 1 mm noise and dropouts;
  gaze from the eye (the model's ``gaze_origin``) fixating the box until ``lead`` s before the
  onset (``lead`` ~ N(0.5, 0.1) s clipped to 0.3-1.0 s), then the target cube until the grasp
  closes (the end of the reach), each fixation with its bias and per-frame noise; cube
  detections with +-5 mm noise and a confidence, once per reach.
* **Estimator**: the scenario's grid ABC (:class:`systems.grid_abc.GridAbc`) run on the mocap
  frames by the simulation's own loop (:class:`systems.reach_tracker.ReachTracker`: onset,
  first inference, replay, running sums), with the priors' gaze window of
  :func:`systems.priors.in_gaze_window`; before the onset is detected the posterior is the
  prior. Per-cube probabilities (:func:`systems.posterior.cube_probabilities`): each cell's
  mass to the nearest detected cube within the object radius, renormalised over the cubes
  (when no cube has mass: all on the cube nearest the MAP cell).
* **Methods**: the ABC with each prior alone (``abc_proximity``, ``abc_gaze``,
  ``abc_objects``), with none (``abc_uniform``) and with the mixture (``abc_mixture``); the
  baselines ``nearest_hand`` (the cube nearest the hand now, in x-y), ``velocity_ray`` (the cube
  nearest, in x-y, the ray from the hand along its velocity over the last 0.1 s; nearest the
  hand while it is slower than 5 cm/s or when no cube lies ahead) and ``gaze_alone`` (the gaze
  prior's cube probabilities, no motion). Deterministic baselines give probability 1 to their
  cube.
* **Metrics**, for each fraction of the true reach duration observed (frames up to
  ``onset + f D``): top-1 accuracy, mean probability of the true cube, Brier score (summed over
  the cubes), each with a 95 % bootstrap interval over layouts (whole layouts resampled);
  comparison rows ``A - B`` hold paired differences (same reaches) with their intervals, per
  fraction and as the mean over 30-80 % observed.

Seeds: every draw comes from ``numpy.random.default_rng([seed_offset + i, stream, cube])``;
the default ``seed_offset`` (10,000) is far from the seeds used while developing (0-999).
"""

from __future__ import annotations

import csv
import dataclasses as dc
import math
import multiprocessing
import pathlib
from collections.abc import Callable

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from diagrams.adapters import (
    gaze_params,
    mocap_params,
    object_params,
    person_pose,
    prior_params,
    reach_tracker_for,
    table_half,
)
from diagrams.layout import cube_layout, human_base_pose
from diagrams.outputs import atomic_path
from diagrams.scenario import Scenario
from models import human_model
from systems.human_arm_generator import N_SAMPLES, SAMPLE_RATE, HumanArmCore
from systems.human_reach import draw_reach
from systems.perception import detect_objects, fixation_schedule, gaze_rays, observe_hand
from systems.posterior import Posterior, cube_probabilities
from systems.priors import (
    gaze_prior,
    grid_log_weights,
    in_gaze_window,
    make_mixture,
    object_prior,
    proximity_prior,
)
from systems.reach_tracker import TrackerState

REST = 1.0  # s of rest at home before the onset
FRACTIONS = tuple(sorted({round(0.1 * k, 2) for k in range(1, 11)} | {0.75}))
DEFAULT_SEED_OFFSET = 10_000
SUMMARY_RANGE = (0.3, 0.8)
BOOTSTRAP = 2000
_STREAM = 61
METHODS = (
    "abc_mixture",
    "abc_gaze",
    "abc_objects",
    "abc_proximity",
    "abc_uniform",
    "gaze_alone",
    "velocity_ray",
    "nearest_hand",
)
PRIOR_OF = {
    "abc_mixture": "mixture",
    "abc_gaze": "gaze",
    "abc_objects": "objects",
    "abc_proximity": "proximity",
    "abc_uniform": None,
}
COMPARISONS = (
    ("abc_mixture", "velocity_ray"),
    ("abc_mixture", "nearest_hand"),
    ("abc_mixture", "gaze_alone"),
    ("abc_objects", "velocity_ray"),
)


@dc.dataclass(frozen=True)
class EvaluationConfig:
    """What :func:`evaluate_intent` runs."""

    layouts: int = 50
    seed_offset: int = DEFAULT_SEED_OFFSET
    fractions: tuple[float, ...] = FRACTIONS
    gaze_lead: tuple[float, float, float, float] = (0.5, 0.1, 0.3, 1.0)  # mean, sd, lo, hi (s)
    speed_floor: float = 0.05  # m/s: below it the velocity baseline uses the hand position
    velocity_span: int = 3  # frames over which the baseline's velocity is measured
    bootstrap: int = BOOTSTRAP


# ----------------------------------------------------------------------------- one reach


@dc.dataclass
class ReachRecord:
    """One simulated and observed reach (world frame)."""

    layout: int
    target: int  # index of the true cube
    cubes: np.ndarray  # (m, 3) detected centres
    confidence: np.ndarray  # (m,)
    mocap: np.ndarray  # (90, 3) frames, NaN: dropout
    gaze: np.ndarray  # (90, 6) rays
    onset_time: float  # s, the true onset (frame time base: frame k at k / rate s)
    duration: float  # s, the true reach duration


class _Simulator:
    """The person, the arm and the sensors for one scenario (reused across layouts)."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.core = HumanArmCore(scenario.human.height)
        self.q_home = np.asarray(scenario.human.home_posture, dtype=float)
        self.X = human_base_pose(scenario)
        self.R = self.X.rotation().matrix()
        self.p = self.X.translation()
        self.home_B = self.core.hand_position(self.q_home)
        plant = self.core.plant
        self._ctx = plant.CreateDefaultContext()
        self._gaze = plant.GetFrameByName(human_model.GAZE_FRAME)
        scene = scenario.scene
        self.box_point = np.array([scene.box_xy[0], scene.box_xy[1], scene.box_inner_size[2]])
        self.z = scene.cube_size / 2
        self.sensors = mocap_params(scenario), gaze_params(scenario), object_params(scenario)

    def eyes(self, q) -> np.ndarray:
        out = np.empty((len(q), 3))
        for i, qi in enumerate(q):
            self.core.plant.SetPositions(self._ctx, qi)
            out[i] = self._gaze.CalcPoseInWorld(self._ctx).translation()
        return out @ self.R.T + self.p

    def reach(self, layout: int, seed: int, cubes_W: np.ndarray, target: int, config):
        rng = np.random.default_rng([seed, _STREAM, target])
        aim_B = (cubes_W[target] - self.p) @ self.R
        person = draw_reach(rng, self.home_B, aim_B)
        onset = REST + rng.uniform(0.0, 1.0 / SAMPLE_RATE)
        sub = self.core.params.substeps
        times = np.arange((N_SAMPLES - 1) * sub + 1) / (SAMPLE_RATE * sub)
        x_des, v_ff = person.reference(times - onset)
        result = self.core.reach(x_des=x_des, v_ff=v_ff, q0=self.q_home)
        hand_W = result.hand @ self.R.T + self.p
        mocap_p, gaze_p, object_p = self.sensors
        mocap = observe_hand(rng, hand_W, mocap_p)
        mean, sd, lo, hi = config.gaze_lead
        lead = float(np.clip(rng.normal(mean, sd), lo, hi))
        frames = np.arange(N_SAMPLES) / SAMPLE_RATE
        fixations = [
            (0.0, *self.box_point),
            (onset - lead, *cubes_W[target]),
            (onset + person.duration, *self.box_point),
        ]
        points, ids = fixation_schedule(frames, fixations)
        gaze = gaze_rays(rng, self.eyes(result.q), points, ids, gaze_p)
        detected, confidence = detect_objects(rng, cubes_W, object_p)
        return ReachRecord(
            layout, target, detected, confidence, mocap, gaze, onset, person.duration
        )


# -------------------------------------------------------------------------- estimation


def _softmax(lw: np.ndarray) -> np.ndarray:
    w = np.exp(lw - lw.max())
    return w / w.sum()


def _last_valid(frames: np.ndarray, upto: int) -> int | None:
    ok = np.flatnonzero(np.all(np.isfinite(frames[: upto + 1]), axis=1))
    return int(ok[-1]) if len(ok) else None


def nearest_hand(mocap, upto, cubes) -> int:
    """The cube nearest (x-y) the last valid hand frame up to ``upto``."""
    k = _last_valid(mocap, upto)
    hand = mocap[k] if k is not None else np.nanmean(mocap, axis=0)
    return int(np.argmin(np.sum((cubes[:, :2] - hand[:2]) ** 2, axis=1)))


def velocity_ray(mocap, upto, cubes, span: int, rate: float, speed_floor: float) -> int:
    """The cube nearest (x-y) the ray along the hand's recent velocity (see module doc)."""
    k = _last_valid(mocap, upto)
    if k is None:
        return nearest_hand(mocap, upto, cubes)
    ok = np.flatnonzero(np.all(np.isfinite(mocap[: k - span + 1]), axis=1)) if k >= span else []
    if len(ok) == 0:
        return nearest_hand(mocap, upto, cubes)
    j = int(ok[-1])
    v = (mocap[k, :2] - mocap[j, :2]) * rate / (k - j)
    speed = float(np.linalg.norm(v))
    if speed < speed_floor:
        return nearest_hand(mocap, upto, cubes)
    u = v / speed
    rel = cubes[:, :2] - mocap[k, :2]
    along = rel @ u
    ahead = along > 0
    if not ahead.any():
        return nearest_hand(mocap, upto, cubes)
    perp = np.abs(rel @ np.array([-u[1], u[0]]))
    perp[~ahead] = np.inf
    return int(np.argmin(perp))


def _one_hot(i: int, m: int) -> np.ndarray:
    p = np.zeros(m)
    p[i] = 1.0
    return p


class _Estimator:
    """The scenario's estimator loop (:class:`systems.reach_tracker.ReachTracker`, as the
    simulation runs it), the priors and the baselines, applied to recorded reaches (``abc``: the
    scenario's grid ABC, if made already)."""

    def __init__(self, scenario, config: EvaluationConfig, abc=None):
        est = scenario.estimator
        self.config = config
        self.tracker = reach_tracker_for(scenario, abc)
        self.abc = self.tracker.abc
        self.rate = self.tracker.rate
        self.radius = float(est.object_radius)
        self.cells = self.abc.cells
        self.prior_params = prior_params(scenario)
        self.human_pose = person_pose(scenario)
        self.table_half = table_half(scenario)
        self.z = float(self.cells[0, 2])

    def priors(self, record: ReachRecord, frame: int) -> dict[str, np.ndarray | None]:
        """Log-weights over the cells of each prior at ``frame`` (None: no prior)."""
        p = self.prior_params
        times = np.arange(len(record.gaze)) / self.rate
        rays = record.gaze[in_gaze_window(times, frame / self.rate, p.gaze_window)]
        gaze = gaze_prior(
            rays[:, :3], rays[:, 3:], self.z, self.table_half, p.gaze_gain, p.gaze_floor_angle
        )
        objects = object_prior(record.cubes, self.z, p.object_size, record.confidence)
        prox = proximity_prior(self.human_pose, self.z, p.proximity_cov, p.proximity_offset)
        mixture = make_mixture(
            p,
            self.z,
            self.human_pose,
            rays[:, :3],
            rays[:, 3:],
            record.cubes,
            record.confidence,
            self.table_half,
        )
        return {
            "proximity": grid_log_weights(prox, self.cells),
            "gaze": None if gaze is None else grid_log_weights(gaze, self.cells),
            "objects": grid_log_weights(objects, self.cells),
            "mixture": grid_log_weights(mixture, self.cells),
            None: None,
        }

    def track(self, record: ReachRecord, frames) -> dict[int, TrackerState]:
        """The tracker's state after each of ``frames`` (the mocap frames fed up to each)."""
        wanted = set(frames)
        states = self.tracker.run(record.mocap[: max(frames) + 1])
        return {k: s for k, s in enumerate(states) if k in wanted}

    def posteriors(self, record: ReachRecord, frames, prior="mixture") -> list[Posterior]:
        """The posterior at each of ``frames`` with one prior (a :data:`PRIOR_OF` value)."""
        states = self.track(record, frames)
        return [self.tracker.posterior(states[f], self.priors(record, f)[prior]) for f in frames]

    def run(self, record: ReachRecord) -> dict[str, np.ndarray]:
        """Per method: ``(fractions, cubes)`` probabilities for one reach."""
        cfg = self.config
        m = len(record.cubes)
        frames = [
            min(
                int(math.floor((record.onset_time + f * record.duration) * self.rate + 1e-9)),
                len(record.mocap) - 1,
            )
            for f in cfg.fractions
        ]
        states = self.track(record, frames)
        out = {name: np.zeros((len(frames), m)) for name in METHODS}
        for i, frame in enumerate(frames):
            priors = self.priors(record, frame)
            for name, prior in PRIOR_OF.items():
                post = self.tracker.posterior(states[frame], priors[prior])
                out[name][i] = cube_probabilities(
                    post.weights, self.cells, record.cubes, self.radius, post.map_target
                )
            g = priors["gaze"]
            out["gaze_alone"][i] = (
                np.full(m, 1.0 / m)
                if g is None
                else cube_probabilities(_softmax(g), self.cells, record.cubes, self.radius)
            )
            out["nearest_hand"][i] = _one_hot(nearest_hand(record.mocap, frame, record.cubes), m)
            out["velocity_ray"][i] = _one_hot(
                velocity_ray(
                    record.mocap, frame, record.cubes, cfg.velocity_span, self.rate, cfg.speed_floor
                ),
                m,
            )
        return out


# ------------------------------------------------------------------------------ metrics


@dc.dataclass
class EvaluationResult:
    """Per-reach scores and the summary rows."""

    config: EvaluationConfig
    layouts: np.ndarray  # (R,) layout of each reach
    top1: dict[str, np.ndarray]  # method -> (R, F) 0/1
    p_true: dict[str, np.ndarray]  # method -> (R, F)
    brier: dict[str, np.ndarray]  # method -> (R, F)
    rows: list[dict]

    def value(self, method: str, fraction: float, metric: str = "top1") -> float:
        for r in self.rows:
            if r["method"] == method and r["fraction"] == f"{fraction:.2f}":
                return float(r[metric])
        raise KeyError((method, fraction))


def _cluster_bootstrap(values: np.ndarray, layouts: np.ndarray, n: int, seed: int):
    """(lo, hi) 95 % interval of the mean of ``values`` ``(R, ...)``, resampling layouts."""
    ids = np.unique(layouts)
    groups = [np.flatnonzero(layouts == i) for i in ids]
    sums = np.stack([values[g].sum(axis=0) for g in groups])
    counts = np.array([len(g) for g in groups], dtype=float)
    rng = np.random.default_rng([seed, 977])
    pick = rng.integers(len(ids), size=(n, len(ids)))
    means = sums[pick].sum(axis=1) / counts[pick].sum(axis=1).reshape(-1, *([1] * (sums.ndim - 1)))
    return np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def summarise(config, layouts, top1, p_true, brier) -> list[dict]:
    """CSV rows: each method x fraction, then the paired comparisons."""
    rows = []
    fr = np.asarray(config.fractions)
    for method in METHODS:
        lo, hi = _cluster_bootstrap(top1[method], layouts, config.bootstrap, config.seed_offset)
        for i, f in enumerate(fr):
            rows.append(
                {
                    "method": method,
                    "fraction": f"{f:.2f}",
                    "top1": float(top1[method][:, i].mean()),
                    "top1_lo": float(lo[i]),
                    "top1_hi": float(hi[i]),
                    "p_true": float(p_true[method][:, i].mean()),
                    "brier": float(brier[method][:, i].mean()),
                    "reaches": len(layouts),
                }
            )
    band = (fr >= SUMMARY_RANGE[0] - 1e-9) & (fr <= SUMMARY_RANGE[1] + 1e-9)
    for a, b in COMPARISONS:
        d = top1[a] - top1[b]
        dp = p_true[a] - p_true[b]
        db = brier[a] - brier[b]
        lo, hi = _cluster_bootstrap(d, layouts, config.bootstrap, config.seed_offset)
        for i, f in enumerate(fr):
            rows.append(
                {
                    "method": f"{a} - {b}",
                    "fraction": f"{f:.2f}",
                    "top1": float(d[:, i].mean()),
                    "top1_lo": float(lo[i]),
                    "top1_hi": float(hi[i]),
                    "p_true": float(dp[:, i].mean()),
                    "brier": float(db[:, i].mean()),
                    "reaches": len(layouts),
                }
            )
        mean_d = d[:, band].mean(axis=1)
        lo, hi = _cluster_bootstrap(mean_d, layouts, config.bootstrap, config.seed_offset)
        rows.append(
            {
                "method": f"{a} - {b}",
                "fraction": f"{SUMMARY_RANGE[0]:.2f}-{SUMMARY_RANGE[1]:.2f}",
                "top1": float(mean_d.mean()),
                "top1_lo": float(lo),
                "top1_hi": float(hi),
                "p_true": float(dp[:, band].mean()),
                "brier": float(db[:, band].mean()),
                "reaches": len(layouts),
            }
        )
    return rows


CSV_FIELDS = ("method", "fraction", "top1", "top1_lo", "top1_hi", "p_true", "brier", "reaches")


def format_table(result: EvaluationResult, metric: str = "top1") -> str:
    """A text table: one line per method, one column per fraction (percent for top-1)."""
    fr = result.config.fractions
    scale = 100.0 if metric == "top1" else 1.0
    lines = [f"{metric:<14}" + "".join(f"{100 * f:>7.0f}%" for f in fr)]
    for m in METHODS:
        lines.append(
            f"{m:<14}" + "".join(f"{scale * result.value(m, f, metric):>8.1f}" for f in fr)
        )
    return "\n".join(lines)


def write_csv(rows: list[dict], path) -> None:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})


def plot(result: EvaluationResult, path) -> None:
    """Top-1 accuracy against the fraction of the reach observed, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fr = np.asarray(result.config.fractions) * 100
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    styles = {
        "abc_mixture": ("C0", "-", 1.8),
        "abc_gaze": ("C1", "-", 3.0),
        "abc_objects": ("C2", "-", 1.4),
        "abc_proximity": ("C4", "-", 1.2),
        "abc_uniform": ("C7", "-", 1.0),
        "gaze_alone": ("C1", "--", 1.4),
        "velocity_ray": ("C3", "--", 1.4),
        "nearest_hand": ("k", ":", 1.4),
    }
    for method in METHODS:
        color, ls, lw = styles[method]
        y = [result.value(method, f / 100) * 100 for f in fr]
        z = 3 if method == "abc_mixture" else 2
        ax.plot(fr, y, ls, color=color, lw=lw, marker="o", ms=3, label=method, zorder=z)
    lo = [100 * r["top1_lo"] for r in result.rows if r["method"] == "abc_mixture"]
    hi = [100 * r["top1_hi"] for r in result.rows if r["method"] == "abc_mixture"]
    ax.fill_between(fr, lo, hi, color="C0", alpha=0.15, lw=0)
    ax.set_xlabel("reach observed (% of its duration)")
    ax.set_ylabel("top-1 accuracy (%)")
    n = len(np.unique(result.layouts))
    ax.set_title(f"Reach-target prediction, {len(result.layouts)} reaches on {n} layouts")
    ax.set_ylim(0, 101)
    ax.set_xlim(fr[0] - 2, fr[-1] + 2)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, ncol=2)
    fig.tight_layout()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=path.suffix) as tmp:
        fig.savefig(tmp, dpi=130, format=path.suffix[1:] or "png")
    plt.close(fig)


# ----------------------------------------------------------------------------- runner


def simulate_layout(scenario, layout_index: int, config: EvaluationConfig) -> list[ReachRecord]:
    """The observed reaches (one per cube) of one layout."""
    sim = _Simulator(scenario)
    return _layout_records(sim, scenario, layout_index, config)


def _layout_records(sim, scenario, layout_index, config):
    seed = config.seed_offset + layout_index
    s = dc.replace(scenario, seed=seed)
    rows = cube_layout(s)
    cubes = np.column_stack([rows[:, :2], np.full(len(rows), sim.z)])
    return [sim.reach(layout_index, seed, cubes, i, config) for i in range(len(cubes))]


_worker: dict = {}


def _score_layout(job) -> tuple[int, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """(layout, method -> (top1, p_true, brier) each (16, F)) for one layout."""
    text, config, i = job
    key = text, config
    if _worker.get("key") != key:
        scenario = yaml_load_typed(schema=Scenario, data=text)
        _worker.update(key=key, sim=_Simulator(scenario), est=_Estimator(scenario, config))
    sim, est = _worker["sim"], _worker["est"]
    scenario = sim.scenario
    out = {m: ([], [], []) for m in METHODS}
    for record in _layout_records(sim, scenario, i, config):
        probs = est.run(record)
        y = _one_hot(record.target, len(record.cubes))
        for m, p in probs.items():
            out[m][0].append(np.argmax(p, axis=1) == record.target)
            out[m][1].append(p[:, record.target])
            out[m][2].append(np.sum((p - y[None]) ** 2, axis=1))
    return i, {m: tuple(np.asarray(a, dtype=float) for a in v) for m, v in out.items()}


def evaluate_intent(
    scenario,
    config: EvaluationConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> EvaluationResult:
    """Runs the evaluation (about 3 s of CPU per layout) and summarises it.

    ``workers`` > 1 spreads the layouts over processes; the result does not depend on it.
    """
    config = config or EvaluationConfig()
    if config.layouts < 1:
        raise ValueError(f"layouts must be at least 1, got {config.layouts}")
    text = yaml_dump_typed(scenario)  # Drake's configs do not pickle; YAML does
    jobs = [(text, config, i) for i in range(config.layouts)]
    per_layout: dict[int, dict] = {}
    pool = None
    if workers > 1 and len(jobs) > 1:
        pool = multiprocessing.get_context("spawn").Pool(min(workers, len(jobs)))
        results = pool.imap_unordered(_score_layout, jobs)
    else:
        results = map(_score_layout, jobs)
    try:
        for i, scores in results:
            per_layout[i] = scores
            if progress:
                progress(len(per_layout), config.layouts)
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
    order = sorted(per_layout)
    layouts = np.concatenate([np.full(len(per_layout[i][METHODS[0]][0]), i) for i in order])
    top1, p_true, brier = {}, {}, {}
    for m in METHODS:
        top1[m] = np.concatenate([per_layout[i][m][0] for i in order])
        p_true[m] = np.concatenate([per_layout[i][m][1] for i in order])
        brier[m] = np.concatenate([per_layout[i][m][2] for i in order])
    rows = summarise(config, layouts, top1, p_true, brier)
    return EvaluationResult(config, layouts, top1, p_true, brier, rows)


def checks(result: EvaluationResult) -> list[tuple[str, bool, str]]:
    """The evaluation's acceptance figures: (name, passed, detail)."""
    v = result.value
    fractions = result.config.fractions
    lo, hi = SUMMARY_RANGE
    band = [f for f in fractions if lo - 1e-9 <= f <= hi + 1e-9]
    out = []
    for f, need in ((0.5, 0.8), (0.75, 0.9)):
        if f in fractions:
            got = v("abc_mixture", f)
            out.append((f"mixture top-1 >= {need:.0%} at {f:.0%}", got >= need, f"{got:.1%}"))
    margins = [v("abc_mixture", f) - max(v("velocity_ray", f), v("nearest_hand", f)) for f in band]
    if margins:
        out.append(
            (
                f"mixture beats both motion baselines {lo:.0%}-{hi:.0%}",
                min(margins) > 0,
                f"smallest margin {100 * min(margins):+.1f} points",
            )
        )
    worst = min(v("abc_mixture", f) - v("gaze_alone", f) for f in fractions)
    out.append(
        ("mixture never > 2 points below gaze alone", worst >= -0.02, f"worst {100 * worst:+.1f}")
    )
    rows = [
        r
        for r in result.rows
        if r["method"] == "abc_objects - velocity_ray" and r["fraction"].count("-") == 1
    ]
    if rows:
        r = rows[0]
        out.append(
            (
                f"objects-prior ABC >= velocity baseline - 3 points ({lo:.0%}-{hi:.0%})",
                r["top1"] >= -0.03,
                f"{100 * r['top1']:+.1f} points, 95 % CI "
                f"[{100 * r['top1_lo']:+.1f}, {100 * r['top1_hi']:+.1f}]",
            )
        )
    return out
