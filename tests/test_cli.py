"""``hrc simulate``: the replay, summary.json, and one-line errors for bad input."""

import base64
import json
import re

import pytest
from scripts import run_hrc

from diagrams.cli import main


def test_simulate_writes_an_offline_replay_and_a_summary(tmp_path):
    html, out = tmp_path / "out.html", tmp_path / "d"
    result = run_hrc(
        "simulate", "scenarios/test_small.yaml", "--html", str(html), "--out", str(out), "--quiet"
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert {"sim_time", "wall_time", "real_time_factor"} <= set(summary)
    assert summary["sim_time"] == 2.0
    assert summary["real_time_factor"] > 0
    text = html.read_text()
    assert len(text) > 100_000  # the viewer and the scene are inlined
    # No network resource: no script, stylesheet, image, CSS url() or module import from a URL
    # (the viewer's code mentions URLs only in links a user could click).
    remote = r"""["']?(https?:)?//"""
    assert not re.search(r"<script[^>]*\ssrc\s*=\s*" + remote, text)
    assert not re.search(r"<link[^>]*\shref\s*=\s*" + remote, text)
    assert not re.search(r"<img[^>]*\ssrc\s*=\s*" + remote, text)
    assert not re.search(r"url\(\s*" + remote, text)
    assert not re.search(r"""(import\s*\(|from)\s*["'](https?:)?//""", text)
    # The scene and its animation are embedded as base64 msgpack commands.
    payload = b"".join(
        base64.b64decode(chunk)
        for chunk in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", text)
    )
    assert b"cube_00" in payload and b"human" in payload and b"ur5e" in payload
    assert b"set_animation" in payload


def test_bad_field_exits_2_with_a_one_line_reason(tmp_path):
    result = run_hrc("simulate", "scenarios/test_small.yaml", "--set", "human.heigth=1.6")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "human.heigth: unknown field" in lines[0]
    assert "Traceback" not in result.stderr


def test_missing_scenario_file_exits_2():
    result = run_hrc("simulate", "scenarios/nope.yaml")
    assert result.returncode == 2
    assert "no such scenario file" in result.stderr


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("estimator.kernel=boxcar", "estimator.kernel"),
        ("estimator.tolerance=0", "estimator.tolerance"),
        ("human.height=1.62", "human.height"),
    ],
)
def test_bad_estimator_setting_of_the_intent_scenario_exits_2_in_one_line(override, field):
    result = run_hrc("simulate", "scenarios/intent.yaml", "--set", override, "--quiet")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    # The field comes from the --set, so the --set is blamed, not the file.
    assert lines[0].startswith(f"hrc: error: --set {override}: {field}: ")
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("estimator.durations=[0.3, 0.9]", "estimator.durations"),
        ("estimator.window=500", "estimator.window"),
        ("estimator.fallback_quantile=0", "estimator.fallback_quantile"),
    ],
)
def test_bad_estimator_setting_exits_2_in_one_line_in_process(capsys, repo, override, field):
    path = str(repo / "scenarios/intent.yaml")
    assert main(["simulate", path, "--set", override, "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"hrc: error: --set {override}: {field}: ")


def test_an_error_in_a_field_the_file_set_blames_the_file(capsys, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("supervisor: {method: !Intent {}}\nestimator: {window: 0}\n")
    assert main(["simulate", str(path), "--set", "estimator.tolerance=0.02", "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"hrc: error: {path}: estimator.window: must be at least 1, got 0"]


def test_coverage_error_of_an_offline_tool_exits_2_in_one_line(capsys, tmp_path):
    # The default scenario holds (no estimator), so the evaluation's own surrogate check fails.
    argv = ["evaluate-intent", "--set", "human.height=1.62", "--layouts", "1", "--workers", "1"]
    assert main([*argv, "--quiet", "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert "the surrogate was trained for a person of height 1.690 m, not 1.620 m" in lines[0]
