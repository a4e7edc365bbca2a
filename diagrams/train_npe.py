"""Training the neural posterior estimator (``hrc train-npe``), and its card.

The simulator is the ABC's own: reach draws (target, start, duration) from the dataset's
generator entry point, :func:`diagrams.dataset.draw_chunk` (the same nuisance priors as the
surrogate's dataset: a change there is picked up by the next training), and hand trajectories
from the shipped surrogate (:func:`systems.reach_surrogate.load_surrogate`), the simulator the
ABC's likelihood compares against, so both estimators see one model of the person. Each reach
gives :attr:`NpeTrainConfig.prefixes` prefixes: an elapsed time uniform from one frame to 110 %
of the reach's duration, the onset known to within a uniform +-1.5 frames (the detector's
back-dating), mocap noise of the scenario's standard deviation on every point and on the
start. The parameter is the target's ``(x, y)`` (base frame); the flow is sbi's MAF
(:func:`systems.npe_posterior.build_estimator`), trained by sbi's NPE (maximum likelihood,
early stopping on a 10 % validation split) under a uniform box prior over the grid.

Writes ``npe.pt`` (the density estimator's ``state_dict``) and ``card.json`` (sizes, feature
layout, the draws, the surrogate's sha256, validation loss, epochs, wall time, the weights'
sha256).
"""

from __future__ import annotations

import dataclasses as dc
import json
import pathlib
import time

import numpy as np
import torch

from diagrams.adapters import mocap_params
from diagrams.dataset import DURATION_RANGE, START_HALF_WIDTHS, dataset_spec, draw_chunk
from diagrams.outputs import atomic_path, writable_folder
from models import SURROGATE_DIR
from systems.human_arm_generator import N_SAMPLES, SAMPLE_RATE
from systems.npe_posterior import (
    CARD_FILE,
    N_FEATURES,
    POINTS,
    VELOCITY_SPAN,
    WEIGHTS_FILE,
    batch_features,
    build_estimator,
    sha256,
)
from systems.reach_surrogate import load_surrogate

ONSET_ERROR_FRAMES = 1.5  # uniform +- this many frames
_STREAM = 8131


@dc.dataclass(frozen=True)
class NpeTrainConfig:
    """What :func:`train_npe` runs (``reaches`` x ``prefixes`` training pairs)."""

    reaches: int = 20_000
    prefixes: int = 4
    epochs: int = 80  # at most; early stopping after ``patience`` epochs without improvement
    patience: int = 8
    batch_size: int = 512
    learning_rate: float = 1e-3
    hidden: int = 64
    transforms: int = 4
    seed: int = 0
    threads: int = 1  # torch threads (two spin against other work on a shared 2-core machine)


def simulate(scenario, config: NpeTrainConfig, surrogate=None):
    """(theta ``(N, 2)``, features ``(N, N_FEATURES)``) of the training pairs."""
    surrogate = surrogate or load_surrogate()
    spec = dataset_spec(scenario, config.reaches, config.seed)
    draws = [draw_chunk(spec, k) for k in range(spec.n_chunks)]
    targets = np.concatenate([d["targets"] for d in draws])
    starts = np.concatenate([d["starts"] for d in draws])
    durations = np.concatenate([d["duration"] for d in draws])
    shapes = np.concatenate([d["shape"] for d in draws])  # the nuisances, as the ABC's rows
    traj = np.concatenate(
        [
            surrogate.trajectories(
                starts[i : i + 4096],
                targets[i : i + 4096],
                durations[i : i + 4096],
                shapes[i : i + 4096],
            )
            for i in range(0, len(targets), 4096)
        ]
    )
    rng = np.random.default_rng([config.seed, _STREAM])
    idx = np.repeat(np.arange(len(targets)), config.prefixes)
    n = len(idx)
    noise = mocap_params(scenario).noise
    d = durations[idx]
    elapsed = rng.uniform(1.0 / SAMPLE_RATE, 1.1 * d)
    onset = rng.uniform(-ONSET_ERROR_FRAMES, ONSET_ERROR_FRAMES, n) / SAMPLE_RATE
    times = np.broadcast_to(np.arange(N_SAMPLES) / SAMPLE_RATE, (n, N_SAMPLES))
    points = traj[idx] + rng.normal(0.0, noise, (n, N_SAMPLES, 3))
    start = traj[idx, 0] + rng.normal(0.0, noise, (n, 3))
    x = batch_features(times, points, onset, start, onset + elapsed)
    return targets[idx, :2], x


def train_npe(scenario, out, config: NpeTrainConfig | None = None, log=print) -> dict:
    """Simulates, trains and writes the weights and card into ``out``; returns the card."""
    import sbi
    from sbi.inference import NPE
    from sbi.utils import BoxUniform

    config = config or NpeTrainConfig()
    out = writable_folder(out)
    torch.manual_seed(config.seed)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        t0 = time.perf_counter()
        theta, x = simulate(scenario, config)
        t_sim = time.perf_counter() - t0
        log(f"simulated {len(theta)} prefixes in {t_sim:.1f} s")
        theta_t = torch.as_tensor(theta, dtype=torch.float32)
        x_t = torch.as_tensor(x, dtype=torch.float32)
        lo, hi = theta.min(axis=0) - 0.05, theta.max(axis=0) + 0.05
        prior = BoxUniform(
            torch.as_tensor(lo, dtype=torch.float32), torch.as_tensor(hi, dtype=torch.float32)
        )

        def builder(batch_theta, batch_x):
            return build_estimator(batch_theta, batch_x, config.hidden, config.transforms)

        # sbi's default tracker writes TensorBoard logs into ./sbi-logs: none kept here.
        inference = NPE(
            prior=prior,
            density_estimator=builder,
            show_progress_bars=False,
            tracker=_NoTracking(),
        )
        inference.append_simulations(theta_t, x_t)
        t1 = time.perf_counter()
        estimator = inference.train(
            training_batch_size=config.batch_size,
            learning_rate=config.learning_rate,
            stop_after_epochs=config.patience,
            max_num_epochs=config.epochs,
        )
        t_train = time.perf_counter() - t1
        summary = inference.summary
    finally:
        torch.set_num_threads(threads)
    weights = out / WEIGHTS_FILE
    with atomic_path(weights, ".pt") as tmp:
        torch.save(estimator.state_dict(), tmp)
    val = summary.get("best_validation_loss", summary.get("best_validation_log_prob", [None]))
    epochs = summary.get("epochs_trained", [None])
    card = {
        "model": {
            "kind": "sbi NPE, masked autoregressive flow",
            "hidden": config.hidden,
            "transforms": config.transforms,
            "theta": ["target_x", "target_y"],
            "theta_frame": "human_base",
            "features": N_FEATURES,
            "feature_layout": (
                f"{POINTS} positions after the onset up to now, relative to the start, displacement over the "
                f"last {VELOCITY_SPAN} s, elapsed s, start (base frame, m)"
            ),
            "weights": WEIGHTS_FILE,
            "weights_sha256": sha256(weights),
            "torch": torch.__version__,
            "sbi": sbi.__version__,
        },
        "simulator": {
            "draws": "diagrams.dataset.draw_chunk",
            "reaches": config.reaches,
            "prefixes_per_reach": config.prefixes,
            "seed": config.seed,
            "duration_range": list(DURATION_RANGE),
            "start_half_widths": list(START_HALF_WIDTHS),
            "trajectories": "surrogate",
            "surrogate_sha256": sha256(SURROGATE_DIR / "surrogate.pt"),
            "mocap_noise_m": mocap_params(scenario).noise,
            "onset_error_frames": ONSET_ERROR_FRAMES,
        },
        "training": {
            **dc.asdict(config),
            "epochs_trained": _last(epochs),
            "best_validation_loss": _last(val),
            "simulate_s": round(t_sim, 1),
            "train_s": round(t_train, 1),
        },
    }
    path = pathlib.Path(out) / CARD_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(card, indent=1) + "\n")
    return card


class _NoTracking:
    """sbi's tracker interface (sbi.utils.tracking), recording nothing."""

    log_dir = ""

    def log_metric(self, name, value, step=None) -> None:
        pass

    def log_metrics(self, metrics, step=None) -> None:
        pass

    def log_params(self, params) -> None:
        pass

    def add_figure(self, name, figure, step=None) -> None:
        pass

    def flush(self) -> None:
        pass


def _last(values):
    if isinstance(values, list | tuple):
        values = values[-1] if values else None
    return None if values is None else float(values)
