"""The phase diagram: waiting in its own colour, the shown run named, the duration table, and
text readable at README width."""

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from diagrams import figures  # noqa: E402

README_WIDTH_IN = 880 / 96  # a README column: about 880 CSS px


def _run(run: int, T: float, waits: bool = True) -> dict:
    human = [
        ["idle", 0.0, 1.0, -1],
        ["reach", 1.0, 2.0, 3],
        ["grasp", 2.0, 3.5, 3],  # 1.2 s of it waiting at the box
        ["transport", 3.5, 5.0, 3],
        ["release", 5.0, 5.2, 3],
        ["retreat", 5.2, 6.0, 3],
    ]
    robot = [
        ["idle", 0.0, 1.5, -1],
        ["reach", 1.5, 2.5, 5],
        ["grasp", 2.5, 2.7, 5],
        ["transport", 2.7, 6.0, 5],  # 2 s of it holding the lifted cube
        ["release", 6.0, 6.2, 5],
        ["retreat", 6.2, 1.0 + T, 5],
    ]
    summary = {
        "method": "intent",
        "seed": run,
        "run": run,
        "success": True,
        "T": T,
        "first_motion": 1.0,
        "cubes_in_box": 2,
        "FD": -1.0,
        "phases": {"human": human, "robot": robot},
    }
    if waits:
        summary["waiting"] = {"human": [[2.2, 3.4]], "robot": [[3.0, 5.0]]}
    return summary


def _figure(summaries):
    fig = figures._draw_phase_diagram(summaries, plt)
    fig.canvas.draw()
    return fig


def test_waiting_is_drawn_in_its_own_colour_inside_its_phase():
    fig = _figure({"intent": [_run(0, 7.5), _run(1, 6.5)]})
    waiting = to_rgba(figures.WAITING_COLOUR)
    assert waiting not in {to_rgba(c) for c in figures.PHASE_COLOURS.values()}
    bars = [
        (c.get_paths()[0].vertices[:, 0].min(), c.get_paths()[0].vertices[:, 0].max())
        for ax in fig.axes
        for c in ax.collections
        if tuple(c.get_facecolor()[0]) == pytest.approx(waiting)
    ]
    # The best run's two waits (times from its first motion at 1 s), and nothing else.
    assert sorted(bars) == [pytest.approx((1.2, 2.4)), pytest.approx((2.0, 4.0))]
    plt.close(fig)


def test_lane_blocks_cut_waiting_out_of_grasp_and_transport_for_both_agents():
    run = _run(0, 7.5)
    human = figures.lane_blocks(run, "human")
    assert [(k, pytest.approx(s), pytest.approx(e)) for k, s, e in human] == [
        ("reach", 1.0, 2.0),
        ("grasp", 2.0, 2.2),
        ("waiting", 2.2, 3.4),
        ("grasp", 3.4, 3.5),
        ("transport", 3.5, 5.0),
        ("release", 5.0, 5.2),
        ("retreat", 5.2, 6.0),
    ]
    robot = figures.lane_blocks(run, "robot")
    assert [(k, pytest.approx(s), pytest.approx(e)) for k, s, e in robot][2:5] == [
        ("transport", 2.7, 3.0),
        ("waiting", 3.0, 5.0),
        ("transport", 5.0, 6.0),
    ]
    # A wait over a grasp and a release together leaves neither drawn under it.
    run["waiting"]["human"] = [[1.9, 5.3]]
    kinds = [(k, s, e) for k, s, e in figures.lane_blocks(run, "human")]
    assert [k for k, _, _ in kinds] == ["reach", "waiting", "retreat"]
    # Without waiting records the phases are drawn whole.
    assert [k for k, _, _ in figures.lane_blocks(_run(0, 7.5, waits=False), "human")] == [
        "reach", "grasp", "transport", "release", "retreat"
    ]  # fmt: skip


def _bars(fig, colour):
    """(lane, start, end) of the bars of ``colour``: lane 1 the person's, 0 the robot's."""
    out = []
    for ax in fig.axes:
        for c in ax.collections:
            if tuple(c.get_facecolor()[0]) == pytest.approx(to_rgba(colour)):
                v = c.get_paths()[0].vertices
                out.append((round(v[:, 1].mean()), v[:, 0].min(), v[:, 0].max()))
    return sorted(out)


def test_no_grasp_or_release_bar_is_drawn_where_an_agent_waits():
    fig = _figure({"intent": [_run(0, 7.5)]})
    grey = _bars(fig, figures.PHASE_COLOURS["grasp"])
    # From the first motion at 1 s: the robot's grasp and release; the person's grasp before
    # and after its wait (1.0-1.2, 2.4-2.5) and its release.
    expected = [(0, 1.5, 1.7), (0, 5.0, 5.2), (1, 1.0, 1.2), (1, 2.4, 2.5), (1, 4.0, 4.2)]
    assert grey == [(lane, pytest.approx(s), pytest.approx(e)) for lane, s, e in expected]
    waits = _bars(fig, figures.WAITING_COLOUR)
    assert waits == [(0, pytest.approx(2.0), pytest.approx(4.0)), (1, pytest.approx(1.2),
                     pytest.approx(2.4))]  # fmt: skip
    for lane, lo, hi in waits:  # nothing else drawn under or over a wait in its lane
        for colour in figures.PHASE_COLOURS.values():
            for other, s, e in _bars(fig, colour):
                assert other != lane or e <= lo + 1e-9 or s >= hi - 1e-9
    plt.close(fig)


def test_the_figure_names_the_run_it_shows_and_why():
    fig = _figure({"intent": [_run(0, 7.5), _run(1, 6.5), _run(2, 9.0)]})
    texts = [t.get_text() for t in fig.findobj(Text)]
    assert any(t.startswith("intent: run 1 (seed 1), the best of 3: T = 6.50 s") for t in texts)
    assert any("Each method's best run" in t for t in texts)
    plt.close(fig)


def test_every_text_is_at_least_9_pt_at_readme_width():
    fig = _figure({"turn_taking": [_run(0, 7.5)], "intent": [_run(1, 6.5)]})
    scale = README_WIDTH_IN / fig.get_figwidth()
    texts = [t for t in fig.findobj(Text) if t.get_visible()]
    texts += [
        c.get_text() for ax in fig.axes for tab in ax.tables for c in tab.get_celld().values()
    ]
    sizes = {t.get_text(): t.get_fontsize() for t in texts if t.get_text().strip()}
    assert "human" in sizes and "robot" in sizes and "method" in sizes  # lanes and table
    small = {text: size for text, size in sizes.items() if size * scale < 9.0}
    assert not small
    plt.close(fig)


def test_the_duration_table_has_each_agents_means_and_waiting():
    header, rows = figures.duration_rows({"intent": _run(0, 7.5), "solo_robot": None})
    assert header == [
        "method",
        "run",
        "T",
        "H reach",
        "H transport",
        "H retreat",
        "H wait",
        "R reach",
        "R transport",
        "R retreat",
        "R wait",
    ]
    intent, missing = rows
    assert intent == [
        "intent",
        "0",
        "7.5",
        "1.00",
        "1.50",
        "0.80",
        "1.2",
        "1.00",
        "3.30",
        "2.30",
        "2.0",
    ]
    assert missing[:2] == ["solo robot", "no run"]
    old = _run(0, 7.5, waits=False)  # a summary from before waiting was recorded
    assert math.isnan(figures.waiting_total(old, "human"))
    assert figures.duration_rows({"intent": old})[1][0][6] == "n/a"


def test_rows_follow_the_tables_method_order_and_name_the_oracle_an_upper_bound():
    summaries = {m: [_run(0, 7.5)] for m in ("oracle", "intent", "phase_only", "solo_robot")}
    fig = _figure(summaries)
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_title(loc="left")]
    assert [t.split(":")[0] for t in titles[:4]] == [
        "solo robot", "phase-only", "intent", "oracle (upper bound)"
    ]  # fmt: skip
    plt.close(fig)
