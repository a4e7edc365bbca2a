"""hrc predict: recorded reaches to per-frame cube probabilities; clear errors for bad files."""

import csv

import numpy as np
import pytest

from diagrams import intent_evaluation as ie
from diagrams.cli import main
from diagrams.predict import InputError, read_numeric
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.rates import OBSERVATION_RATE


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two simulated reaches of one layout written as reach.csv, cubes.csv and gaze.csv."""
    scenario = load_scenario(SCENARIOS_DIR / "default.yaml")
    config = ie.EvaluationConfig(layouts=1, seed_offset=777)
    records = ie.simulate_layout(scenario, 0, config)[:2]
    folder = tmp_path_factory.mktemp("recorded")
    t = np.arange(90) / OBSERVATION_RATE
    with (folder / "reach.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "x", "y", "z", "reach"])
        for r, rec in enumerate(records):
            for k in range(90):
                w.writerow([f"{t[k]:.6f}", *(f"{v:.5f}" for v in rec.mocap[k]), r])
    with (folder / "gaze.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "ox", "oy", "oz", "dx", "dy", "dz", "reach"])
        for r, rec in enumerate(records):
            for k in range(90):
                w.writerow([f"{t[k]:.6f}", *(f"{v:.6f}" for v in rec.gaze[k]), r])
    with (folder / "cubes.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["name", "x", "y", "z"])
        for i, c in enumerate(records[0].cubes):
            w.writerow([f"cube_{i:02d}", *(f"{v:.5f}" for v in c)])
    return folder, records


def read_probs(path):
    with path.open() as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


@pytest.mark.slow
def test_predict_writes_one_row_per_valid_frame_summing_to_one_and_finds_the_target(recorded):
    folder, records = recorded
    out = folder / "probs.csv"
    args = ["predict", "--trajectory", str(folder / "reach.csv"), "--objects"]
    args += [str(folder / "cubes.csv"), "--gaze", str(folder / "gaze.csv"), "--out", str(out)]
    assert main(args) == 0
    header, data = read_probs(out)
    assert header[:2] == ["reach", "t"] and header[-1] == "none"
    assert header[2:-1] == [f"cube_{i:02d}" for i in range(16)]
    np.testing.assert_array_equal(data[:, -1], 0.0)  # every reach goes to a listed cube
    valid = sum(int(np.all(np.isfinite(rec.mocap), axis=1).sum()) for rec in records)
    assert len(data) == valid  # dropouts (NaN rows) are skipped
    np.testing.assert_allclose(data[:, 2:].sum(axis=1), 1.0, atol=1e-5)
    for r, rec in enumerate(records):
        rows = data[data[:, 0] == r]
        end = rows[rows[:, 1] >= rec.onset_time + rec.duration][0]
        assert np.argmax(end[2:]) == rec.target
        assert end[2 + rec.target] > 0.5
    # Gaze is optional: motion and the object prior alone.
    assert main(args[:4] + [str(folder / "cubes.csv"), "--out", str(out)]) == 0
    _, alone = read_probs(out)
    np.testing.assert_allclose(alone[:, 2:].sum(axis=1), 1.0, atol=1e-5)
    assert not np.allclose(alone[:, 2:], data[:, 2:])


def test_malformed_files_are_errors_naming_the_file_and_line(tmp_path, capsys):
    bad = tmp_path / "reach.csv"
    bad.write_text("t,x,y\n0,1,2\n")
    with pytest.raises(InputError, match=r"reach.csv: line 1: .*lacks column\(s\) z"):
        read_numeric(bad, ("t", "x", "y", "z"), ("reach",))
    bad.write_text("t,x,y,z\n0,0.1,0.2,0.3\n0.033,abc,0.2,0.3\n")
    with pytest.raises(InputError, match=r"reach.csv: line 3: x = 'abc' is not a number"):
        read_numeric(bad, ("t", "x", "y", "z"))
    bad.write_text("t,x,y,z\n0,0.1,0.2\n")
    with pytest.raises(InputError, match=r"line 2: 3 fields, the header has 4"):
        read_numeric(bad, ("t", "x", "y", "z"))
    # NaN rows are allowed and skipped.
    bad.write_text("t,x,y,z\n0,0.1,0.2,0.3\n0.033,nan,0.2,0.3\n0.067,,0.2,0.3\n0.1,0.1,0.2,0.3\n")
    arr, _, lines = read_numeric(bad, ("t", "x", "y", "z"))
    assert len(arr) == 2 and list(lines) == [2, 5]
    # The CLI turns them into exit status 2 and one line naming the file.
    cubes = tmp_path / "cubes.csv"
    cubes.write_text("name,x,y,z\na,0,0,0.0225\n")
    bad.write_text("t,x,y,z\n0.1,0.1,0.2,0.3\n0.0,0.1,0.2,0.3\n")
    code = main(
        [
            "predict",
            "--trajectory",
            str(bad),
            "--objects",
            str(cubes),
            "--out",
            str(tmp_path / "p.csv"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "reach.csv: line 3: t must increase within a reach" in err
