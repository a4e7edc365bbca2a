"""``hrc simulate --out``: summary.json carries the task figures of a solo_robot run."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_solo_robot_summary_has_the_task_figures(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "diagrams.cli",
            "simulate",
            "scenarios/test_small.yaml",
            "--set",
            "scene.cube_count=1",
            "--set",
            "scene.cubes=[[-0.20, 0.05, 0.4]]",
            "--set",
            "supervisor.method=!SoloRobot {}",
            "--duration",
            "10",
            "--out",
            str(tmp_path),
            "--quiet",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "task done: 1 cube in the box" in result.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["method"] == "solo_robot" and summary["seed"] == 1
    assert summary["success"] is True and summary["cubes_in_box"] == 1
    assert 3.0 < summary["T"] < 5.0
    assert summary["conflicts"] == 0
    assert isinstance(summary["min_separation"], float)
    robot = summary["phases"]["robot"]
    assert [row[0] for row in robot] == [
        "idle",
        "reach",
        "grasp",
        "transport",
        "release",
        "retreat",
    ]
    assert all(len(row) == 4 for row in robot)
    assert robot[-1][2] - robot[1][1] == summary["T"]
    assert summary["phases"]["human"][0][0] == "idle"
