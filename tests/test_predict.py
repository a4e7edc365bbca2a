"""hrc predict: recorded reaches to per-frame cube probabilities; clear errors for bad files;
every reach answered that can be, the others named; any input rate."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from diagrams import intent_evaluation as ie
from diagrams.cli import build_parser, main
from diagrams.layout import reach_grid
from diagrams.predict import (
    MAX_GAP_PERIODS,
    NONE_COLUMN,
    STATUSES,
    InputError,
    frame_times,
    read_numeric,
    resample,
    start_region_world,
)
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.rates import OBSERVATION_RATE
from systems.reach_onset import minimum_jerk_shape
from systems.reach_surrogate import load_surrogate

ROOT = Path(__file__).resolve().parents[1]
# Cubes on the default scenario's reach grid (world frame, m).
CUBES = {"c0": (-0.25, 0.10, 0.0225), "c1": (-0.20, 0.35, 0.0225), "c2": (-0.05, 0.15, 0.0225)}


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
    """(header without status, numbers (n, columns), statuses (n,)) of a probs.csv."""
    with path.open() as f:
        rows = list(csv.reader(f))
    at = rows[0].index("status")
    numbers = [[float(v) if v else np.nan for i, v in enumerate(r) if i != at] for r in rows[1:]]
    header = [h for i, h in enumerate(rows[0]) if i != at]
    return header, np.array(numbers), np.array([r[at] for r in rows[1:]])


@pytest.mark.slow
def test_predict_writes_one_row_per_valid_frame_summing_to_one_and_finds_the_target(recorded):
    folder, records = recorded
    out = folder / "probs.csv"
    args = ["predict", "--trajectory", str(folder / "reach.csv"), "--objects"]
    args += [str(folder / "cubes.csv"), "--gaze", str(folder / "gaze.csv"), "--out", str(out)]
    assert main(args) == 0
    assert out.read_text().splitlines()[0].startswith("reach,t,status,cube_00,")
    header, data, status = read_probs(out)
    assert header[:2] == ["reach", "t"] and header[-1] == "none"
    assert set(status) == {"prior", "posterior"}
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
    _, alone, _ = read_probs(out)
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


def test_resampling_interpolates_between_samples_and_keeps_gaps():
    t = np.array([0.0, 0.1, 0.2, 0.5, 0.6])  # 10 Hz; 0.2 to 0.5 s: a dropout
    v = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0], [5.0, 5.0], [6.0, 4.0]])
    times = np.array([-0.05, 0.0, 0.05, 0.15, 0.2000001, 0.3, 0.55, 0.6, 0.65])
    out = resample(t, v, times, period=0.1)
    np.testing.assert_allclose(out[1:5], [[0, 0], [0.5, 1], [1.5, 1], [2, 0]])
    np.testing.assert_array_equal(out[4], v[2])  # within a thousandth of a period: the sample
    np.testing.assert_allclose(out[6:8], [[5.5, 4.5], [6, 4]])
    assert np.all(np.isnan(out[[0, 5, 8]]))  # before, inside the dropout, after
    assert MAX_GAP_PERIODS * 0.1 < 0.3  # the rule that made 0.2-0.5 s a gap
    # Directions: interpolated, then normalised.
    d = resample([0.0, 1.0], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [0.5], period=1.0, unit=True)
    np.testing.assert_allclose(d, [[np.sqrt(0.5), np.sqrt(0.5), 0.0]])
    # The estimator's frames: from a reach's first row, a hair of rounding allowed.
    np.testing.assert_allclose(frame_times(0.0, 0.099999, 0.0, 30.0), np.arange(4) / 30.0)
    np.testing.assert_allclose(frame_times(0.0, 0.098, 0.0, 30.0), np.arange(3) / 30.0)
    np.testing.assert_allclose(frame_times(-0.05, 0.04, 0.0, 30.0), np.arange(-1, 2) / 30.0)


@pytest.fixture(scope="module")
def start_world():
    """The centre of the surrogate's start region in the default scenario's world frame, and
    the region's world bounds (lo, hi)."""
    grid = reach_grid(load_scenario(SCENARIOS_DIR / "default.yaml"))
    card = load_surrogate().card
    centre = grid.to_world(card.start_centre[None])[0]
    half = np.abs(grid.X_W_base.rotation().matrix()) @ card.start_half_widths
    return centre, centre - half, centre + half


def min_jerk(start, target, times, onset=0.6, duration=0.8):
    """Rest at ``start``, then a minimum-jerk reach to ``target`` from ``onset`` s."""
    s = minimum_jerk_shape((np.asarray(times) - onset) / duration)[:, None]
    return np.asarray(start) + s * (np.asarray(target, dtype=float) - start)


def num(v) -> str:
    """A number written exactly (the shortest text that reads back as the same float)."""
    return repr(float(v))


def write(path, header, rows):
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def write_cubes(folder):
    return write(folder / "cubes.csv", ["name", "x", "y", "z"], [[n, *c] for n, c in CUBES.items()])


def reach_rows(reach, times, points):
    return [[num(t), *(num(v) for v in p), reach] for t, p in zip(times, points, strict=True)]


def test_a_file_with_bad_reaches_answers_the_others_and_names_each_bad_one(tmp_path, start_world):
    centre, lo, hi = start_world
    t = np.arange(60) / OBSERVATION_RATE  # 2 s at 30 Hz
    outside = np.array([hi[0] + 0.25, centre[1], centre[2]])  # 25 cm past the region's far x
    rows = reach_rows(0, t, min_jerk(centre, CUBES["c0"], t))
    rows += reach_rows(1, 3 + t, min_jerk(outside, CUBES["c1"], t))  # starts 25 cm outside
    rows += reach_rows(2, 6 + t, np.repeat(centre[None], 60, axis=0))  # never moves
    rows += reach_rows(3, 9 + t, min_jerk(centre, CUBES["c2"], t))
    rows += reach_rows(4, 12 + t[:2], np.repeat(centre[None], 2, axis=0))  # two frames
    sparse = reach_rows(5, 15 + t, min_jerk(centre, CUBES["c0"], t))
    for k in set(range(60)) - {0, 30, 59}:  # three valid rows, the rest dropouts
        sparse[k][1] = "nan"
    rows += sparse
    reach = write(tmp_path / "reach.csv", ["t", "x", "y", "z", "reach"], rows)
    out = tmp_path / "probs.csv"
    argv = ["predict", "--trajectory", str(reach), "--objects", str(write_cubes(tmp_path))]
    run = subprocess.run(
        [sys.executable, "-m", "diagrams.cli", *argv, "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"wrote {60 * 4 + 2 + 3} frames (2 of 6 reaches answered) to {out}"
    err = run.stderr.strip().splitlines()
    assert len(err) == 4, err  # one line per reach not answered, in the file's order
    expect = {
        1: ("3.000-4.967", "outside_coverage"),
        2: ("6.000-7.967", "no_onset"),
        4: ("12.000-12.033", "too_short"),
        5: ("15.000-16.967", "too_few_frames"),
    }
    for line, (r, (span, status)) in zip(err, expect.items(), strict=True):
        assert line.startswith(f"hrc: warning: {reach}: reach {r} (t {span} s, lines "), line
        assert f"not answered ({status}): " in line, line
    # The coverage line: the start and the region, both in world coordinates.
    bounds = ", ".join(
        f"{a} {low:.3f} to {high:.3f}" for a, low, high in zip("xyz", lo, hi, strict=True)
    )
    start = "(" + ", ".join(f"{v:.3f}" for v in outside) + ") m (world"
    assert start in err[0] and f"(world {bounds} m;" in err[0] and "25.0 cm outside" in err[0]
    assert "base" not in err[0]
    assert (
        "no reach onset detected" in err[1]
        and "(" + ", ".join(f"{v:.3f}" for v in centre) in err[1]
    )
    assert "3 of its 60 frames are observed" in err[3]
    header, data, status = read_probs(out)
    assert header == ["reach", "t", *CUBES, NONE_COLUMN]
    reaches = data[:, 0]
    for r, s in ((1, "outside_coverage"), (2, "no_onset"), (4, "too_short"), (5, "too_few_frames")):
        assert list(status[reaches == r]) == [s] * {4: 2, 5: 3}.get(r, 60)
        assert np.all(np.isnan(data[reaches == r, 2:]))  # no probabilities, not the prior
    for r, target in ((0, 0), (3, 2)):
        mine, st = data[reaches == r], status[reaches == r]
        np.testing.assert_allclose(mine[:, 1], (3 * r) + t, atol=1e-6)
        assert list(st) == ["prior"] * int(np.sum(st == "prior")) + ["posterior"] * int(
            np.sum(st == "posterior")
        )  # the prior until the onset is detected (about 0.7 s), then the posterior
        assert 15 <= np.sum(st == "prior") <= 25
        np.testing.assert_allclose(mine[:, 2:].sum(axis=1), 1.0, atol=1e-5)
        assert np.argmax(mine[-1, 2:]) == target and mine[-1, 2 + target] > 0.9


def test_no_reach_answered_is_exit_2_with_one_line_and_no_output(tmp_path, capsys, start_world):
    centre = start_world[0]
    t = np.arange(60) / OBSERVATION_RATE
    rows = reach_rows(7, t, min_jerk(centre + [0.30, 0.0, 0.0], CUBES["c1"], t))
    rows += reach_rows(8, 3 + t, np.repeat(centre[None], 60, axis=0))
    reach = write(tmp_path / "reach.csv", ["t", "x", "y", "z", "reach"], rows)
    out = tmp_path / "probs.csv"
    argv = ["predict", "--trajectory", str(reach), "--objects", str(write_cubes(tmp_path))]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(
        f"hrc: error: {reach}: none of its 2 reaches answered (1 outside_coverage, 1 no_onset); "
        "the first, reach 7 (t 0.000-1.967 s, lines 2-61): start ("
    ), err[0]
    assert not out.exists()


@pytest.mark.slow
def test_a_120_hz_recording_gives_the_answers_of_its_30_hz_resampling(tmp_path, start_world):
    """Within 1e-6 (probs.csv's 6 decimals): the recording at 120 Hz with jittered timestamps,
    1 mm of noise, a 0.1 s dropout and 120 Hz gaze, against the same recording resampled to
    30 Hz here (np.interp, the dropout left out, directions normalised)."""
    centre = start_world[0]
    rng = np.random.default_rng(5)
    t = 0.2 + np.arange(240) / 120.0 + rng.uniform(-0.0015, 0.0015, 240)
    hand = min_jerk(centre, CUBES["c2"], t - 0.2) + rng.normal(0.0, 0.001, (240, 3))
    hand[100:112] = np.nan  # a dropout of 0.1 s, inside the reach
    head = np.array([-0.55, 0.0, 0.55])
    gaze = np.asarray(CUBES["c2"]) - head + rng.normal(0.0, 0.02, (240, 3))
    gaze /= np.linalg.norm(gaze, axis=1, keepdims=True)
    header = ["t", "ox", "oy", "oz", "dx", "dy", "dz"]
    cubes = write_cubes(tmp_path)
    folders = {}
    for name, (times, points, ray_times, rays) in {
        "120": (t, hand, t, gaze),
        "30": resampled_by_hand(t, hand, gaze),
    }.items():
        folder = tmp_path / name
        folder.mkdir()
        write(
            folder / "reach.csv",
            ["t", "x", "y", "z"],
            [[num(a), *(num(v) for v in p)] for a, p in zip(times, points, strict=True)],
        )
        write(folder / "gaze.csv", header,
              [[num(a), *(num(v) for v in head), *(num(v) for v in d)]
               for a, d in zip(ray_times, rays, strict=True)])  # fmt: skip
        argv = ["predict", "--trajectory", str(folder / "reach.csv"), "--objects", str(cubes)]
        argv += ["--gaze", str(folder / "gaze.csv"), "--out", str(folder / "probs.csv")]
        assert main(argv) == 0
        folders[name] = read_probs(folder / "probs.csv")
    (h120, d120, s120), (h30, d30, s30) = folders["120"], folders["30"]
    assert h120 == h30 and len(d120) == len(d30) == 60 - 3  # three 30 Hz frames in the dropout
    np.testing.assert_array_equal(s120, s30)
    np.testing.assert_allclose(d120, d30, atol=1e-6)
    assert "posterior" in s120 and np.argmax(d120[-1, 1:]) == 2


def resampled_by_hand(t, hand, gaze):
    """The 30 Hz resampling of a 120 Hz recording: frames t[0] + k / 30 s, np.interp between
    neighbouring valid rows (the hand's none across its dropout), gaze directions normalised:
    (hand frame times, hand, gaze frame times, gaze directions)."""
    ok = np.all(np.isfinite(hand), axis=1)
    frames = t[0] + np.arange(int((t[-1] - t[0]) * 30) + 1) / 30.0
    tv = t[ok]
    after = np.searchsorted(tv, frames)
    inside = (after > 0) & (after < len(tv))
    inside[inside] &= tv[after[inside]] - tv[after[inside] - 1] < 1.5 / 120
    inside[0] = True  # the first row itself
    points = np.column_stack([np.interp(frames[inside], tv, hand[ok, c]) for c in range(3)])
    rays = np.column_stack([np.interp(frames, t, gaze[:, c]) for c in range(3)])
    return frames[inside], points, frames, rays / np.linalg.norm(rays, axis=1, keepdims=True)


def test_repeated_or_decreasing_timestamps_are_one_line(tmp_path, capsys):
    cubes = write_cubes(tmp_path)
    for rows, words in (
        ("0,-0.47,0.26,0.06\n0.1,-0.47,0.26,0.06\n0.1,-0.47,0.26,0.06\n",
         "line 4: t must increase within a reach (reach 0: t = 0.1 s after t = 0.1 s on line 3, "
         "a repeated timestamp)"),
        ("0,-0.47,0.26,0.06\n0.2,-0.47,0.26,0.06\n0.1,-0.47,0.26,0.06\n",
         "line 4: t must increase within a reach (reach 0: t = 0.1 s after t = 0.2 s on line 3)"),
    ):  # fmt: skip
        reach = tmp_path / "reach.csv"
        reach.write_text("t,x,y,z\n" + rows)
        argv = ["predict", "--trajectory", str(reach), "--objects", str(cubes)]
        assert main([*argv, "--out", str(tmp_path / "p.csv")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"hrc: error: {reach}: {words}"]


def test_predict_help_describes_the_inputs_every_output_column_and_the_defaults():
    sub = build_parser()._subparsers._group_actions[0].choices["predict"]
    text = sub.format_help()
    for words in (
        "t,x,y,z[,reach]",
        "name,x,y,z",
        "t,ox,oy,oz,dx,dy,dz[,reach]",
        "any rate",
        f"{MAX_GAP_PERIODS:g} sample periods",
        f"{OBSERVATION_RATE:g} Hz by default",
        "(default: probs.csv)",
        "Exit status 0 when any reach is",
        "one warning line",
    ):
        assert words in " ".join(text.split()), words  # fmt: skip
    for column in ("reach", "t", "status", "one per cube", NONE_COLUMN):
        assert f"\n  {column} " in text, column
    for status in STATUSES:
        assert status in text, status
    assert "``" not in text and "(default: None)" not in text


def test_the_start_region_is_described_in_world_coordinates_for_any_placement():
    card = load_surrogate().card
    centre_B, half_B = card.start_centre, card.start_half_widths

    def region(yaw_deg, p_W):
        X = RigidTransform(RotationMatrix.MakeZRotation(np.radians(yaw_deg)), p_W)
        return start_region_world(card, X)

    # Facing +x at (-0.6, 0, -0.9): the region's base bounds shifted into the world.
    lo, hi = centre_B - half_B + [-0.6, 0.0, -0.9], centre_B + half_B + [-0.6, 0.0, -0.9]
    assert (
        region(0.0, [-0.6, 0.0, -0.9])
        == "world "
        + ", ".join(
            f"{a} {low:.3f} to {high:.3f}" for a, low, high in zip("xyz", lo, hi, strict=True)
        )
        + " m"
    )
    # A quarter turn: the base frame's x extent becomes the world's y extent.
    text = region(90.0, [0.0, 0.0, 0.0])
    assert f"x {-centre_B[1] - half_B[1]:.3f} to {-centre_B[1] + half_B[1]:.3f}" in text
    assert f"y {centre_B[0] - half_B[0]:.3f} to {centre_B[0] + half_B[0]:.3f}" in text
    # Turned 30 degrees: the box's world centre, its widths along the person's axes, its extent.
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    centre_W = [c * centre_B[0] - s * centre_B[1], s * centre_B[0] + c * centre_B[1], centre_B[2]]
    text = region(30.0, [0.0, 0.0, 0.0])
    assert text.startswith("world: a box centred at (" + ", ".join(f"{v:.3f}" for v in centre_W))
    assert "along the person's axes (yaw 30.0 deg)" in text
    reach_x = c * half_B[0] + s * half_B[1]
    assert f"x {centre_W[0] - reach_x:.3f} to {centre_W[0] + reach_x:.3f}" in text
