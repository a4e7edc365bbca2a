"""Calibration of per-cube probabilities: expected calibration error and reliability diagrams.

A method is calibrated when, of the reaches where it gives its top cube probability ``p``, a
fraction ``p`` end at that cube. Two forms, both over :data:`BINS` equal-width bins of the
probability (Naeini, Cooper & Hauskrecht 2015; Guo et al. 2017):

* ``ece`` (top cube): bins of the top cube's probability; per bin ``|accuracy - mean
  probability|``, weighted by the bin's share of the reaches;
* ``ece_all`` (every cube): every (reach, cube) pair's probability against whether that cube
  is the target, the same weighted gap.

Intervals: 95 % percentiles of the same statistic over layout-resampled replicates (whole
layouts, as the accuracy's intervals). A deterministic baseline (probability 1 on one cube) has
``ece = 1 - accuracy``.
"""

from __future__ import annotations

import numpy as np

from diagrams.outputs import save_figure

BINS = 10


def _bin(p: np.ndarray) -> np.ndarray:
    return np.minimum((np.asarray(p) * BINS).astype(int), BINS - 1)


def _per_layout_bins(conf, hit, layouts):
    """Per layout and bin: count, sum of probabilities, sum of hits ``(L, ..., BINS)`` each;
    ``conf`` and ``hit`` are ``(R, ..., K)`` (K pairs per reach, summed)."""
    ids = np.unique(layouts)
    b = _bin(conf)
    onehot = b[..., None] == np.arange(BINS)  # (R, ..., K, BINS)
    n = onehot.sum(axis=-2)
    s_conf = (onehot * conf[..., None]).sum(axis=-2)
    s_hit = (onehot * hit[..., None]).sum(axis=-2)
    group = np.searchsorted(ids, layouts)
    out = []
    for a in (n, s_conf, s_hit):
        acc = np.zeros((len(ids), *a.shape[1:]))
        np.add.at(acc, group, a)
        out.append(acc)
    return out


def _ece(n, s_conf, s_hit) -> np.ndarray:
    total = n.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        gap = np.where(n > 0, np.abs(s_hit - s_conf), 0.0)
    return gap.sum(axis=-1) / np.maximum(total, 1)


def ece_with_interval(conf, hit, layouts, n_boot: int, seed: int):
    """(ece, lo, hi), each ``conf.shape[1:-1]``, for probabilities ``conf`` and outcomes
    ``hit`` ``(R, ..., K)``, resampling whole layouts."""
    n, s_conf, s_hit = _per_layout_bins(np.asarray(conf, float), np.asarray(hit, float), layouts)
    point = _ece(n.sum(0), s_conf.sum(0), s_hit.sum(0))
    rng = np.random.default_rng([seed, 991])
    pick = rng.integers(len(n), size=(n_boot, len(n)))
    reps = np.stack([_ece(n[p].sum(0), s_conf[p].sum(0), s_hit[p].sum(0)) for p in pick])
    return point, np.percentile(reps, 2.5, axis=0), np.percentile(reps, 97.5, axis=0)


def top_cube(probs: np.ndarray, targets: np.ndarray):
    """(top probability, hit) ``(R, F, 1)`` from probabilities ``(R, F, m)``."""
    top = probs.max(axis=-1, keepdims=True)
    hit = np.argmax(probs, axis=-1)[..., None] == targets[:, None, None]
    return top, hit


def every_cube(probs: np.ndarray, targets: np.ndarray):
    """(probability, is-target) ``(R, F, m)``."""
    m = probs.shape[-1]
    hit = np.arange(m)[None, None, :] == targets[:, None, None]
    return probs, np.broadcast_to(hit, probs.shape)


def calibration_columns(probs, targets, layouts, n_boot: int, seed: int) -> dict[str, np.ndarray]:
    """``ece``, ``ece_lo``, ``ece_hi``, ``ece_all``, ``ece_all_lo``, ``ece_all_hi`` per fraction
    for one method's probabilities ``(R, F, m)``."""
    out = {}
    for name, (c, h) in (
        ("ece", top_cube(probs, targets)),
        ("ece_all", every_cube(probs, targets)),
    ):
        e, lo, hi = ece_with_interval(c, h, layouts, n_boot, seed)
        out.update({name: e, f"{name}_lo": lo, f"{name}_hi": hi})
    return out


def reliability(conf: np.ndarray, hit: np.ndarray):
    """(mean probability, accuracy, count) per bin (NaN where the bin is empty)."""
    conf, hit = np.asarray(conf, float).reshape(-1), np.asarray(hit, float).reshape(-1)
    b = _bin(conf)
    n = np.bincount(b, minlength=BINS).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(b, conf, BINS) / n
        acc = np.bincount(b, hit, BINS) / n
    return mean_p, acc, n


def plot_reliability(curves: dict[str, tuple], title: str, path) -> None:
    """Reliability diagram: accuracy against the top cube's probability, one line per method
    (``curves``: method -> (conf, hit) arrays)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for i, (method, (conf, hit)) in enumerate(curves.items()):
        mean_p, acc, n = reliability(conf, hit)
        ok = n > 0
        ax.plot(mean_p[ok], acc[ok], marker="o", ms=3, lw=1.4, color=f"C{i}", label=method)
    ax.set_xlabel("top cube's probability")
    ax.set_ylabel("frequency it is the target")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
