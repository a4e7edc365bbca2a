"""Reach-target probabilities for recorded data (``hrc predict``).

Inputs are CSV files in the simulation's world frame (origin at the centre of the table top, z
up, +x from the person's end towards the robot's, metres and seconds):

* ``reach.csv``: ``t,x,y,z`` hand positions at the estimator's rate
  (``estimator.observation_rate_hz``, 30 Hz by default; a missing frame is a dropout) and an
  optional ``reach`` column telling several reaches apart (each reach is estimated on its own).
  Each reach must start with the hand at rest inside the surrogate card's start region.
* ``cubes.csv``: ``name,x,y,z`` the candidate objects (cube centres).
* ``gaze.csv`` (optional): ``t,ox,oy,oz,dx,dy,dz`` gaze rays (and ``reach`` when the trajectory
  has it).

Rows with an empty or NaN value are allowed and skipped. Output ``probs.csv``: one row per
observed (valid) frame: ``reach`` (if given), ``t``, then one column per cube (named as in
``cubes.csv``), summing to 1. The estimator is the scenario's grid ABC run by the simulation's
loop (:class:`systems.reach_tracker.ReachTracker`: onset detection, first inference, replay,
running sums) with the scenario's prior mixture: proximity from the person's placement, gaze
from the rays of the last ``gaze_window`` s (:func:`systems.priors.in_gaze_window`), objects
from ``cubes.csv`` (confidence 1).
"""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np

from diagrams.adapters import person_pose, prior_params, reach_tracker_for, table_half
from diagrams.outputs import atomic_path, writable_file
from systems.posterior import Posterior, cube_probabilities
from systems.priors import grid_log_weights, in_gaze_window, make_mixture
from systems.reach_surrogate import SurrogateCoverageError


class InputError(ValueError):
    """A malformed input file; the message names the file, the line and the problem."""


def _read_rows(path, required: tuple[str, ...], optional: tuple[str, ...] = ()):
    """(header -> column index, list of (line number, raw row)) of a CSV with a header."""
    path = pathlib.Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not a CSV file")
    try:  # utf-8-sig: a byte-order mark (spreadsheets write one) is not part of the header
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a UTF-8 text CSV file (byte {e.start})") from None
    except csv.Error as e:
        raise InputError(f"{path}: not a CSV file ({e})") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror}") from None
    rows = [(i + 1, r) for i, r in enumerate(rows) if r and any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{path}: empty file (expected a header {','.join(required)})")
    header = [c.strip().lower() for c in rows[0][1]]
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"{path}: line {rows[0][0]}: header {','.join(header)} lacks column(s) "
            f"{', '.join(missing)} (expected {','.join(required + optional)})"
        )
    unknown = [c for c in header if c not in required + optional]
    if unknown:
        raise InputError(f"{path}: line {rows[0][0]}: unknown column(s) {', '.join(unknown)}")
    if len(set(header)) != len(header):
        raise InputError(f"{path}: line {rows[0][0]}: repeated column names")
    index = {c: header.index(c) for c in header}
    body = rows[1:]
    for line, r in body:
        if len(r) != len(header):
            raise InputError(f"{path}: line {line}: {len(r)} fields, the header has {len(header)}")
    return path, index, body


def _number(path, line, name, text) -> float:
    t = text.strip()
    if t == "" or t.lower() in ("nan", "na", "null"):
        return math.nan
    try:
        return float(t)
    except ValueError:
        raise InputError(f"{path}: line {line}: {name} = {text!r} is not a number") from None


def read_numeric(path, columns: tuple[str, ...], optional: tuple[str, ...] = ()):
    """(array (n, len(columns)), optional columns dict -> (n,) or None, line numbers (n,)).

    Rows with a NaN or empty value are dropped; infinities are errors.
    """
    path, index, body = _read_rows(path, columns, optional)
    values, extra, lines = [], {c: [] for c in optional if c in index}, []
    for line, r in body:
        row = [_number(path, line, c, r[index[c]]) for c in columns]
        ext = {c: _number(path, line, c, r[index[c]]) for c in extra}
        allv = row + list(ext.values())
        if any(math.isinf(v) for v in allv):
            raise InputError(f"{path}: line {line}: infinite value")
        if any(math.isnan(v) for v in allv):
            continue  # a NaN row: skipped
        values.append(row)
        for c in extra:
            extra[c].append(ext[c])
        lines.append(line)
    arr = np.asarray(values, dtype=float).reshape(-1, len(columns))
    return arr, {c: np.asarray(v) for c, v in extra.items()}, np.asarray(lines, dtype=int)


def read_cubes(path) -> tuple[list[str], np.ndarray]:
    """(names, (m, 3) centres) from ``name,x,y,z``."""
    path, index, body = _read_rows(path, ("name", "x", "y", "z"))
    names, xyz = [], []
    for line, r in body:
        name = r[index["name"]].strip()
        if not name:
            raise InputError(f"{path}: line {line}: empty cube name")
        p = [_number(path, line, c, r[index[c]]) for c in ("x", "y", "z")]
        if not all(math.isfinite(v) for v in p):
            raise InputError(f"{path}: line {line}: cube {name!r} needs finite x, y, z")
        if name in names or name in ("t", "reach"):
            raise InputError(f"{path}: line {line}: cube name {name!r} repeated or reserved")
        names.append(name)
        xyz.append(p)
    if not names:
        raise InputError(f"{path}: no cubes")
    return names, np.asarray(xyz, dtype=float)


# The longest span of one reach's rows, s: the frames between its first and last row are held
# in memory and stepped through (a reach takes about a second; a recording of many reaches
# without a reach column still fits).
MAX_REACH_SPAN = 3600.0


def _split_reaches(path, t, reach, lines):
    """Reach ids in order of first appearance and the row indices of each."""
    ids = np.zeros(len(t)) if reach is None else reach
    order = list(dict.fromkeys(ids.tolist()))
    groups = []
    for rid in order:
        idx = np.flatnonzero(ids == rid)
        if np.any(np.diff(t[idx]) <= 0):
            bad = idx[1:][np.diff(t[idx]) <= 0][0]
            raise InputError(
                f"{path}: line {lines[bad]}: t must increase within a reach "
                f"(reach {rid:g}, t = {t[bad]:g})"
            )
        span = t[idx[-1]] - t[idx[0]]
        if span > MAX_REACH_SPAN:
            raise InputError(
                f"{path}: reach {rid:g}: its rows span {span:.3g} s (lines {lines[idx[0]]}-"
                f"{lines[idx[-1]]}); a reach lasts at most {MAX_REACH_SPAN:g} s (a reach column "
                "tells reaches apart)"
            )
        groups.append((rid, idx))
    return groups


class Predictor:
    """The scenario's estimator loop (:class:`systems.reach_tracker.ReachTracker`, as the
    simulation's :class:`systems.abc_intent_estimator.AbcIntentEstimator` runs it) and its
    prior mixture, applied to recorded frames (``abc``: the scenario's grid ABC, if made already)."""

    def __init__(self, scenario, abc=None):
        self.tracker = reach_tracker_for(scenario, abc)
        self.abc = self.tracker.abc
        self.rate = self.tracker.rate
        self.params = prior_params(scenario)
        self.pose = person_pose(scenario)
        self.table_half = table_half(scenario)
        self.radius = float(scenario.estimator.object_radius)
        self.z = float(self.abc.cells[0, 2])

    def prior_log_weights(self, rays, now: float, cubes_xyz) -> np.ndarray:
        """The mixture's log-weights over the cells at ``now`` (s) from the gaze rays ``(g, 7)``
        [t, ox, oy, oz, dx, dy, dz] (None: no gaze) and the cubes (confidence 1)."""
        origins = directions = None
        if rays is not None and len(rays):
            recent = rays[in_gaze_window(rays[:, 0], now, self.params.gaze_window)]
            if len(recent):
                origins, directions = recent[:, 1:4], recent[:, 4:7]
        mixture = make_mixture(
            self.params, self.z, self.pose, origins, directions, cubes_xyz, None, self.table_half
        )
        return grid_log_weights(mixture, self.abc.cells)

    def posteriors(self, frames, t0: float, rays, cubes_xyz, wanted=None) -> dict[int, Posterior]:
        """Frame -> posterior for one reach's frames ``(T, 3)`` (NaN: no observation), frame
        ``f`` at ``t0 + f / rate`` s; ``wanted``: the frames to report (None: all)."""
        wanted = range(len(frames)) if wanted is None else set(wanted)
        out = {}
        for f, state in enumerate(self.tracker.run(frames)):
            if f in wanted:
                lw = self.prior_log_weights(rays, t0 + f / self.rate, cubes_xyz)
                out[f] = self.tracker.posterior(state, lw)
        return out


def predict(scenario, trajectory, cubes_xyz, gaze=None, reach=None, gaze_reach=None,
            source="reach.csv"):  # fmt: skip
    """Per-frame cube probabilities ``(n, m)`` for valid trajectory rows ``(n, 4)`` [t,x,y,z].

    ``gaze``: ``(g, 7)`` rows [t, ox, oy, oz, dx, dy, dz]; ``reach``/``gaze_reach``: ids.
    """
    predictor = Predictor(scenario)
    rate = predictor.rate
    t = trajectory[:, 0]
    out = np.zeros((len(trajectory), len(cubes_xyz)))
    lines = np.arange(len(t))
    for rid, idx in _split_reaches(source, t, reach, lines):
        times = t[idx]
        k = np.rint((times - times[0]) * rate).astype(int)
        if len(k) > 1:
            dt = np.median(np.diff(times))
            if abs(dt * rate - 1.0) > 0.1:
                raise InputError(
                    f"{source}: reach {rid:g}: frames are {dt * 1000:.1f} ms apart; the "
                    f"estimator needs {rate:g} Hz frames ({1000 / rate:.1f} ms)"
                )
            if np.any(np.diff(k) < 1):
                raise InputError(f"{source}: reach {rid:g}: two rows fall in one {rate:g} Hz frame")
        frames = np.full((k[-1] + 1, 3), np.nan)
        frames[k] = trajectory[idx, 1:4]
        rays = None
        if gaze is not None:
            sel = np.ones(len(gaze), bool) if gaze_reach is None else gaze_reach == rid
            rays = gaze[sel]
        try:
            posts = predictor.posteriors(frames, times[0], rays, cubes_xyz, wanted=k.tolist())
        except SurrogateCoverageError as e:
            raise InputError(f"{source}: reach {rid:g}: {e}") from None
        for f, i in zip(k, idx, strict=True):
            post = posts[int(f)]
            out[i] = cube_probabilities(
                post.weights, predictor.abc.cells, cubes_xyz, predictor.radius, post.map_target
            )
    return out


def predict_files(scenario, trajectory_csv, cubes_csv, gaze_csv=None, out_csv="probs.csv"):
    """Reads the files, predicts and writes ``out_csv``; returns the number of rows written."""
    out = writable_file(out_csv)  # before the estimator is built: refused at once
    traj, extra, lines = read_numeric(trajectory_csv, ("t", "x", "y", "z"), ("reach",))
    if len(traj) == 0:
        raise InputError(f"{trajectory_csv}: no valid rows (every row has a NaN or is empty)")
    reach = extra.get("reach")
    _split_reaches(trajectory_csv, traj[:, 0], reach, lines)  # t increases within each reach
    names, cubes = read_cubes(cubes_csv)
    gaze = gaze_reach = None
    if gaze_csv is not None:
        gaze, gextra, _ = read_numeric(
            gaze_csv, ("t", "ox", "oy", "oz", "dx", "dy", "dz"), ("reach",)
        )
        gaze_reach = gextra.get("reach")
        if reach is not None and gaze_reach is None:
            raise InputError(
                f"{gaze_csv}: the trajectory has a reach column; the gaze needs one too"
            )
    probs = predict(scenario, traj, cubes, gaze, reach, gaze_reach, str(trajectory_csv))
    with atomic_path(out) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow((["reach"] if reach is not None else []) + ["t", *names])
        for i in range(len(traj)):
            lead = [f"{reach[i]:g}"] if reach is not None else []
            w.writerow(lead + [f"{traj[i, 0]:.6g}"] + [f"{p:.6f}" for p in probs[i]])
    return len(traj)
