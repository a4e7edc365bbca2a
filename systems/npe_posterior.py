"""An amortised neural posterior estimator of the reach target (plain core, no Drake system).

sbi's NPE (Greenberg, Nonnenmacher & Macke 2019; Papamakarios & Murray 2016) with a masked
autoregressive flow (Papamakarios, Pavlakou & Murray 2017) learns ``p(target | features)``
from simulated reaches once; answering a frame is then one flow evaluation at the detected
cubes, with no per-reach simulation.

* ``target``: the reach's endpoint ``(x, y)`` in the person's base frame (the grid's frame).
* ``features`` (:func:`features`), from the observed prefix since the detected onset, in the
  base frame: :data:`POINTS` hand positions resampled evenly in time after the onset up to now
  (relative to the start, linear interpolation over valid frames, the start at the onset), the
  displacement over the last :data:`VELOCITY_SPAN` s, the elapsed time and the start itself.
* Per-cube probabilities: the posterior density at each detected cube's ``(x, y)``,
  normalised over the cubes. With the training's uniform prior over the grid, this is the
  posterior over the cubes when the target is one of them with equal prior odds; before an
  onset every cube has ``1 / m``.

Weights (``npe.pt``, a ``state_dict``) and ``card.json`` (sizes, the features' layout, sha256
of the weights, the training's data and cost) live in ``models/npe/``
(:func:`load_npe`; ``hrc train-npe`` writes them).
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import numpy as np
import torch

from models import NPE_DIR

POINTS = 8  # resampled prefix points (onset to now)
VELOCITY_SPAN = 0.1  # s
N_FEATURES = 3 * POINTS + 3 + 1 + 3
CARD_FILE = "card.json"
WEIGHTS_FILE = "npe.pt"


class NpeFileError(ValueError):
    """The NPE's card or weights are missing, damaged or do not fit each other."""


def features(times, points, onset_time: float, start, now: float) -> np.ndarray:
    """The feature vector ``(N_FEATURES,)`` of one prefix (base frame).

    ``times`` ``(T,)`` s and ``points`` ``(T, 3)`` (NaN rows: dropouts) are the observed
    frames; ``onset_time`` (s) and ``start`` (3,) the detected onset and start; ``now`` (s).
    """
    return batch_features(
        np.asarray(times, float)[None],
        np.asarray(points, float)[None],
        np.array([onset_time], float),
        np.asarray(start, float)[None],
        np.array([now], float),
    )[0]


def batch_features(times, points, onset, start, now) -> np.ndarray:
    """:func:`features` for ``B`` prefixes: ``times`` ``(B, T)``, ``points`` ``(B, T, 3)``,
    ``onset`` ``(B,)``, ``start`` ``(B, 3)``, ``now`` ``(B,)``; returns ``(B, N_FEATURES)``."""
    times, points = np.asarray(times, float), np.asarray(points, float)
    onset, start, now = (np.asarray(a, float) for a in (onset, start, now))
    elapsed = np.maximum(now - onset, 0.0)
    frac = np.arange(1, POINTS + 1) / POINTS
    query = onset[:, None] + elapsed[:, None] * frac[None]  # (B, POINTS)
    query = np.concatenate([query, np.maximum(now - VELOCITY_SPAN, onset)[:, None]], axis=1)
    out = np.empty((len(times), N_FEATURES))
    for b in range(len(times)):
        ok = np.all(np.isfinite(points[b]), axis=1) & (times[b] > onset[b]) & (times[b] <= now[b])
        t = np.concatenate([[onset[b]], times[b][ok]])
        rel = np.concatenate([np.zeros((1, 3)), points[b][ok] - start[b]])
        q = np.column_stack([np.interp(query[b], t, rel[:, a]) for a in range(3)])
        out[b, : 3 * POINTS] = q[:POINTS].reshape(-1)
        out[b, 3 * POINTS : 3 * POINTS + 3] = q[POINTS - 1] - q[POINTS]
        out[b, 3 * POINTS + 3] = elapsed[b]
        out[b, 3 * POINTS + 4 :] = start[b]
    return out


def build_estimator(theta: torch.Tensor, x: torch.Tensor, hidden: int, transforms: int):
    """sbi's MAF density estimator, its z-scoring from ``theta`` and ``x``."""
    from sbi.neural_nets import posterior_nn

    builder = posterior_nn(model="maf", hidden_features=hidden, num_transforms=transforms)
    return builder(theta, x)


def sha256(path) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


class NpePosterior:
    """A trained NPE with its card: per-cube probabilities for observed prefixes."""

    def __init__(self, estimator, card: dict):
        self.estimator = estimator.eval()
        self.card = card

    @classmethod
    def load(cls, folder=None) -> NpePosterior:
        folder = pathlib.Path(folder) if folder is not None else NPE_DIR
        card_path = folder / CARD_FILE
        try:
            card = json.loads(card_path.read_text())
            model = card["model"]
            hidden, transforms = int(model["hidden"]), int(model["transforms"])
            digest = model["weights_sha256"]
            if int(model["features"]) != N_FEATURES:
                raise NpeFileError(
                    f"{card_path}: model.features is {model['features']}, these features have "
                    f"{N_FEATURES}: retrain with hrc train-npe"
                )
        except (OSError, ValueError, KeyError, TypeError) as e:
            if isinstance(e, NpeFileError):
                raise
            raise NpeFileError(f"{card_path}: not a readable NPE card ({e})") from None
        path = folder / WEIGHTS_FILE
        if not path.exists():
            raise NpeFileError(f"{path}: no such file (train one with hrc train-npe)")
        if sha256(path) != digest:
            raise NpeFileError(f"{path}: its sha256 is not the card's model.weights_sha256")
        state = torch.load(path, weights_only=True, map_location="cpu")
        est = build_estimator(torch.zeros(2, 2), torch.zeros(2, N_FEATURES), hidden, transforms)
        try:
            est.load_state_dict(state)
        except RuntimeError as e:
            first = str(e).strip().splitlines()[0]
            raise NpeFileError(f"{path}: does not fit the card's network ({first})") from None
        return cls(est, card)

    def log_density(self, feats: np.ndarray, targets_xy: np.ndarray) -> np.ndarray:
        """``log p(target | features)`` at ``targets_xy`` ``(m, 2)`` for one feature vector."""
        theta = torch.as_tensor(np.asarray(targets_xy, float), dtype=torch.float32)
        x = torch.as_tensor(np.asarray(feats, float)[None], dtype=torch.float32)
        # One thread: on 16 rows a second OpenMP thread only spins (30 ms instead of 1 ms
        # when another process holds the other core).
        threads = torch.get_num_threads()
        if threads != 1:
            torch.set_num_threads(1)
        try:
            with torch.no_grad():
                lp = self.estimator.log_prob(theta[:, None, :], condition=x)
        finally:
            if threads != 1:
                torch.set_num_threads(threads)
        return lp.reshape(-1).double().numpy()

    def cube_probabilities(self, feats: np.ndarray | None, cubes_B: np.ndarray) -> np.ndarray:
        """Probabilities ``(m,)`` of the cubes (base frame); ``feats`` None: before an onset."""
        m = len(cubes_B)
        if feats is None or m == 0:
            return np.full(m, 1.0 / max(m, 1))
        lp = self.log_density(feats, np.asarray(cubes_B)[:, :2])
        w = np.exp(lp - lp.max())
        return w / w.sum()

    def state_probabilities(self, state, frames_W, frame: int, rate: float, cubes_W, X_W_base):
        """The cube probabilities ``(m,)`` after ``frame`` of the world frames ``(T, 3)``
        (frame ``k`` at ``k / rate`` s; NaN: dropout), the onset and start from ``state`` (a
        :class:`systems.reach_tracker.TrackerState`; uniform before an onset); ``X_W_base``
        the person's base pose (a RigidTransform)."""
        R, p = X_W_base.rotation().matrix(), X_W_base.translation()
        cubes_B = (np.asarray(cubes_W, float) - p) @ R
        if not state.reaching:
            return self.cube_probabilities(None, cubes_B)
        points_B = (np.asarray(frames_W, float)[: frame + 1] - p) @ R
        start_B = (state.cache.start - p) @ R
        times = np.arange(frame + 1) / rate
        feats = features(times, points_B, state.onset_time, start_B, frame / rate)
        return self.cube_probabilities(feats, cubes_B)


_LOADED: dict[str, NpePosterior] = {}


def load_npe(folder=None) -> NpePosterior:
    """The shipped NPE (``models/npe/``) or the one in ``folder``, loaded once per process."""
    key = str(pathlib.Path(folder).resolve()) if folder is not None else "<shipped>"
    if key not in _LOADED:
        _LOADED[key] = NpePosterior.load(folder)
    return _LOADED[key]
