"""The paper's Fig. 5, the phase diagram: per method its best run, human and robot lanes of
colour-coded reach / transport / retreat blocks labelled with their durations (PNG and SVG).
"""

from __future__ import annotations

import math
from pathlib import Path

from diagrams.outputs import atomic_path
from diagrams.table import metric, succeeded

PHASE_COLOURS = {  # the paper's reach / transport / retreat colour code; grasp and release thin
    "reach": "#4C72B0",
    "transport": "#DD8452",
    "retreat": "#55A868",
    "grasp": "#7F7F7F",
    "release": "#7F7F7F",
}


def best_run(runs: list[dict]) -> dict | None:
    """The successful run with the smallest T; else the run with the most cubes boxed."""
    done = [s for s in runs if s and succeeded(s) and math.isfinite(metric(s, "T"))]
    if done:
        return min(done, key=lambda s: metric(s, "T"))
    rest = [s for s in runs if s]
    return max(rest, key=lambda s: metric(s, "cubes_in_box") or 0, default=None)


def _origin_and_end(summary: dict) -> tuple[float, float]:
    """The task's start (first motion) and its length T, from the summary or its phases."""
    rows = [r for agent in summary.get("phases", {}).values() for r in agent if r[0] != "idle"]
    start = metric(summary, "first_motion")
    if not math.isfinite(start):
        start = min((r[1] for r in rows), default=0.0)
    length = metric(summary, "T")
    if not math.isfinite(length):
        length = max((r[2] for r in rows), default=start) - start
    return start, length


def plot_phase_diagram(summaries: dict[str, list[dict]], path) -> list[Path]:
    """The paper's Fig. 5: one row per method (its best run), human and robot lanes,
    colour-coded reach/transport/retreat blocks labelled with their durations; PNG and SVG
    (``path`` with either suffix; SVG text kept as text)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    paths = [path.with_suffix(".png"), path.with_suffix(".svg")]
    with plt.rc_context({"svg.fonttype": "none"}):
        fig = _draw_phase_diagram(summaries, plt)
        for p in paths:
            with atomic_path(p, suffix=p.suffix) as tmp:
                fig.savefig(tmp, dpi=150, format=p.suffix[1:])
    plt.close(fig)
    return paths


def _draw_phase_diagram(summaries: dict[str, list[dict]], plt):
    from matplotlib.patches import Patch

    methods = list(summaries)
    best = {m: best_run(summaries[m]) for m in methods}
    spans = {m: _origin_and_end(s) if s else (0.0, 0.0) for m, s in best.items()}
    x_max = max([length for _, length in spans.values()] + [1.0]) * 1.02
    fig, axes = plt.subplots(
        len(methods), 1, figsize=(16, 1.4 * len(methods) + 0.9), sharex=True, squeeze=False
    )
    for ax, m in zip(axes[:, 0], methods, strict=True):
        summary = best[m]
        ax.set_yticks([1, 0], ["human", "robot"])
        ax.set_ylim(-0.6, 1.6)
        ax.set_xlim(0, x_max)
        if summary is None:
            ax.set_title(f"{m}: no run", loc="left", fontsize=9)
            continue
        start, length = spans[m]
        for lane, agent in [(1, "human"), (0, "robot")]:
            for name, s, e, _cube in summary.get("phases", {}).get(agent, []):
                if name not in PHASE_COLOURS:
                    continue  # idle: blank
                thin = name in ("grasp", "release")
                height = 0.3 if thin else 0.8
                ax.broken_barh(
                    [(s - start, e - s)],
                    (lane - height / 2, height),
                    facecolor=PHASE_COLOURS[name],
                    edgecolor="white",
                    linewidth=0.5,
                )
                if not thin and (e - s) >= 0.01 * x_max:
                    wide = (e - s) >= 0.035 * x_max  # room for the label across the block
                    ax.text(
                        (s + e) / 2 - start,
                        lane,
                        f"{e - s:.2f}",
                        ha="center",
                        va="center",
                        fontsize=6 if wide else 5,
                        rotation=0 if wide else 90,
                        color="white",
                    )
        ax.axvline(length, color="k", lw=0.8, ls="--")
        title = (
            f"{m}: run {summary.get('run', '?')} (seed {summary.get('seed')}), T = {length:.2f} s"
        )
        fd = metric(summary, "FD")
        if math.isfinite(fd):
            title += f", FD = {fd:.2f} s"
        if not succeeded(summary):
            title += f" - FAILED: {summary.get('failure', '')}"
        ax.set_title(title, loc="left", fontsize=9)
    axes[-1, 0].set_xlabel("time since the first motion (s)")
    fig.legend(
        handles=[Patch(color=PHASE_COLOURS[k], label=k) for k in ("reach", "transport", "retreat")]
        + [Patch(color=PHASE_COLOURS["grasp"], label="grasp / release")],
        loc="upper right",
        ncol=4,
        fontsize=8,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig
