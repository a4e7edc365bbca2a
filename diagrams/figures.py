"""The paper's Fig. 5, the phase diagram: per method its best run, human and robot lanes of
colour-coded reach / transport / retreat blocks, waiting in its own colour, and beside them a
table of the shown runs' phase durations (PNG and SVG).

Waiting (an agent holding a cube until it may go on: the robot over the box, the person while
the robot occupies it) lies inside a grasp or transport phase; :func:`lane_blocks` cuts it out
of that phase, so a wait is never drawn as a grasp or release, nor hidden under one, for
either agent.

Sized for a README column: the figure is 9 in wide and every label is at least 9 pt, so shown
at about 880 px its text stays at least 9 pt; a block's duration is written in it only where the
label fits at that size (the table has every duration).
"""

from __future__ import annotations

import math
from pathlib import Path

from diagrams.outputs import atomic_path
from diagrams.table import metric, ordered, succeeded

PHASE_COLOURS = {  # the paper's reach / transport / retreat colour code; grasp and release thin
    "reach": "#4C72B0",
    "transport": "#DD8452",
    "retreat": "#55A868",
    "grasp": "#7F7F7F",
    "release": "#7F7F7F",
}
WAITING_COLOUR = "#8172B3"  # waiting, holding a cube (inside a transport or a grasp)
METHOD_NAMES = {
    "solo_human": "solo human",
    "solo_robot": "solo robot",
    "turn_taking": "turn-taking",
    "phase_only": "phase-only",
    "intent": "intent",
    "oracle": "oracle (upper bound)",
}
FIGURE_WIDTH = 9.0  # in: about a README column (880 px at 96 dpi is 9.2 in)
FONT_SIZE = 10.0  # pt, every text of the figure (>= 9 pt at README width)
TABLE_PHASES = ("reach", "transport", "retreat")


def method_name(method: str) -> str:
    """The plain name of a method (``turn_taking``: "turn-taking")."""
    return METHOD_NAMES.get(method, method.replace("_", " "))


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


def waiting_total(summary: dict, agent: str) -> float:
    """The agent's time spent waiting (s): NaN when the summary has no waiting record."""
    waits = (summary.get("waiting") or {}).get(agent) if "waiting" in summary else None
    if waits is None:
        return math.nan
    return float(sum(e - s for s, e in waits))


def mean_durations(summary: dict, agent: str) -> dict[str, float]:
    """Mean duration (s) of each of the agent's reach / transport / retreat phases (NaN: none)."""
    out = {}
    for phase in TABLE_PHASES:
        d = [e - s for name, s, e, _ in summary.get("phases", {}).get(agent, []) if name == phase]
        out[phase] = sum(d) / len(d) if d else math.nan
    return out


def duration_rows(best: dict[str, dict | None]) -> tuple[list[str], list[list[str]]]:
    """The table beside the figure: per method its shown run's T, the mean duration of each
    phase and the total waiting, per agent (s; "-" where the agent has none)."""
    header = ["run", "T"]
    header += [f"{a[0].upper()} {p}" for a in ("human", "robot") for p in (*TABLE_PHASES, "wait")]
    rows = []
    for m, summary in best.items():
        if summary is None:
            rows.append([method_name(m), "no run"] + [""] * (len(header) - 1))
            continue
        _, length = _origin_and_end(summary)
        row = [method_name(m), f"{summary.get('run', '?')}", f"{length:.1f}"]
        for agent in ("human", "robot"):
            means = mean_durations(summary, agent)
            wait = waiting_total(summary, agent)
            if all(math.isnan(v) for v in means.values()):
                row += ["-"] * (len(TABLE_PHASES) + 1)
                continue
            row += ["-" if math.isnan(v) else f"{v:.2f}" for v in means.values()]
            row.append("n/a" if math.isnan(wait) else f"{wait:.1f}")
        rows.append(row)
    return ["method", *header], rows


def lane_blocks(summary: dict, agent: str) -> list[tuple[str, float, float]]:
    """The agent's drawn blocks ``(kind, start, end)`` in time order: its non-idle phases with
    its waiting intervals cut out, and those intervals as ``"waiting"`` (idle stays blank)."""
    waits = sorted(
        (float(s), float(e)) for s, e in (summary.get("waiting") or {}).get(agent, []) if e > s
    )
    blocks = [("waiting", s, e) for s, e in waits]
    for name, start, end, _cube in summary.get("phases", {}).get(agent, []):
        if name not in PHASE_COLOURS:
            continue  # idle: blank
        pieces = [(float(start), float(end))]
        for ws, we in waits:
            pieces = [
                piece
                for s, e in pieces
                for piece in ((s, min(e, ws)), (max(s, we), e))
                if piece[1] > piece[0] + 1e-9
            ]
        blocks += [(name, s, e) for s, e in pieces]
    return sorted(blocks, key=lambda b: (b[1], b[2]))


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


def _label_fits(ax, fig, text: str, width_s: float) -> bool:
    """Whether ``text`` at FONT_SIZE fits across a block ``width_s`` seconds wide."""
    x0, x1 = ax.get_xlim()
    width_pt = ax.get_position().width * fig.get_figwidth() * 72.0 * width_s / (x1 - x0)
    return width_pt >= 0.6 * FONT_SIZE * len(text) + 4.0


def _draw_phase_diagram(summaries: dict[str, list[dict]], plt):
    from matplotlib.patches import Patch

    methods = ordered(summaries)  # the table's column order
    best = {m: best_run(summaries[m]) for m in methods}
    counts = {m: sum(1 for s in summaries[m] if s) for m in methods}
    spans = {m: _origin_and_end(s) if s else (0.0, 0.0) for m, s in best.items()}
    x_max = max([length for _, length in spans.values()] + [1.0]) * 1.02
    # Heights in inches, top to bottom: title and legend, the lanes, the x label, the table.
    head_h, lane_h, gap_h = 0.9, 1.05, 0.7
    table_h = 0.3 * (len(methods) + 1) + 0.3
    fig_h = head_h + lane_h * len(methods) + gap_h + table_h
    fig = plt.figure(figsize=(FIGURE_WIDTH, fig_h))
    lanes = fig.add_gridspec(
        len(methods),
        1,
        hspace=0.6,
        left=0.09,
        right=0.99,
        top=1 - head_h / fig_h,
        bottom=(table_h + gap_h) / fig_h,
    )
    axes = [fig.add_subplot(lanes[i, 0]) for i in range(len(methods))]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    for ax, m in zip(axes, methods, strict=True):
        summary = best[m]
        ax.set_yticks([1, 0], ["human", "robot"])
        ax.set_ylim(-0.6, 1.6)
        ax.set_xlim(0, x_max)
        ax.tick_params(labelsize=FONT_SIZE)
        if ax is not axes[-1]:
            ax.tick_params(labelbottom=False)
        if summary is None:
            ax.set_title(f"{method_name(m)}: no run", loc="left", fontsize=FONT_SIZE)
            continue
        start, length = spans[m]
        for lane, agent in [(1, "human"), (0, "robot")]:
            for name, s, e in lane_blocks(summary, agent):
                thin = name in ("grasp", "release")
                height = 0.3 if thin else 0.8
                ax.broken_barh(
                    [(s - start, e - s)],
                    (lane - height / 2, height),
                    facecolor=WAITING_COLOUR if name == "waiting" else PHASE_COLOURS[name],
                    edgecolor="white",
                    linewidth=0.5,
                    label=name,
                )
                label = f"{e - s:.1f}"
                if name != "waiting" and not thin and _label_fits(ax, fig, label, e - s):
                    ax.text(
                        (s + e) / 2 - start,
                        lane,
                        label,
                        ha="center",
                        va="center",
                        fontsize=FONT_SIZE,
                        color="white",
                    )
        ax.axvline(length, color="k", lw=0.8, ls="--")
        run = summary.get("run", "?")
        title = (
            f"{method_name(m)}: run {run} (seed {summary.get('seed')}), the best of "
            f"{counts[m]}: T = {length:.2f} s"
        )
        fd = metric(summary, "FD")
        if math.isfinite(fd):
            title += f", FD = {fd:.2f} s"
        if not succeeded(summary):
            title += f" - FAILED: {summary.get('failure', '')}"
        ax.set_title(title, loc="left", fontsize=FONT_SIZE)
    axes[-1].set_xlabel("time since the first motion (s)", fontsize=FONT_SIZE)
    header, rows = duration_rows(best)
    tab_ax = fig.add_axes((0.01, 0.01, 0.98, (table_h - 0.3) / fig_h))
    tab_ax.axis("off")
    table = tab_ax.table(cellText=rows, colLabels=header, loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(FONT_SIZE)
    table.scale(1.0, 1.35)
    for (_row, col), cell in table.get_celld().items():
        cell.set_edgecolor("#BBBBBB")
        if col == 0:
            cell.set_text_props(ha="left")
            cell.PAD = 0.03
    table.auto_set_column_width(list(range(len(header))))
    tab_ax.set_title(
        "The shown runs (s): T; mean reach, transport and retreat; total waiting "
        "(H human, R robot)",
        loc="left",
        fontsize=FONT_SIZE,
    )
    handles = [Patch(color=PHASE_COLOURS[k], label=k) for k in ("reach", "transport", "retreat")]
    handles += [
        Patch(color=PHASE_COLOURS["grasp"], label="grasp / release"),
        Patch(color=WAITING_COLOUR, label="waiting, holding a cube"),
    ]
    fig.suptitle(
        "Each method's best run (its smallest T); idle is blank",
        x=0.01,
        y=1 - 0.06 / fig_h,
        ha="left",
        va="top",
        fontsize=FONT_SIZE,
    )
    fig.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.0, 1 - 0.3 / fig_h),
        ncol=5,
        fontsize=FONT_SIZE,
        frameon=False,
        handlelength=1.2,
        columnspacing=1.0,
    )
    return fig
