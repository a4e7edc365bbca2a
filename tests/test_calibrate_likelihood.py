"""Choosing the likelihood's tolerances: held-out reaches only, scores that can tell them apart."""

import numpy as np
import pytest

from diagrams.calibrate_likelihood import calibration_table, held_out_reaches, main, score
from diagrams.train_surrogate import split
from systems.grid_abc import GridAbc


def test_the_held_out_reaches_are_the_test_split_only():
    n = 500
    idx = held_out_reaches({"trajectories": np.zeros((n, 1))}, 40, seed=1)
    train, test = split(n, 0)
    assert len(idx) == 40 and set(idx) <= set(test) and not set(idx) & set(train)
    again = held_out_reaches({"trajectories": np.zeros((n, 1))}, 40, seed=1)
    np.testing.assert_array_equal(idx, again)


def test_a_sharp_tolerance_scores_the_grids_own_rows_better_than_a_blunt_one():
    # Observed reaches that are rows of the grid (their nuisances among the rows' draws): the
    # sharper posterior must put more mass near the truth
    sharp = GridAbc(tolerance=0.01)
    blunt = GridAbc(
        sharp.surrogate, sharp.grid, tolerance=0.2, velocity_tolerance=sharp.velocity_tolerance
    )
    card, grid = sharp.surrogate.card, sharp.grid
    start = grid.to_world(card.start_centre[None])[0]
    cache = sharp.make_cache(start)
    rows = np.random.default_rng(5).choice(sharp.n_rows, 3, replace=False)
    durations = sharp.row_durations(start).numpy()[rows].astype(float)
    data = {
        "trajectories": np.stack([grid.to_base(cache.traj[:, :, r].astype(float)) for r in rows]),
        "targets": grid.cells_base[rows % sharp.n_cells],
        "duration": durations,
    }
    out = score({"sharp": sharp, "blunt": blunt}, data, range(3), 0.0, 1, 0.05)
    for f in (0.3, 0.5):
        logs_sharp, stated, hit = out[("sharp", f)]
        assert logs_sharp.mean() > out[("blunt", f)][0].mean()
        assert np.all((stated >= 0) & (stated <= 1)) and hit.dtype == bool
    rows = calibration_table(np.array([0.1, 0.5, 0.55]), np.array([False, True, True]))
    assert len(rows) == 2 and "2 reaches" in rows[1]


def test_a_missing_dataset_is_one_line_naming_it(tmp_path, capsys):
    missing = tmp_path / "reaches.npz"
    with pytest.raises(SystemExit) as e:
        main(["--data", str(missing)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"--data {missing}: no such dataset (make one with hrc dataset)" in err
    assert "Traceback" not in err
