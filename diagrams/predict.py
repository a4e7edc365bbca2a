"""Reach-target probabilities for recorded data (``hrc predict``).

Inputs are CSV files in the simulation's world frame (origin at the centre of the table top, z
up, +x from the person's end towards the robot's, metres and seconds):

* ``reach.csv``: ``t,x,y,z`` hand positions at any rate (``t`` strictly increasing within a
  reach) and an optional ``reach`` column telling several reaches apart (each reach is
  estimated on its own). Each reach must start with the hand at rest inside the surrogate
  card's start region.
* ``cubes.csv``: ``name,x,y,z`` the candidate objects (cube centres).
* ``gaze.csv`` (optional): ``t,ox,oy,oz,dx,dy,dz`` gaze rays at any rate (and ``reach`` when
  the trajectory has it).

Rows with an empty or NaN value are dropouts. Each reach is resampled (:func:`resample`) to the
estimator's frames ``t0 + k / rate`` from its first row (``estimator.observation_rate_hz``,
30 Hz by default): positions linearly, gaze directions linearly then normalised, never across
a dropout, so gaps stay gaps.

Output ``probs.csv``: one row per observed frame of every reach: ``reach`` (if given), ``t``,
``status`` (:data:`STATUSES`), then one column per cube (named as in ``cubes.csv``) and ``none``
(the target is no listed cube), summing to 1. A reach that cannot be answered (its start
outside the surrogate's coverage, no onset ever detected, too short, too many dropouts) keeps
its rows with that status and empty probabilities, and gets one warning line naming it (index,
time span, lines) and why, in world coordinates; when no reach is answered the whole file is one
error (:class:`InputError`).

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
import dataclasses as dc
import logging
import math
import pathlib

import numpy as np

from diagrams.adapters import person_pose, prior_params, reach_tracker_for, table_half
from diagrams.layout import human_base_pose
from diagrams.outputs import atomic_path, writable_file
from systems.npe_posterior import load_npe
from systems.posterior import Posterior, cube_probabilities
from systems.priors import grid_log_weights, in_gaze_window, make_mixture
from systems.reach_onset import WAITING, ReachOnsetDetector
from systems.reach_tracker import StartNotCovered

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


def read_numeric(path, columns: tuple[str, ...], optional: tuple[str, ...] = (), keep_nan=False):
    """(array (n, len(columns)), optional columns dict -> (n,) or None, line numbers (n,)).

    Rows with a NaN or empty value are dropped (``keep_nan``: kept, with their NaNs);
    infinities are errors.
    """
    path, index, body = _read_rows(path, columns, optional)
    values, extra, lines = [], {c: [] for c in optional if c in index}, []
    for line, r in body:
        row = [_number(path, line, c, r[index[c]]) for c in columns]
        ext = {c: _number(path, line, c, r[index[c]]) for c in extra}
        allv = row + list(ext.values())
        if any(math.isinf(v) for v in allv):
            raise InputError(f"{path}: line {line}: infinite value")
        if not keep_nan and any(math.isnan(v) for v in allv):
            continue  # a NaN row: skipped
        values.append(row)
        for c in extra:
            extra[c].append(ext[c])
        lines.append(line)
    arr = np.asarray(values, dtype=float).reshape(-1, len(columns))
    return arr, {c: np.asarray(v) for c, v in extra.items()}, np.asarray(lines, dtype=int)


def read_recording(path, columns: tuple[str, ...]):
    """(valid rows ``(n, len(columns))``, reach ids ``(n,)`` or None, line numbers ``(n,)``,
    sample period s or NaN) of a recording with an optional ``reach`` column. Rows with a NaN
    (dropouts) are dropped after their timestamps have gone into the sample period
    (:func:`sample_period`) and into the check that t increases within each reach."""
    arr, extra, lines = read_numeric(path, columns, ("reach",), keep_nan=True)
    reach = extra.get("reach")
    timed = np.isfinite(arr[:, 0]) & (True if reach is None else np.isfinite(reach))
    ids = None if reach is None else reach[timed]
    period = sample_period(arr[timed, 0], _split_reaches(path, arr[timed, 0], ids, lines[timed]))
    valid = timed & np.all(np.isfinite(arr), axis=1)
    return arr[valid], None if reach is None else reach[valid], lines[valid], period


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
# Consecutive samples farther apart than this many sample periods enclose a dropout: the frames
# between them stay gaps (never interpolated across).
MAX_GAP_PERIODS = 1.5
# A frame within this fraction of a sample period of a sample takes that sample's value
# (timestamps written with few decimals fall slightly off the estimator's frame times).
SNAP_PERIODS = 1e-3

# probs.csv's status column: the two of an answered reach's frames, then those of a reach that
# is not answered (its probability cells are left empty).
POSTERIOR = "posterior"  # after the reach's onset: the grid ABC's posterior
PRIOR = "prior"  # before the onset is detected: the prior mixture alone
OUTSIDE_COVERAGE = "outside_coverage"  # the reach starts where the surrogate was not trained
NO_ONSET = "no_onset"  # no reach onset is ever detected
TOO_SHORT = "too_short"  # fewer frames than the onset detector needs
TOO_FEW_FRAMES = "too_few_frames"  # enough frames, but too many of them dropouts
STATUSES = (POSTERIOR, PRIOR, OUTSIDE_COVERAGE, NO_ONSET, TOO_SHORT, TOO_FEW_FRAMES)


def _split_reaches(path, t, reach, lines):
    """Reach ids in order of first appearance and the row indices of each; refuses a reach whose
    timestamps do not strictly increase or whose rows span more than :data:`MAX_REACH_SPAN`."""
    ids = np.zeros(len(t)) if reach is None else reach
    order = list(dict.fromkeys(ids.tolist()))
    groups = []
    for rid in order:
        idx = np.flatnonzero(ids == rid)
        back = np.flatnonzero(np.diff(t[idx]) <= 0)
        if len(back):
            prev, bad = idx[back[0]], idx[back[0] + 1]
            repeated = ", a repeated timestamp" if t[bad] == t[prev] else ""
            raise InputError(
                f"{path}: line {lines[bad]}: t must increase within a reach (reach {rid:g}: "
                f"t = {t[bad]:.6g} s after t = {t[prev]:.6g} s on line {lines[prev]}{repeated})"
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


def sample_period(t, groups) -> float:
    """A recording's sample period (s): the median interval between consecutive rows of a
    reach (robust to dropouts and jitter); NaN when no reach has two rows."""
    steps = [np.diff(t[idx]) for _, idx in groups if len(idx) > 1]
    return float(np.median(np.concatenate(steps))) if steps else math.nan


def resample(t, values, times, period: float, unit: bool = False) -> np.ndarray:
    """``values`` ``(n, d)`` sampled at strictly increasing ``t`` ``(n,)`` (s), read at
    ``times`` ``(k,)``: ``(k, d)``, NaN where not observed.

    Linear interpolation (``np.interp``) between consecutive samples at most
    :data:`MAX_GAP_PERIODS` sample ``period`` apart; elsewhere a time within
    :data:`SNAP_PERIODS` periods of a sample takes that sample. Anywhere else (inside a dropout,
    before the first or after the last sample) is NaN: gaps stay gaps. ``unit``: each row
    normalised (directions; a zero row NaN).
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float).reshape(len(t), -1)
    times = np.asarray(times, dtype=float)
    out = np.full((len(times), values.shape[1]), np.nan)
    if len(t) == 0 or len(times) == 0:
        return out
    for c in range(values.shape[1]):
        out[:, c] = np.interp(times, t, values[:, c])
    j = np.searchsorted(t, times)  # the first sample at or after each time
    before, after = t[np.maximum(j - 1, 0)], t[np.minimum(j, len(t) - 1)]
    bracketed = (j > 0) & (j < len(t)) & (after - before <= MAX_GAP_PERIODS * period)
    nearest = np.where(np.abs(times - before) < np.abs(after - times), np.maximum(j - 1, 0),
                       np.minimum(j, len(t) - 1))  # fmt: skip
    snapped = np.abs(times - t[nearest]) <= SNAP_PERIODS * period
    edge = snapped & ~bracketed  # beside a dropout or at either end: the sample itself
    out[edge] = values[nearest[edge]]
    out[~(bracketed | snapped)] = np.nan
    if unit:
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        out = np.where(norm > 1e-9, out / np.where(norm > 1e-9, norm, 1.0), np.nan)
    return out


def frame_times(t_first: float, t_last: float, t0: float, rate: float) -> np.ndarray:
    """The estimator's frame times ``t0 + k / rate`` (s) from ``t_first`` to ``t_last``
    (a frame a hair outside counts: timestamps written with few decimals)."""
    slack = SNAP_PERIODS
    k = np.arange(
        math.ceil((t_first - t0) * rate - slack), math.floor((t_last - t0) * rate + slack) + 1
    )
    return t0 + k / rate


def _xyz(p) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ")"


def start_region_world(card, X_W_base) -> str:
    """The surrogate card's start region (a box in the person's base frame) in the world
    frame, for a person placed at ``X_W_base`` (a RigidTransform)."""
    R = X_W_base.rotation().matrix()
    centre = R @ card.start_centre + X_W_base.translation()
    half = np.abs(R) @ card.start_half_widths  # the world box around the region
    bounds = ", ".join(
        f"{a} {lo:.3f} to {hi:.3f}"
        for a, lo, hi in zip("xyz", centre - half, centre + half, strict=True)
    )
    if np.allclose(np.abs(R), np.round(np.abs(R)), atol=1e-9):  # its edges along the world axes
        return f"world {bounds} m"
    yaw = math.degrees(math.atan2(R[1, 0], R[0, 0]))
    return (
        f"world: a box centred at {_xyz(centre)} m, half widths "
        f"{_xyz(card.start_half_widths)} m along the person's axes (yaw {yaw:.1f} deg), "
        f"within {bounds} m"
    )


@dc.dataclass
class ReachResult:
    """One reach's answer: its observed frames (s, at the estimator's rate), each frame's status
    (:data:`STATUSES`) and, when answered, the cube probabilities ``(k, m)`` (None otherwise,
    with ``reason``: why, one line, world coordinates)."""

    reach: float  # the reach column's id (0 without one)
    label: str  # "reach ID (t FIRST-LAST s, lines A-B)" for messages
    outcome: str  # the reach's status: POSTERIOR when answered, else why not
    times: np.ndarray
    status: np.ndarray
    probs: np.ndarray | None
    reason: str = ""

    @property
    def answered(self) -> bool:
        return self.probs is not None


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
        self.X_W_base = human_base_pose(scenario)
        onset = self.tracker.detector.params
        self.onset = onset
        # Valid frames the detector needs before it can find an onset: the first has no speed,
        # then rest_frames at rest, then one moving away.
        self.min_frames = onset.rest_frames + 2

    def prior_log_weights(self, rays, now: float, cubes_xyz) -> np.ndarray:
        """The mixture's log-weights over the cells at ``now`` (s) from the gaze rays ``(g, 7)``
        [t, ox, oy, oz, dx, dy, dz] (None: no gaze) and the cubes (confidence 1)."""
        origins = directions = ages = None
        if rays is not None and len(rays):
            recent = rays[in_gaze_window(rays[:, 0], now, self.params.gaze_window)]
            if len(recent):
                origins, directions, ages = recent[:, 1:4], recent[:, 4:7], now - recent[:, 0]
        mixture = make_mixture(
            self.params,
            self.z,
            self.pose,
            origins,
            directions,
            cubes_xyz,
            None,
            self.table_half,
            ages,
        )
        return grid_log_weights(mixture, self.abc.cells)

    def _posteriors(self, states, t0, rays, cubes_xyz, wanted) -> dict[int, Posterior]:
        return {
            f: self.tracker.posterior(
                states[f], self.prior_log_weights(rays, t0 + f / self.rate, cubes_xyz)
            )
            for f in wanted
        }

    def posteriors(self, frames, t0: float, rays, cubes_xyz, wanted=None) -> dict[int, Posterior]:
        """Frame -> posterior for one reach's frames ``(T, 3)`` (NaN: no observation), frame
        ``f`` at ``t0 + f / rate`` s; ``wanted``: the frames to report (None: all)."""
        wanted = range(len(frames)) if wanted is None else sorted(set(wanted))
        return self._posteriors(self.tracker.run(frames), t0, rays, cubes_xyz, wanted)

    def answer(
        self, frames, t0: float, rays, cubes_xyz, method: str = "abc"
    ) -> tuple[str, np.ndarray, np.ndarray | None, str]:
        """One reach's frames ``(T, 3)`` (NaN: a gap), frame ``f`` at ``t0 + f / rate`` s:
        (the reach's status, each frame's status ``(T,)``, the cube probabilities ``(T, m)``
        (NaN rows at gaps) or None when not answered, why not ("" when answered)).
        ``method``: ``abc`` (the scenario's estimator) or ``npe``
        (:mod:`systems.npe_posterior`, motion alone, on the same loop's onsets and starts)."""
        observed = np.all(np.isfinite(frames), axis=1)
        need, p = self.min_frames, self.onset

        def refused(status, reason):
            return status, np.full(len(frames), status), None, reason

        if len(frames) < need:
            return refused(TOO_SHORT, (
                f"too short: {len(frames)} frame(s) at {self.rate:g} Hz; the onset detector "
                f"needs at least {need} ({p.rest_frames} at rest after the first, then one moving)"
            ))  # fmt: skip
        if observed.sum() < need:
            return refused(TOO_FEW_FRAMES, (
                f"too few valid frames: {int(observed.sum())} of its {len(frames)} frames are "
                f"observed (the rest are dropouts); the onset detector needs at least {need}"
            ))  # fmt: skip
        try:
            states = self.tracker.run(frames)
        except StartNotCovered as e:
            card = self.abc.surrogate.card
            start = e.onset.start
            excess = card.start_excess(self.abc.grid.to_base(start[None])[0])
            return refused(OUTSIDE_COVERAGE, (
                f"start {_xyz(start)} m (world; the hand's rest before it moved at "
                f"t = {t0 + e.onset.time_frames / self.rate:.3f} s) lies {100 * excess:.1f} cm "
                f"outside the start region the surrogate was trained on ({start_region_world(card, self.abc.grid.X_W_base)}; "
                f"up to {100 * self.abc.start_margin:g} cm outside is accepted)"
            ))  # fmt: skip
        last = states[-1]
        if not last.reaching:
            if ReachOnsetDetector.mode(last.detector) == WAITING:
                why = (
                    f"the hand never came to rest (slower than {p.rest_speed:g} m/s for "
                    f"{p.rest_frames} frames), which a reach starts from"
                )
            else:
                why = (
                    f"after coming to rest at {_xyz(ReachOnsetDetector.anchor(last.detector))} m "
                    f"(world) the hand never moved {100 * p.detect_distance:g} cm from there faster "
                    f"than {p.detect_speed:g} m/s"
                )
            return refused(NO_ONSET, f"no reach onset detected: {why}")
        probs = np.full((len(frames), len(cubes_xyz)), np.nan)
        if method == "npe":
            npe, X_W_base = load_npe(), self.X_W_base
            for f in np.flatnonzero(observed):
                probs[f] = npe.state_probabilities(
                    states[f], frames, int(f), self.rate, cubes_xyz, X_W_base
                )
        else:
            wanted = np.flatnonzero(observed).tolist()
            for f, post in self._posteriors(states, t0, rays, cubes_xyz, wanted).items():
                probs[f] = cube_probabilities(
                    post.weights, self.abc.cells, cubes_xyz, self.radius, post.map_target
                )
        status = np.where([s.reaching for s in states], POSTERIOR, PRIOR)
        return POSTERIOR, status, probs, ""


def predict(scenario, trajectory, cubes_xyz, gaze=None, reach=None, gaze_reach=None,
            source="reach.csv", lines=None, names=None, cubes_source="cubes.csv",
            gaze_source="gaze.csv", gaze_lines=None, predictor=None, period=math.nan,
            gaze_period=math.nan, method="abc") -> list[ReachResult]:  # fmt: skip
    """Each reach's answer (:class:`ReachResult`) for valid trajectory rows ``(n, 4)`` [t,x,y,z]
    at any rate, resampled (:func:`resample`) to the estimator's frames ``t0 + k / rate`` from
    the reach's first row; a probability row of zeros: no listed cube is the target
    (:func:`systems.posterior.cube_probabilities`).

    ``gaze``: ``(g, 7)`` rows [t, ox, oy, oz, dx, dy, dz], resampled onto the same frames
    (directions normalised); ``reach``/``gaze_reach``: ids (the gaze's are ignored when the
    trajectory has none); ``lines``/``gaze_lines``: the rows' line numbers in ``source`` and
    ``gaze_source``, ``names`` the cubes', for messages; ``predictor``: a :class:`Predictor` of
    this scenario, if made already; ``period``/``gaze_period``: the recordings' sample periods
    (s; NaN: the median interval of the rows given, :func:`sample_period`); ``method``: ``abc``
    or ``npe`` (:meth:`Predictor.answer`).
    """
    t = trajectory[:, 0]
    lines = np.arange(2, len(t) + 2) if lines is None else lines
    names = [f"#{i}" for i in range(len(cubes_xyz))] if names is None else names
    check_scene(scenario, trajectory, lines, source, names, cubes_xyz, cubes_source)
    predictor = Predictor(scenario) if predictor is None else predictor
    warn_off_grid(names, cubes_xyz, predictor.abc.cells, cubes_source)
    rate = predictor.rate
    groups = _split_reaches(source, t, reach, lines)
    period = sample_period(t, groups) if math.isnan(period) else period
    period = 1.0 / rate if math.isnan(period) else period
    gaze_groups = {}
    if gaze is not None and len(gaze):
        gaze_reach = None if reach is None else gaze_reach
        gaze_lines = np.arange(2, len(gaze) + 2) if gaze_lines is None else gaze_lines
        found = _split_reaches(gaze_source, gaze[:, 0], gaze_reach, gaze_lines)
        gaze_groups = dict(found)
        gaze_period = sample_period(gaze[:, 0], found) if math.isnan(gaze_period) else gaze_period
        gaze_period = 1.0 / rate if math.isnan(gaze_period) else gaze_period
    results = []
    for rid, idx in groups:
        times = t[idx]
        t0 = times[0]
        ftimes = frame_times(t0, times[-1], t0, rate)
        frames = resample(times, trajectory[idx, 1:4], ftimes, period)
        rays = None
        gidx = gaze_groups.get(rid)
        if gidx is not None:
            gt = gaze[gidx, 0]
            gtimes = frame_times(gt[0], gt[-1], t0, rate)
            origins = resample(gt, gaze[gidx, 1:4], gtimes, gaze_period)
            directions = resample(gt, gaze[gidx, 4:7], gtimes, gaze_period, unit=True)
            rays = np.column_stack([gtimes, origins, directions])
            rays = rays[np.all(np.isfinite(rays), axis=1)]
        label = (
            f"reach {rid:g} (t {times[0]:.3f}-{times[-1]:.3f} s, lines "
            f"{lines[idx[0]]}-{lines[idx[-1]]})"
        )
        observed = np.all(np.isfinite(frames), axis=1)
        outcome, status, probs, reason = predictor.answer(frames, t0, rays, cubes_xyz, method)
        probs = None if probs is None else probs[observed]
        results.append(
            ReachResult(rid, label, outcome, ftimes[observed], status[observed], probs, reason)
        )
    return results


def _none_answered(source, results) -> str:
    """The one line when no reach of a file could be answered."""
    if len(results) == 1:
        return f"{source}: no reach answered: {results[0].label}: {results[0].reason}"
    counts = {}
    for r in results:
        counts[r.outcome] = counts.get(r.outcome, 0) + 1
    tally = ", ".join(f"{n} {s}" for s, n in counts.items())
    first = results[0]
    return (
        f"{source}: none of its {len(results)} reaches answered ({tally}); the first, "
        f"{first.label}: {first.reason}"
    )


def predict_files(scenario, trajectory_csv, cubes_csv, gaze_csv=None, out_csv="probs.csv",
                  method="abc"):  # fmt: skip
    """Reads the files, predicts and writes ``out_csv``: (rows written, reaches, reaches
    answered). One warning line per reach not answered; :class:`InputError` when none is."""
    out = writable_file(out_csv)  # before the estimator is built: refused at once
    traj, reach, lines, period = read_recording(trajectory_csv, ("t", "x", "y", "z"))
    if len(traj) == 0:
        raise InputError(f"{trajectory_csv}: no valid rows (every row has a NaN or is empty)")
    names, cubes = read_cubes(cubes_csv)
    gaze = gaze_reach = gaze_lines = None
    gaze_period = math.nan
    if gaze_csv is not None:
        gaze, gaze_reach, gaze_lines, gaze_period = read_recording(
            gaze_csv, ("t", "ox", "oy", "oz", "dx", "dy", "dz")
        )
        if reach is not None and gaze_reach is None:
            raise InputError(
                f"{gaze_csv}: the trajectory has a reach column; the gaze needs one too"
            )
    results = predict(
        scenario, traj, cubes, gaze, reach, gaze_reach, str(trajectory_csv), lines, names,
        str(cubes_csv), str(gaze_csv), gaze_lines, period=period, gaze_period=gaze_period,
        method=method,
    )  # fmt: skip
    answered = sum(r.answered for r in results)
    if not answered:
        raise InputError(_none_answered(trajectory_csv, results))
    for r in results:
        if not r.answered:
            _log.warning(
                "hrc: warning: %s: %s not answered (%s): %s",
                trajectory_csv, r.label, r.outcome, r.reason,
            )  # fmt: skip
    rows = 0
    with atomic_path(out) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow((["reach"] if reach is not None else []) + ["t", "status", *names, NONE_COLUMN])
        for r in results:
            lead = [f"{r.reach:g}"] if reach is not None else []
            for k, (t, status) in enumerate(zip(r.times, r.status, strict=True)):
                if r.probs is None:
                    cells = [""] * (len(names) + 1)
                else:
                    p = r.probs[k]
                    cells = [f"{v:.6f}" for v in [*p, max(0.0, 1.0 - float(p.sum()))]]
                w.writerow(lead + [f"{t:.6f}", status, *cells])
                rows += 1
    return rows, len(results), answered
