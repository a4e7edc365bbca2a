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
``cubes.csv``) and ``none`` (the target is no listed cube), summing to 1.

Plausibility (:func:`check_scene`): a hand position or cube farther (horizontally) from the
person's feet than their height, below the floor or above 1.5 times their height cannot be in
this scene (other units or another frame) and is refused, naming the line; a cube outside the
person's reach grid is warned about (it can be the target only through cells within
``object_radius`` of it).

The estimator is the scenario's grid ABC run by the simulation's loop
(:class:`systems.reach_tracker.ReachTracker`: onset detection, first inference, replay, running
sums) with the scenario's prior mixture: proximity from the person's placement, gaze from the
rays of the last ``gaze_window`` s (:func:`systems.priors.in_gaze_window`), objects from
``cubes.csv`` (confidence 1).
"""

from __future__ import annotations

import csv
import logging
import math
import pathlib

import numpy as np

from diagrams.adapters import person_pose, prior_params, reach_tracker_for, table_half
from diagrams.outputs import atomic_path, writable_file
from systems.posterior import Posterior, cube_probabilities
from systems.priors import grid_log_weights, in_gaze_window, make_mixture
from systems.reach_surrogate import SurrogateCoverageError

_log = logging.getLogger(__name__)  # unconfigured: Python prints its warnings as bare lines
NONE_COLUMN = "none"  # probs.csv's column of "no listed cube"


class InputError(ValueError):
    """A malformed input file; the message names the file, the line and the problem."""


def person_base_world(scenario) -> np.ndarray:
    """(3,) the person's base (floor between the feet) in the world, m."""
    h = scenario.human
    return np.array([h.base_xy[0], h.base_xy[1], -scenario.scene.table_height], dtype=float)


def _scene_problem(scenario, point) -> str | None:
    """Why a world point cannot be a hand or a reachable object of this scene (None: it can).

    Bounds no person reaches past: horizontally farther from their feet than their height,
    below the floor, or higher above it than 1.5 times their height.
    """
    rel = np.asarray(point, dtype=float) - person_base_world(scenario)
    height = float(scenario.human.height)
    horizontal = float(np.hypot(rel[0], rel[1]))
    if not np.all(np.isfinite(rel)):
        return "is not finite"
    if horizontal > height:
        return (
            f"lies {horizontal:.4g} m (horizontally) from the person's feet, more than their "
            f"height ({height:.2f} m)"
        )
    if rel[2] < -0.05 or rel[2] > 1.5 * height:
        return (
            f"lies {rel[2]:.4g} m above the floor, outside [0, {1.5 * height:.2f}] m "
            "(1.5 times the person's height)"
        )
    return None


def implausible(scenario, points) -> np.ndarray:
    """Which world points ``(n, 3)`` no hand or reachable object of this scene can be at (a
    sign of other units or another frame): :func:`_scene_problem`."""
    return np.array([_scene_problem(scenario, p) is not None for p in np.atleast_2d(points)])


def _far(scenario, what: str, point) -> str:
    return (
        f"{what} at ({', '.join(f'{v:.4g}' for v in point)}) {_scene_problem(scenario, point)}: "
        "positions must be in metres, in the world frame (origin at the centre of the table top)"
    )


def check_scene(scenario, trajectory, lines, source, names, cubes_xyz, cubes_source) -> None:
    """Refuses hand rows and cubes outside the scene (:func:`implausible`), naming the first."""
    bad = np.flatnonzero(implausible(scenario, trajectory[:, 1:4]))
    if len(bad):
        i = bad[0]
        raise InputError(
            f"{source}: line {lines[i]}: "
            + _far(scenario, "the hand", trajectory[i, 1:4])
            + f" ({len(bad)} of {len(trajectory)} rows)"
        )
    for name, c in zip(names, np.asarray(cubes_xyz, dtype=float), strict=True):
        if name == NONE_COLUMN:
            raise InputError(f"{cubes_source}: cube name {name!r} is reserved (probs.csv's column)")
        if implausible(scenario, c[None])[0]:
            raise InputError(f"{cubes_source}: " + _far(scenario, f"cube {name!r}", c))


def warn_off_grid(names, cubes_xyz, cells, cubes_source) -> None:
    """One warning line per cube lying off the reach grid (world cell centres ``cells``)."""
    gaps = np.linalg.norm(cells[1:] - cells[0], axis=1)
    spacing = float(gaps.min()) if len(gaps) else 0.0  # the grid's cell size
    for name, c in zip(names, np.asarray(cubes_xyz, dtype=float), strict=True):
        d = np.linalg.norm(cells - c, axis=1).min()
        if d > spacing:  # beyond the cells next to it: not on the grid
            _log.warning(
                "hrc: warning: %s: cube %r at (%s) lies %.1f cm from the person's reach grid: "
                "it can be the target only through grid cells within estimator.object_radius",
                cubes_source, name, ", ".join(f"{v:.4g}" for v in c), 100 * d,
            )  # fmt: skip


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
            source="reach.csv", lines=None, names=None, cubes_source="cubes.csv"):  # fmt: skip
    """Per-frame cube probabilities ``(n, m)`` for valid trajectory rows ``(n, 4)`` [t,x,y,z]
    (a row of zeros: no listed cube is the target, :func:`systems.posterior.cube_probabilities`).

    ``gaze``: ``(g, 7)`` rows [t, ox, oy, oz, dx, dy, dz]; ``reach``/``gaze_reach``: ids;
    ``lines``: the rows' line numbers in ``source`` and ``names`` the cubes', for messages.
    """
    t = trajectory[:, 0]
    lines = np.arange(1, len(t) + 1) if lines is None else lines
    names = [f"#{i}" for i in range(len(cubes_xyz))] if names is None else names
    check_scene(scenario, trajectory, lines, source, names, cubes_xyz, cubes_source)
    predictor = Predictor(scenario)
    warn_off_grid(names, cubes_xyz, predictor.abc.cells, cubes_source)
    rate = predictor.rate
    out = np.zeros((len(trajectory), len(cubes_xyz)))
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
    probs = predict(
        scenario, traj, cubes, gaze, reach, gaze_reach, str(trajectory_csv), lines, names,
        str(cubes_csv),
    )  # fmt: skip
    with atomic_path(out) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow((["reach"] if reach is not None else []) + ["t", *names, NONE_COLUMN])
        for i in range(len(traj)):
            lead = [f"{reach[i]:g}"] if reach is not None else []
            none = max(0.0, 1.0 - float(probs[i].sum()))
            w.writerow(lead + [f"{traj[i, 0]:.6g}"] + [f"{p:.6f}" for p in [*probs[i], none]])
    return len(traj)
