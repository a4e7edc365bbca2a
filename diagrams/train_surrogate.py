"""Training the reach surrogate on the offline dataset, and its card.

``hrc train-surrogate --data data/reaches.npz --out models/surrogate/`` reads the dataset that
``hrc dataset`` writes (``diagrams/dataset.py``: ``trajectories`` (N, 90, 3), ``targets``,
``starts``, ``duration``, ``shape``, the grid, the start region and the nuisance priors; base
frame),
splits it 80/20 with a seeded permutation, trains :class:`systems.reach_surrogate.ReachSurrogateNet`
on the 80 % and writes ``surrogate.pt`` (a ``state_dict``) and ``card.json``.

Choices: the network's start input is the trajectory's own first sample (the hand where the
reach began, which is what the estimator observes; the requested start differs by the IK's
1 mm). Loss: mean squared point error in metres (the metric the card reports), Adam with a
cosine-decayed learning rate, mini-batches of 64. Errors on the test split, all in cm, per
point (the Euclidean distance between generator and surrogate at one of the 90 samples):
``mean_error_cm`` over all points, ``max_error_cm`` the largest point error,
``moving_error_cm`` over the moving part only (samples 1 .. k_settle, where from k_settle on
the generator's hand stays within :data:`SETTLE_DISTANCE` of its final position). The card
also gives the test error per nuisance range (:func:`errors_by_nuisance`: each nuisance's range
cut in :data:`RANGE_BINS` equal parts, and the start's distance from the start box's centre).
"""

from __future__ import annotations

import dataclasses as dc
import hashlib
import json
import pathlib
import time
from collections.abc import Callable

import numpy as np
import torch

from diagrams.outputs import atomic_path
from systems.reach_nuisance import SHAPE_NAMES
from systems.reach_surrogate import (
    CARD_FILE,
    HIDDEN,
    INPUT_NAMES,
    WEIGHTS_FILE,
    ReachSurrogateNet,
    make_inputs,
)
from systems.surrogate_card import SurrogateCard, file_sha256

SETTLE_DISTANCE = 0.01  # m: the hand has settled once it stays this close to its final point
TEST_FRACTION = 0.2
RANGE_BINS = 3  # parts of each nuisance's range in the card's per-range errors


@dc.dataclass(frozen=True)
class TrainConfig:
    """Training settings (the card records them)."""

    epochs: int = 400
    batch_size: int = 128
    learning_rate: float = 3e-3
    final_learning_rate: float = 1e-5
    weight_decay: float = 0.0
    # SiLU: on the 30,000-reach family the same sizes fit the moving part to 0.50 cm, ReLU 0.88
    activation: str = "silu"
    seed: int = 0
    threads: int = 2


def load_dataset(path) -> dict[str, np.ndarray]:
    """The dataset's arrays (see ``diagrams/dataset.py``)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def dataset_inputs(data: dict) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs ``(N, 11)`` and trajectories ``(N, 90, 3)`` of a dataset."""
    traj = np.asarray(data["trajectories"], dtype=float)
    return make_inputs(traj[:, 0], data["targets"], data["duration"], data["shape"]), traj


def split(n: int, seed: int, test_fraction: float = TEST_FRACTION):
    """Seeded (train, test) index arrays."""
    perm = np.random.default_rng([seed, 80_20]).permutation(n)
    n_test = int(round(test_fraction * n))
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])


def settle_index(trajectories: np.ndarray, distance: float = SETTLE_DISTANCE) -> np.ndarray:
    """Per trajectory, the first sample from which the hand stays within ``distance`` of its end."""
    d = np.linalg.norm(trajectories - trajectories[:, -1:], axis=2)  # (N, 90)
    far = d > distance
    last_far = np.where(far.any(axis=1), far.shape[1] - 1 - np.argmax(far[:, ::-1], axis=1), -1)
    return last_far + 1


def errors(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """The card's error figures (cm) of predicted vs true trajectories ``(N, 90, 3)``."""
    e = np.linalg.norm(predicted - truth, axis=2)  # (N, 90), m
    k = settle_index(truth)
    idx = np.arange(truth.shape[1])[None, :]
    moving = (idx >= 1) & (idx <= np.maximum(k, 1)[:, None])
    per_traj = e.mean(axis=1)
    return {
        "mean_error_cm": float(100 * e.mean()),
        "max_error_cm": float(100 * e.max()),
        "moving_error_cm": float(100 * e[moving].mean()),
        "median_error_cm": float(100 * np.median(e)),
        "p95_error_cm": float(100 * np.quantile(e, 0.95)),
        "final_point_error_cm": float(100 * e[:, -1].mean()),
        "max_trajectory_mean_error_cm": float(100 * per_traj.max()),
        "moving_points": int(moving.sum()),
    }


def errors_by_nuisance(
    predicted: np.ndarray, truth: np.ndarray, inputs: np.ndarray, centre, bins: int = RANGE_BINS
) -> dict[str, list[dict]]:
    """Per nuisance (and the start's distance from ``centre``, m), the test errors of each of
    ``bins`` equal parts of its range: rows {range, reaches, mean_error_cm, p95_error_cm,
    moving_error_cm}."""
    e = np.linalg.norm(predicted - truth, axis=2)  # (N, 90), m
    k = settle_index(truth)
    idx = np.arange(truth.shape[1])[None, :]
    moving = (idx >= 1) & (idx <= np.maximum(k, 1)[:, None])
    columns = {name: inputs[:, 6 + i] for i, name in enumerate(("duration", *SHAPE_NAMES))}
    columns["start_offset"] = np.linalg.norm(inputs[:, :3] - np.asarray(centre), axis=1)
    out = {}
    for name, v in columns.items():
        edges = np.linspace(v.min(), v.max(), bins + 1)
        part = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, bins - 1)
        rows = []
        for b in range(bins):
            sel = part == b
            if not sel.any():
                continue
            rows.append(
                {
                    "range": [float(edges[b]), float(edges[b + 1])],
                    "reaches": int(sel.sum()),
                    "mean_error_cm": float(100 * e[sel].mean()),
                    "p95_error_cm": float(100 * np.quantile(e[sel], 0.95)),
                    "moving_error_cm": float(100 * e[sel][moving[sel]].mean()),
                }
            )
        out[name] = rows
    return out


def predict(net: ReachSurrogateNet, inputs: np.ndarray, batch: int = 4096) -> np.ndarray:
    out = []
    with torch.no_grad():
        for i in range(0, len(inputs), batch):
            x = torch.as_tensor(inputs[i : i + batch], dtype=torch.float32)
            out.append(net(x).double().numpy())
    return np.concatenate(out)


def _grid_card(data: dict) -> dict:
    cells = np.asarray(data["grid_cells"], dtype=float)
    spacing = float(data["grid_spacing"])
    ij = np.rint(cells[:, :2] / spacing).astype(int)
    origin = ij.min(axis=0)
    shape = ij.max(axis=0) - origin + 1
    mask = np.zeros(shape, dtype=bool)
    mask[ij[:, 0] - origin[0], ij[:, 1] - origin[1]] = True
    return {
        "frame": "human_base",
        "spacing": spacing,
        "z": float(cells[0, 2]),
        "origin": origin.tolist(),
        "shape": shape.tolist(),
        "n_cells": len(cells),
        "mask_packbits_hex": np.packbits(mask.ravel()).tobytes().hex(),
        "cells_sha256": hashlib.sha256(np.ascontiguousarray(cells).tobytes()).hexdigest(),
    }


def make_card(
    data,
    data_path,
    config,
    n_train,
    n_test,
    test_errors,
    train_errors,
    wall,
    weights_sha256,
    by_nuisance=None,
) -> dict:
    """The JSON card: the model (with the sha256 of its weights file), data, split, training,
    test errors, person, start region and grid."""
    X = np.asarray(data.get("X_W_base", np.eye(4)), dtype=float)
    return {
        "model": {
            "kind": "ReachSurrogateNet",
            "inputs": list(INPUT_NAMES),
            "hidden": list(HIDDEN),
            "outputs": "90 x 3 hand positions at k / 30 s, base frame, m",
            "activation": config.activation,
            "normalisation": "standardised inputs; outputs relative to the start, standardised",
            "weights": WEIGHTS_FILE,
            "weights_sha256": weights_sha256,
            "torch": torch.__version__,
        },
        "dataset": {
            "path": str(data_path),
            "sha256": file_sha256(data_path),
            "size": int(len(data["trajectories"])),
            "requested": int(data["requested"]) if "requested" in data else None,
            "excluded": int(data["excluded"]) if "excluded" in data else None,
            "seed": int(data["seed"]) if "seed" in data else None,
            "generator_gains_kp_ki_kd": np.asarray(data.get("gains", [])).tolist(),
            "generator_reference": (
                json.loads(str(data["reference"])) if "reference" in data else {"kind": "min_jerk"}
            ),
        },
        "split": {
            "train": n_train,
            "test": n_test,
            "test_fraction": TEST_FRACTION,
            "seed": config.seed,
            "method": "seeded permutation (numpy default_rng([seed, 8020]))",
        },
        "training": {**dc.asdict(config), "loss": "MSE of points, m^2", "wall_time_s": wall},
        "test": test_errors,
        "train": train_errors,
        "mean_error_cm": test_errors["mean_error_cm"],
        "max_error_cm": test_errors["max_error_cm"],
        "moving_error_cm": test_errors["moving_error_cm"],
        "settle_distance_m": SETTLE_DISTANCE,
        "person": {
            "height": float(data["height"]),
            "frame": str(data.get("frame", "human_base")),
            "placement_X_W_base": X.tolist(),
            "note": "data in the person's base frame: any placement of this person is covered",
        },
        "start_region": {
            "frame": "human_base",
            "centre": np.asarray(data["start_centre"], dtype=float).tolist(),
            "half_widths": np.asarray(data["start_half_widths"], dtype=float).tolist(),
        },
        "nuisance": {
            "duration_range": np.asarray(data["duration_range"], float).tolist(),
            "shape_names": [str(v) for v in data["shape_names"]],
            "shape_ranges": np.asarray(data["shape_ranges"], float).tolist(),
            "priors": json.loads(str(data["reference"])).get("priors"),
            "test_error_by_range": by_nuisance,
        },
        "grid": _grid_card(data),
        "obstacles": "none (the dataset is obstacle-free)",
    }


def train_surrogate(
    data_path,
    out_dir,
    config: TrainConfig | None = None,
    progress: Callable[[int, int, float, float], None] | None = None,
) -> dict:
    """Trains on the 80 % split, writes weights and card to ``out_dir``; returns the card.

    ``progress(epoch, epochs, train_rmse_cm, lr)`` is called after every epoch.
    """
    config = config or TrainConfig()
    t0 = time.perf_counter()
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    data_path = pathlib.Path(data_path)
    data = load_dataset(data_path)
    inputs, traj = dataset_inputs(data)
    train_idx, test_idx = split(len(inputs), config.seed)
    net = ReachSurrogateNet(HIDDEN, config.activation)
    net.set_normalisation(inputs[train_idx], traj[train_idx])
    x = torch.as_tensor(inputs[train_idx], dtype=torch.float32)
    y = torch.as_tensor(traj[train_idx], dtype=torch.float32)
    opt = torch.optim.Adam(
        net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    steps_per_epoch = -(-len(x) // config.batch_size)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(
        opt, T_max=config.epochs * steps_per_epoch, eta_min=config.final_learning_rate
    )
    gen = torch.Generator().manual_seed(config.seed)
    net.train()
    for epoch in range(config.epochs):
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for i in range(0, len(x), config.batch_size):
            b = perm[i : i + config.batch_size]
            loss = torch.mean(torch.sum((net(x[b]) - y[b]) ** 2, dim=2))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(b)
        if progress:
            progress(
                epoch + 1, config.epochs, 100 * np.sqrt(total / len(x)), sched.get_last_lr()[0]
            )
    net.eval()
    test_pred = predict(net, inputs[test_idx])
    test_errors = errors(test_pred, traj[test_idx])
    by_nuisance = errors_by_nuisance(
        test_pred, traj[test_idx], inputs[test_idx], data["start_centre"]
    )
    train_errors = errors(predict(net, inputs[train_idx]), traj[train_idx])
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_dir / WEIGHTS_FILE) as tmp:
        torch.save(net.state_dict(), tmp)
    wall = time.perf_counter() - t0
    card = make_card(
        data,
        data_path,
        config,
        len(train_idx),
        len(test_idx),
        test_errors,
        train_errors,
        wall,
        file_sha256(out_dir / WEIGHTS_FILE),
        by_nuisance,
    )
    SurrogateCard(card, str(out_dir / CARD_FILE))  # the loader's checks hold for what is written
    with atomic_path(out_dir / CARD_FILE) as tmp:
        tmp.write_text(json.dumps(card, indent=1) + "\n")
    return card
