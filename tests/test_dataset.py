"""The reach dataset: named arrays, seeded draws, exclusion of misses, resumable chunks, CLI."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from diagrams import dataset
from diagrams.layout import reach_grid
from diagrams.scenario import load_scenario
from systems.reach_nuisance import SHAPE_NAMES, fitts_duration

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(REPO / "scenarios/default.yaml")


def test_dataset_holds_named_arrays_of_valid_reaches_from_documented_ranges(scenario, tmp_path):
    out = tmp_path / "reaches.npz"
    summary = dataset.generate_dataset(scenario, 24, out, workers=1, chunk_size=8)
    assert (summary.requested, summary.computed_chunks) == (24, 3)
    assert summary.valid_fraction >= 0.98
    with np.load(out) as d:
        n = summary.valid
        assert d["trajectories"].shape == (n, 90, 3)
        assert d["targets"].shape == d["starts"].shape == (n, 3)
        assert d["duration"].shape == (n,)
        lo, hi = dataset.DURATION_RANGE
        assert np.all((d["duration"] >= lo) & (d["duration"] <= hi))
        # The nuisances: each shape within its prior's range, the duration Fitts' given the
        # distance (its scatter a standard normal: within 4 sigma)
        assert d["shape"].shape == (n, 4)
        ranges = d["shape_ranges"]
        assert np.all((d["shape"] >= ranges[:, 0]) & (d["shape"] <= ranges[:, 1]))
        assert [str(v) for v in d["shape_names"]] == list(SHAPE_NAMES)
        distance = np.linalg.norm(d["targets"] - d["starts"], axis=1)
        p = dataset.PRIORS
        z = np.log(d["duration"] / fitts_duration(distance, p)) / p.duration_sigma
        assert np.all(np.abs(z[(d["duration"] > lo) & (d["duration"] < hi)]) < 4.0)
        assert np.all(d["final_error"] <= dataset.VALID_DISTANCE)
        np.testing.assert_allclose(d["trajectories"][:, -1], d["targets"], atol=0.03)
        # Each reach starts at its start, inside the start box.
        assert np.linalg.norm(d["trajectories"][:, 0] - d["starts"], axis=1).max() <= 0.001
        assert np.all(np.abs(d["starts"] - d["start_centre"]) <= d["start_half_widths"])
        # Targets lie in their grid cells (base frame), at the grasp height.
        grid = reach_grid(scenario)
        cell = grid.cells_base[d["cell_index"]]
        assert np.all(np.abs(d["targets"][:, :2] - cell[:, :2]) <= grid.spacing / 2 + 1e-12)
        np.testing.assert_allclose(d["targets"][:, 2], grid.z)
        assert str(d["frame"]) == "human_base"
        np.testing.assert_array_equal(d["grid_cells"], grid.cells_base)


def test_reaches_that_miss_their_target_are_counted_and_left_out(scenario, tmp_path, monkeypatch):
    monkeypatch.setattr(dataset, "VALID_DISTANCE", 0.0005)  # stricter than most reaches end
    summary = dataset.generate_dataset(scenario, 16, tmp_path / "r.npz", workers=1, chunk_size=8)
    with np.load(tmp_path / "r.npz") as d:
        assert summary.excluded > 0 and summary.valid == len(d["targets"]) == 16 - summary.excluded
        assert int(d["excluded"]) == summary.excluded
        assert np.all(d["final_error"] <= 0.0005)


def test_an_interrupted_run_keeps_its_chunks_and_resumes(scenario, tmp_path):
    whole = dataset.generate_dataset(scenario, 24, tmp_path / "a.npz", workers=1, chunk_size=8)
    calls = []

    def interrupt_after_first_chunk(done, total):
        calls.append(done)
        if done >= 8:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dataset.generate_dataset(
            scenario, 24, tmp_path / "b.npz", 1, 0, 8, interrupt_after_first_chunk
        )
    assert not (tmp_path / "b.npz").exists()
    chunks = list(dataset.chunk_dir(tmp_path / "b.npz").glob("chunk_*.npz"))
    assert len(chunks) == 1
    with np.load(chunks[0]) as c:  # a chunk records which chunk of which dataset it is
        k = int(chunks[0].stem.split("_")[1])
        assert int(c["chunk_index"]) == k
        spec = dataset.dataset_spec(scenario, 24, 0, 8)
        assert json.loads(str(c["fingerprint"])) == json.loads(json.dumps(spec.fingerprint()))
    resumed = dataset.generate_dataset(scenario, 24, tmp_path / "b.npz", workers=1, chunk_size=8)
    assert (resumed.resumed_chunks, resumed.computed_chunks) == (1, 2)
    assert whole.valid == resumed.valid
    with np.load(tmp_path / "a.npz") as a, np.load(tmp_path / "b.npz") as b:
        np.testing.assert_array_equal(a["trajectories"], b["trajectories"])
        np.testing.assert_array_equal(a["targets"], b["targets"])


def test_chunks_of_another_dataset_are_refused(scenario, tmp_path):
    dataset.generate_dataset(scenario, 4, tmp_path / "r.npz", workers=1, chunk_size=4)
    with pytest.raises(ValueError, match="another dataset"):
        dataset.generate_dataset(scenario, 4, tmp_path / "r.npz", workers=1, seed=1, chunk_size=4)


@pytest.mark.slow
def test_hrc_dataset_runs_two_workers_and_prints_the_valid_fraction(tmp_path):
    out = tmp_path / "reaches.npz"
    cmd = [sys.executable, "-m", "diagrams.cli", "dataset", "--n", "12", "--workers", "2"]
    cmd += ["--chunk-size", "4", "--out", str(out), "--quiet"]
    result = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "12 of 12 valid (100.0 %)" in result.stdout
    with np.load(out) as d:
        assert d["trajectories"].shape == (12, 90, 3)
    bad = subprocess.run(cmd[:4] + ["0"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "hrc: error:" in bad.stderr
