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
  cube detections with +-5 mm noise and a confidence, once per reach. Gaze from the eye (the
  model's ``gaze_origin``): where the person looks comes from the simulated person's own model
  (:func:`systems.gaze_behaviour.reach_fixations`: the box before, look-ahead and decision
  glances at other cubes, the target fixation leading the hand, a glance at a robot tool above
  the target's nearest neighbour, or no target fixation), and the ray from the tracker
  (:class:`systems.gaze_tracker.GazeTrackerCore`; a layout is one recording, its reaches 3.6 s
  apart). Each **gaze setting** (:data:`GAZE_SETTINGS`) observes the same reaches: ``none`` (no
  gaze), ``head`` (head pose only), ``eye`` (the head-mounted eye tracker), both with the
  scenario's realistic person and tracker, and ``ideal`` (gaze on the target from ``lead`` s
  before the onset, 2-3 degree bias per fixation, 1 degree Gaussian noise: an oracle, for
  comparison). The motion and detections do not depend on the setting.
* **Estimator**: the scenario's grid ABC (:class:`systems.grid_abc.GridAbc`) run on the mocap
  frames by the simulation's own loop (:class:`systems.reach_tracker.ReachTracker`: onset,
  first inference, replay, running sums), with the priors' gaze window of
  :func:`systems.priors.in_gaze_window`; before the onset is detected the posterior is the
  prior. Per-cube probabilities (:func:`systems.posterior.cube_probabilities`): each cell's
  mass to the nearest detected cube within the object radius, renormalised over the cubes
  (when no cube has mass: all on the cube nearest the MAP cell).
* **Methods**: the ABC with each prior alone (``abc_proximity``, ``abc_gaze``,
  ``abc_objects``), with none (``abc_uniform``, motion alone) and with the mixture
  (``abc_mixture``, the fused posterior); the methods that read gaze are scored once per gaze
  setting (``abc_mixture:eye``, ...); the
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
    gaze_behaviour,
    gaze_params,
    mocap_params,
    object_params,
    person_pose,
    prior_params,
    reach_tracker_for,
    table_half,
)
from diagrams.calibration import calibration_columns
from diagrams.layout import cube_layout, human_base_pose
from diagrams.outputs import atomic_path, save_figure
from diagrams.reach_families import draw as draw_family
from diagrams.scenario import Scenario
from models import human_model
from systems.gaze_behaviour import GazeBehaviour, reach_fixations
from systems.gaze_tracker import GazeTrackerCore, TrackerParams
from systems.human_arm_generator import N_SAMPLES, SAMPLE_RATE, HumanArmCore
from systems.npe_posterior import load_npe
from systems.perception import detect_objects, fixation_schedule, observe_hand
from systems.posterior import Posterior, cube_probabilities
from systems.priors import (
    gaze_prior_of,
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
_STREAM, _GAZE_STREAM, _TRACKER_STREAM = 61, 62, 63
GAZE_SETTINGS = ("none", "head", "eye", "ideal")
RECORDING_PACE = 3.6  # s between a layout's reaches in its gaze recording (57 s / 16 cubes)
GAZE_METHODS = ("abc_mixture", "abc_gaze", "gaze_alone")  # scored once per gaze setting
MOTION_METHODS = ("abc_objects", "abc_proximity", "abc_uniform", "velocity_ray", "nearest_hand")
PRIOR_OF = {
    "abc_mixture": "mixture",
    "abc_gaze": "gaze",
    "abc_objects": "objects",
    "abc_proximity": "proximity",
    "abc_uniform": None,
}


def methods_for(settings=GAZE_SETTINGS) -> tuple[str, ...]:
    """Every method name: the gaze methods per setting (``abc_mixture:eye``), then motion's."""
    return tuple(f"{m}:{s}" for s in settings for m in GAZE_METHODS) + MOTION_METHODS


def comparisons_for(settings=GAZE_SETTINGS) -> tuple[tuple[str, str], ...]:
    """The paired comparisons: the fused posterior against each baseline, per setting."""
    out = []
    for s in settings:
        out += [(f"abc_mixture:{s}", b) for b in ("velocity_ray", "abc_uniform")]
        if s != "none":
            out.append((f"abc_mixture:{s}", f"gaze_alone:{s}"))
    return (*out, ("abc_objects", "velocity_ray"))


METHODS = methods_for()
COMPARISONS = comparisons_for()


@dc.dataclass(frozen=True)
class EvaluationConfig:
    """What :func:`evaluate_intent` runs."""

    layouts: int = 50
    seed_offset: int = DEFAULT_SEED_OFFSET
    fractions: tuple[float, ...] = FRACTIONS
    gaze_settings: tuple[str, ...] = GAZE_SETTINGS
    cubes: int = 16  # candidates per reach (the chance line of the plot)
    speed_floor: float = 0.05  # m/s: below it the velocity baseline uses the hand position
    velocity_span: int = 3  # frames over which the baseline's velocity is measured
    bootstrap: int = BOOTSTRAP
    family: str = "person"  # the reach family (diagrams.reach_families.FAMILIES)
    npe: str | None = None  # folder of the NPE's weights: adds the method ``npe``


def methods_of(config: EvaluationConfig) -> tuple[str, ...]:
    """The methods an evaluation scores: :func:`methods_for` its gaze settings, and ``npe``
    with an NPE folder."""
    return methods_for(config.gaze_settings) + (("npe",) if config.npe else ())


# ----------------------------------------------------------------------------- one reach


@dc.dataclass
class ReachRecord:
    """One simulated and observed reach (world frame)."""

    layout: int
    target: int  # index of the true cube
    cubes: np.ndarray  # (m, 3) detected centres
    confidence: np.ndarray  # (m,)
    mocap: np.ndarray  # (90, 3) frames, NaN: dropout
    gaze: np.ndarray  # (90, 6) rays of the scenario's own tracker, NaN: dropout
    onset_time: float  # s, the true onset (frame time base: frame k at k / rate s)
    duration: float  # s, the true reach duration
    gazes: dict = dc.field(default_factory=dict)  # gaze setting -> (90, 6) rays (none: absent)


class _Simulator:
    """The person, the arm and the sensors for one scenario (reused across layouts)."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.core = HumanArmCore(scenario.human.height, hand=scenario.human.hand)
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
        self.sensors = mocap_params(scenario), object_params(scenario)
        self.home_W = self.home_B @ self.R.T + self.p
        self.choice_scale = float(scenario.human.choice_scale)
        self.robot_near = float(scenario.human.gaze_robot_near)
        self.gaze_models = gaze_models(scenario)

    def tracker(self, seed: int, setting: str) -> GazeTrackerCore:
        """The gaze recording of one layout under one setting."""
        return GazeTrackerCore(
            [seed, _TRACKER_STREAM, GAZE_SETTINGS.index(setting)], self.gaze_models[setting][1]
        )

    def eyes(self, q) -> np.ndarray:
        out = np.empty((len(q), 3))
        for i, qi in enumerate(q):
            self.core.plant.SetPositions(self._ctx, qi)
            out[i] = self._gaze.CalcPoseInWorld(self._ctx).translation()
        return out @ self.R.T + self.p

    def reach(self, layout: int, seed: int, cubes_W: np.ndarray, target: int, config, trackers):
        rng = np.random.default_rng([seed, _STREAM, target])
        aim_B = (cubes_W[target] - self.p) @ self.R
        person = draw_family(config.family, rng, self.home_B, aim_B)
        onset = REST + rng.uniform(0.0, 1.0 / SAMPLE_RATE)
        sub = self.core.params.substeps
        times = np.arange((N_SAMPLES - 1) * sub + 1) / (SAMPLE_RATE * sub)
        x_des, v_ff = person.reference(times - onset)
        result = self.core.reach(x_des=x_des, v_ff=v_ff, q0=self.q_home)
        hand_W = result.hand @ self.R.T + self.p
        mocap_p, object_p = self.sensors
        mocap = observe_hand(rng, hand_W, mocap_p)
        detected, confidence = detect_objects(rng, cubes_W, object_p)
        eyes = self.eyes(result.q)
        gazes = {
            s: self.gaze(seed, cubes_W, target, onset, person.duration, eyes, trackers[s], s)
            for s in config.gaze_settings
            if s != "none"
        }
        own = gazes.get(self.scenario.perception.gaze_tracker)
        if own is None:
            own = self.gaze(seed, cubes_W, target, onset, person.duration, eyes, None, "eye")
        return ReachRecord(
            layout, target, detected, confidence, mocap, own, onset, person.duration, gazes
        )

    def gaze(self, seed, cubes_W, target, onset, duration, eyes, tracker, setting) -> np.ndarray:
        """(90, 6) rays of one reach under one gaze setting: the person's fixations (the same
        draws in every setting), seen by the setting's tracker."""
        behaviour, params = self.gaze_models[setting]
        tracker = tracker or GazeTrackerCore([seed, _TRACKER_STREAM, 99], params)
        rng = np.random.default_rng([seed, _GAZE_STREAM, target])
        others = np.delete(np.arange(len(cubes_W)), target)
        d_home = np.linalg.norm(cubes_W[others, :2] - self.home_W[:2], axis=1)
        weights = np.exp(-(d_home - d_home.min()) / self.choice_scale)
        near = others[np.argmin(np.linalg.norm(cubes_W[others] - cubes_W[target], axis=1))]
        robot = cubes_W[near] + np.array([0.0, 0.0, 0.15])  # the tool over the neighbour
        plan = reach_fixations(
            rng, behaviour, cubes_W[target], self.box_point, self.box_point, duration,
            cubes_W[others], weights, robot,
        )  # fmt: skip
        frames = np.arange(N_SAMPLES)
        t = frames / SAMPLE_RATE
        points, ids = fixation_schedule(t, plan.absolute(onset))
        k0 = target * N_SAMPLES
        return tracker.rays(
            k0 + frames, target * RECORDING_PACE + t, eyes, points, target * 100 + ids
        )


def with_tracker(scenario, kind: str):
    """The scenario with another gaze sensor kind (``perception.gaze_tracker``)."""
    return dc.replace(scenario, perception=dc.replace(scenario.perception, gaze_tracker=kind))


def gaze_models(scenario) -> dict[str, tuple[GazeBehaviour, TrackerParams]]:
    """Gaze setting -> (the person's gaze behaviour, the tracker) for the scenario."""
    behaviour, tracker = gaze_behaviour(scenario), gaze_params(scenario)
    return {
        "none": (behaviour, tracker),
        "head": (behaviour, dc.replace(tracker, kind="head")),
        "eye": (behaviour, dc.replace(tracker, kind="eye")),
        "ideal": (GazeBehaviour.ideal(behaviour.lead), TrackerParams.ideal()),
    }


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
        # Per gaze setting: the prior as the scenario would set it for that sensor.
        self.setting_params = {
            g: prior_params(with_tracker(scenario, "head" if g == "head" else "eye"))
            for g in GAZE_SETTINGS
        }
        self.human_pose = person_pose(scenario)
        self.table_half = table_half(scenario)
        self.z = float(self.cells[0, 2])
        self.npe = load_npe(config.npe) if config.npe else None
        self.X_W_base = human_base_pose(scenario)

    def priors(
        self, record: ReachRecord, frame: int, rays=None, setting=None
    ) -> dict[str, np.ndarray | None]:
        """Log-weights over the cells of each prior at ``frame`` (None: no prior) from the gaze
        ``rays`` (90, 6) of a gaze ``setting`` (None: the record's own rays and the scenario's
        prior; an empty array: no gaze)."""
        p = self.setting_params[setting] if setting is not None else self.prior_params
        rays = record.gaze if rays is None else rays
        now = frame / self.rate
        times = np.arange(len(rays)) / self.rate
        keep = in_gaze_window(times, now, p.gaze_window) & np.isfinite(rays).all(axis=1)
        recent, ages = rays[keep], now - times[keep]
        origins, directions = (recent[:, :3], recent[:, 3:]) if len(recent) else (None, None)
        gaze = None
        if origins is not None:
            gaze = gaze_prior_of(p, origins, directions, self.z, self.table_half, ages)
        objects = object_prior(record.cubes, self.z, p.object_size, record.confidence)
        prox = proximity_prior(self.human_pose, self.z, p.proximity_cov, p.proximity_offset)
        mixture = make_mixture(
            p,
            self.z,
            self.human_pose,
            origins,
            directions,
            record.cubes,
            record.confidence,
            self.table_half,
            ages,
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

    def frames(self, record: ReachRecord) -> list[int]:
        """The last mocap frame seen at each of the configuration's fractions."""
        return [
            min(
                int(math.floor((record.onset_time + f * record.duration) * self.rate + 1e-9)),
                len(record.mocap) - 1,
            )
            for f in self.config.fractions
        ]

    def run(self, record: ReachRecord) -> dict[str, np.ndarray]:
        """Per method (:func:`methods_for` the configuration's settings): ``(fractions, cubes)``
        probabilities for one reach."""
        return self._run(record, self.config)

    def _probabilities(self, record, state, lw) -> np.ndarray:
        post = self.tracker.posterior(state, lw)
        return cube_probabilities(
            post.weights, self.cells, record.cubes, self.radius, post.map_target
        )

    def _run(self, record: ReachRecord, cfg) -> dict[str, np.ndarray]:
        m = len(record.cubes)
        frames = self.frames(record)
        states = self.track(record, frames)
        out = {name: np.zeros((len(frames), m)) for name in methods_of(cfg)}
        no_gaze = np.zeros((0, 6))
        for i, frame in enumerate(frames):
            if self.npe is not None:
                out["npe"][i] = self.npe.state_probabilities(
                    states[frame], record.mocap, frame, self.rate, record.cubes, self.X_W_base,
                    self.abc.mirror,
                )  # fmt: skip
            for setting in cfg.gaze_settings:
                rays = record.gazes.get(setting, no_gaze) if setting != "none" else no_gaze
                priors = self.priors(record, frame, rays, setting)
                for name in ("abc_mixture", "abc_gaze"):
                    out[f"{name}:{setting}"][i] = self._probabilities(
                        record, states[frame], priors[PRIOR_OF[name]]
                    )
                g = priors["gaze"]
                out[f"gaze_alone:{setting}"][i] = (
                    np.full(m, 1.0 / m)
                    if g is None
                    else cube_probabilities(_softmax(g), self.cells, record.cubes, self.radius)
                )
            for name in ("abc_objects", "abc_proximity", "abc_uniform"):
                out[name][i] = self._probabilities(record, states[frame], priors[PRIOR_OF[name]])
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
    probs: dict[str, np.ndarray] | None = None  # method -> (R, F, cubes)
    targets: np.ndarray | None = None  # (R,) the true cube of each reach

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


def _row(method, fraction, reaches, values, intervals) -> dict:
    row = {"method": method, "fraction": fraction}
    for metric in ("top1", "p_true", "brier"):
        lo, hi = intervals[metric]
        row.update({metric: values[metric], f"{metric}_lo": lo, f"{metric}_hi": hi})
    row["reaches"] = reaches
    return row


def summarise(config, layouts, top1, p_true, brier) -> list[dict]:
    """CSV rows: each method x fraction, then the paired comparisons (each metric with its
    95 % interval over layouts)."""
    rows = []
    fr = np.asarray(config.fractions)
    n = len(layouts)

    def intervals(arrays):
        return {
            k: _cluster_bootstrap(v, layouts, config.bootstrap, config.seed_offset)
            for k, v in arrays.items()
        }

    for method in methods_of(config):
        arrays = {"top1": top1[method], "p_true": p_true[method], "brier": brier[method]}
        ci = intervals(arrays)
        for i, f in enumerate(fr):
            values = {k: float(v[:, i].mean()) for k, v in arrays.items()}
            at = {k: (float(lo[i]), float(hi[i])) for k, (lo, hi) in ci.items()}
            rows.append(_row(method, f"{f:.2f}", n, values, at))
    band = (fr >= SUMMARY_RANGE[0] - 1e-9) & (fr <= SUMMARY_RANGE[1] + 1e-9)
    for a, b in comparisons_for(config.gaze_settings):
        arrays = {"top1": top1[a] - top1[b], "p_true": p_true[a] - p_true[b]}
        arrays["brier"] = brier[a] - brier[b]
        ci = intervals(arrays)
        for i, f in enumerate(fr):
            values = {k: float(v[:, i].mean()) for k, v in arrays.items()}
            at = {k: (float(lo[i]), float(hi[i])) for k, (lo, hi) in ci.items()}
            rows.append(_row(f"{a} - {b}", f"{f:.2f}", n, values, at))
        means = {k: v[:, band].mean(axis=1) for k, v in arrays.items()}
        ci = intervals(means)
        values = {k: float(v.mean()) for k, v in means.items()}
        at = {k: (float(lo), float(hi)) for k, (lo, hi) in ci.items()}
        rows.append(
            _row(f"{a} - {b}", f"{SUMMARY_RANGE[0]:.2f}-{SUMMARY_RANGE[1]:.2f}", n, values, at)
        )
    return rows


CALIBRATION_FIELDS = ("ece", "ece_lo", "ece_hi", "ece_all", "ece_all_lo", "ece_all_hi")
CSV_FIELDS = (
    "method", "fraction", "top1", "top1_lo", "top1_hi", "p_true", "p_true_lo", "p_true_hi",
    "brier", "brier_lo", "brier_hi", "reaches", *CALIBRATION_FIELDS,
)  # fmt: skip


def add_calibration(rows, config, layouts, probs, targets) -> None:
    """Adds the calibration columns (:mod:`diagrams.calibration`) to the method rows."""
    for method, p in probs.items():
        cols = calibration_columns(p, targets, layouts, config.bootstrap, config.seed_offset)
        mine = [r for r in rows if r["method"] == method]
        for i, r in enumerate(mine):
            r.update({k: float(v[i]) for k, v in cols.items()})


def format_table(result: EvaluationResult, metric: str = "top1") -> str:
    """A text table: one line per method, one column per fraction (percent for top-1)."""
    fr = result.config.fractions
    scale = 100.0 if metric == "top1" else 1.0
    digits = 1 if metric == "top1" else 3
    lines = [f"{metric:<20}" + "".join(f"{100 * f:>7.0f}%" for f in fr)]
    for m in methods_of(result.config):
        lines.append(
            f"{m:<20}" + "".join(f"{scale * result.value(m, f, metric):>8.{digits}f}" for f in fr)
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


SETTING_LABELS = {
    "none": "no gaze",
    "head": "head pose only",
    "eye": "eye tracker",
    "ideal": "ideal gaze (oracle)",
}
SETTING_COLOURS = {"none": "#7f7f7f", "head": "#d95f02", "eye": "#1b9e77", "ideal": "#7570b3"}
SETTING_MARKERS = {"none": "o", "head": "D", "eye": "s", "ideal": "v"}


def plot(result: EvaluationResult, path) -> None:
    """Top-1 accuracy against the fraction of the reach observed: left, the fused posterior per
    gaze setting beside motion alone and the velocity ray; right (when a setting has gaze), gaze
    alone per setting; each line with its 95 % interval band, and chance (1 / cubes) dotted.
    The title names the reach family."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fr = np.asarray(result.config.fractions) * 100
    settings = result.config.gaze_settings
    cubes = int(result.config.cubes)
    by = {}
    for r in result.rows:
        by.setdefault(r["method"], []).append(r)

    def curve(ax, method, label, colour, ls="-", lw=1.8, marker="o"):
        rows = by[method]
        y = np.array([100 * float(r["top1"]) for r in rows])
        lo = np.array([100 * float(r["top1_lo"]) for r in rows])
        hi = np.array([100 * float(r["top1_hi"]) for r in rows])
        ax.fill_between(fr, lo, hi, color=colour, alpha=0.18, lw=0)
        ax.plot(fr, y, ls, color=colour, lw=lw, marker=marker, ms=3.5, label=label)

    gazed = [s for s in settings if s != "none"]
    if gazed:
        fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    else:  # a family scored without gaze: no gaze-alone panel
        fig, left = plt.subplots(1, 1, figsize=(6.5, 4.6))
        right = None
    for s in settings:
        label, colour, marker = (
            f"fused, {SETTING_LABELS[s]}",
            SETTING_COLOURS[s],
            SETTING_MARKERS[s],
        )
        curve(left, f"abc_mixture:{s}", label, colour, "-", 1.8, marker)
    curve(left, "abc_uniform", "motion alone (no prior)", "k", "-", 1.4, "x")
    curve(left, "velocity_ray", "velocity ray (baseline)", "k", "--", 1.2, "^")
    if "npe" in by:
        curve(left, "npe", "neural posterior (NPE), motion alone", "C5", "-.", 1.4, "*")
    for s in gazed:
        label, colour = f"gaze alone, {SETTING_LABELS[s]}", SETTING_COLOURS[s]
        curve(right, f"gaze_alone:{s}", label, colour, "-", 1.8, SETTING_MARKERS[s])
    n = len(np.unique(result.layouts))
    panels = [(left, "Fused posterior (motion + priors) and motion alone")]
    if right is not None:
        panels.append((right, "Gaze alone (no motion)"))
    for ax, title in panels:
        ax.axhline(100.0 / cubes, color="0.3", ls=":", lw=1.2, label=f"chance (1/{cubes})")
        ax.set_xlabel("reach observed (% of its duration)")
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, 101)
        ax.set_xlim(fr[0] - 2, fr[-1] + 2)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    left.set_ylabel("top-1 accuracy (%), 95 % interval shaded")
    family = result.config.family
    fig.suptitle(
        f"Reach-target prediction, {family} family, {len(result.layouts)} reaches on {n} layouts",
        fontsize=11,
    )
    fig.tight_layout()
    save_figure(fig, path, dpi=130)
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
    trackers = {g: sim.tracker(seed, g) for g in config.gaze_settings if g != "none"}
    return [sim.reach(layout_index, seed, cubes, i, config, trackers) for i in range(len(cubes))]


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
    out = {m: ([], [], [], [], []) for m in methods_of(config)}
    for record in _layout_records(sim, scenario, i, config):
        probs = est.run(record)
        y = _one_hot(record.target, len(record.cubes))
        for m, p in probs.items():
            out[m][0].append(np.argmax(p, axis=1) == record.target)
            out[m][1].append(p[:, record.target])
            out[m][2].append(np.sum((p - y[None]) ** 2, axis=1))
            out[m][3].append(p)
            out[m][4].append(record.target)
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
    names = methods_of(config)
    layouts = np.concatenate([np.full(len(per_layout[i][names[0]][0]), i) for i in order])
    top1, p_true, brier, probs = {}, {}, {}, {}
    for m in names:
        top1[m] = np.concatenate([per_layout[i][m][0] for i in order])
        p_true[m] = np.concatenate([per_layout[i][m][1] for i in order])
        brier[m] = np.concatenate([per_layout[i][m][2] for i in order])
        probs[m] = np.concatenate([per_layout[i][m][3] for i in order])
    targets = np.concatenate([per_layout[i][names[0]][4] for i in order]).astype(int)
    rows = summarise(config, layouts, top1, p_true, brier)
    add_calibration(rows, config, layouts, probs, targets)
    return EvaluationResult(config, layouts, top1, p_true, brier, rows, probs, targets)


def checks(result: EvaluationResult) -> list[tuple[str, bool, str]]:
    """The evaluation's acceptance figures: (name, passed, detail)."""
    v = result.value
    fractions = result.config.fractions
    settings = result.config.gaze_settings
    out = []
    own = "eye" if "eye" in settings else settings[0]
    for f, need in ((0.5, 0.8), (0.75, 0.9)):
        if f in fractions:
            got = v(f"abc_mixture:{own}", f)
            out.append((f"fused ({own}) top-1 >= {need:.0%} at {f:.0%}", got >= need, f"{got:.1%}"))
    if 0.3 in fractions:
        for s in ("eye", "head"):
            if s not in settings:
                continue
            others = {
                "gaze alone": v(f"gaze_alone:{s}", 0.3),
                "motion alone": v("abc_uniform", 0.3),
                "velocity ray": v("velocity_ray", 0.3),
            }
            best = max(others, key=others.get)
            got = v(f"abc_mixture:{s}", 0.3)
            out.append(
                (
                    f"fused ({s}) >= best single cue + 5 points at 30 %",
                    got >= others[best] + 0.05,
                    f"{got:.1%} vs {best} {others[best]:.1%}",
                )
            )
        if "eye" in settings:
            g = [
                r
                for r in result.rows
                if r["method"] == "gaze_alone:eye" and r["fraction"] == "0.30"
            ]
            r = g[0]
            out.append(
                (
                    "gaze alone (eye) below 97 % at 30 % (not an oracle)",
                    r["top1"] < 0.97,
                    f"{r['top1']:.1%} [{r['top1_lo']:.1%}, {r['top1_hi']:.1%}]",
                )
            )
    for f in (0.3, 0.5):
        if f in fractions:
            got, ray, hand = (v(m, f) for m in ("abc_uniform", "velocity_ray", "nearest_hand"))
            out.append(
                (
                    f"motion alone >= velocity ray + 15 points and >= nearest hand at {f:.0%}",
                    got >= ray + 0.15 and got >= hand,
                    f"{got:.1%} vs velocity ray {ray:.1%}, nearest hand {hand:.1%}",
                )
            )
    lo, hi = SUMMARY_RANGE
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
