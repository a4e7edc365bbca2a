"""Helpers shared by tests: scripted motions (joint waypoints found by the models' own IK) and
running the ``hrc`` command line."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from diagrams import layout
from models import human_model


def human_carry_waypoints(scenario, cube_index: int = 0) -> list[list[float]]:
    """Rows [t, q...]: the hand goes to the cube (t 1.5-2.0), lifts it 25 cm (3.0), passes over
    the box wall (3.8), lowers to the release point (4.2-4.6) and returns home (5.6)."""
    X = layout.human_base_pose(scenario)
    x, y = scenario.scene.cubes[cube_index][:2]
    cube = np.array([x, y, scenario.scene.cube_size / 2])
    release = layout.box_release_point(scenario.scene)
    home = np.asarray(scenario.human.home_posture)
    q_grasp = human_model.human_hand_ik(cube, X, q_seed=home)[1]
    q_lift = human_model.human_hand_ik(cube + [0, 0, 0.25], X, q_seed=q_grasp)[1]
    q_over = human_model.human_hand_ik(release + [0, 0, 0.12], X, q_seed=q_lift)[1]
    q_box = human_model.human_hand_ik(release, X, q_seed=q_over)[1]
    return [
        [0.0, *home],
        [1.5, *q_grasp],
        [2.0, *q_grasp],
        [3.0, *q_lift],
        [3.8, *q_over],
        [4.2, *q_box],
        [4.6, *q_box],
        [5.6, *home],
    ]


REPO = Path(__file__).resolve().parents[1]


def run_hrc(*args, cwd=REPO, timeout: float = 300):
    """``hrc ARGS`` in a subprocess (``python -m diagrams.cli``), output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "diagrams.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
