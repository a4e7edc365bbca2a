"""Hostile inputs: every bad input ends with one line naming the file, field or path, and exit
status 2, before any long work; nothing is silently wrong and no partial output is left behind.

Each case of :data:`CASES` builds its inputs in a fresh folder and gives the ``hrc`` arguments,
the exit status and a pattern the one stderr line must match. The cases run in-process
(``diagrams.cli.main``); SIGTERM runs the command line in a subprocess.
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from diagrams.cli import main
from diagrams.outputs import atomic_path

REPO = Path(__file__).resolve().parents[1]
SMALL = str(REPO / "scenarios/test_small.yaml")
DEFAULT = str(REPO / "scenarios/default.yaml")
INTENT = str(REPO / "scenarios/intent.yaml")

# A 400-byte YAML "billion laughs": nine levels of nine aliases, 9^9 strings once expanded,
# in a field the schema checks.
ALIAS_BOMB = "\n".join(
    [
        'a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]',
        *(f"a{i}: &a{i} [{','.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)),
        "scene: {cubes: *a8}",
    ]
)
# A reach at rest in the start region, 30 Hz, then cubes on the table.
REACH = "t,x,y,z\n" + "".join(f"{k / 30:.6f},-0.3,0.1,1.0\n" for k in range(5))
CUBES = "name,x,y,z\ncube_00,-0.20,0.10,0.0225\ncube_01,-0.25,0.25,0.0225\n"


def read_only_folder(tmp: Path) -> Path:
    """A folder nobody may write into: a chmod 555 folder, or (as root, whom permissions do not
    stop) sysfs, which is read-only."""
    if os.geteuid() == 0:
        return Path("/sys")
    folder = tmp / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    return folder


def _file(tmp: Path, name: str, content: str | bytes) -> str:
    path = tmp / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return str(path)


def scenario(text: str | bytes):
    """``hrc simulate FILE`` of a scenario file holding ``text``."""
    return lambda tmp: ["simulate", _file(tmp, "s.yaml", text), "--quiet"]


def intent(text: str):
    """A scenario under ``!Intent`` with ``text`` added."""
    return scenario("supervisor: {method: !Intent {}}\n" + text)


def predict(trajectory: str | bytes, out: str | None = None):
    def build(tmp):
        argv = ["predict", "--trajectory", _file(tmp, "reach.csv", trajectory)]
        argv += ["--objects", _file(tmp, "cubes.csv", CUBES)]
        return argv + ["--out", out.format(tmp=tmp, ro=read_only_folder(tmp)) if out else "p.csv"]

    return build


def outputs(*argv: str):
    """A command whose arguments name ``{tmp}``, ``{ro}`` (read-only), ``{file}`` (a file)."""

    def build(tmp):
        (tmp / "file").write_text("x")
        values = {"tmp": tmp, "ro": read_only_folder(tmp), "file": tmp / "file"}
        return [a.format(**values) for a in argv]

    return build


EXPERIMENT = ["experiment", "--scenario", SMALL, "--runs", "1", "--methods", "solo_human"]
EXPERIMENT += ["--workers", "1", "--quiet"]
DATASET = ["dataset", "--n", "1", "--workers", "1", "--quiet"]

# (id, arguments, exit status, pattern of the one stderr line)
CASES = [
    # --- scenario files
    ("binary scenario", scenario(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe"), 2,
     r"s\.yaml: not a YAML text file \(not UTF-8"),
    ("directory as scenario", lambda tmp: ["simulate", str(tmp)], 2, r": is a directory"),
    ("NUL in a scenario", scenario("seed: 1\x00\n"), 2,
     r"s\.yaml: not valid YAML: unacceptable character #x0000"),
    ("two YAML documents", scenario("seed: 1\n---\nseed: 2\n"), 2,
     r"s\.yaml: not valid YAML: line 2, column 1: but found another document"),
    ("YAML nested 5,000 deep", scenario("seed: " + "[" * 5000 + "]" * 5000), 2,
     r"s\.yaml: not valid YAML: .*nested deeper than \d+ levels"),
    ("YAML alias bomb", scenario(ALIAS_BOMB), 2,
     r"s\.yaml: not valid YAML: .*more than [\d,]+ values, aliases expanded"),
    ("duplicate key", scenario("seed: 1\nduration: 2\nseed: 2\n"), 2,
     r"s\.yaml: not valid YAML: line 3, column 1: duplicate key 'seed'"),
    ("duplicate nested key", scenario("human:\n  height: 1.6\n  height: 1.7\n"), 2,
     r"s\.yaml: not valid YAML: line 3, column 3: duplicate key 'height'"),
    ("byte-order mark accepted", scenario("\ufeffhuman: {heigth: 1.6}\n"), 2,
     r"s\.yaml: human\.heigth: unknown field \(did you mean 'height'\?\)"),
    ("1e9 read as a number", scenario("human: {height: 1e9}\n"), 2,
     r"s\.yaml: human\.height: must be in \[1\.4, 2\.1\] m, got 1000000000\.0"),
    ("-1.5E-1 read as a number", scenario("human: {base_yaw: 1E-1, height: -1.5E-1}\n"), 2,
     r"s\.yaml: human\.height: must be in \[1\.4, 2\.1\] m, got -0\.15"),
    ("negative seed, random layout", scenario("seed: -1\n"), 2,
     r"s\.yaml: seed: must be non-negative, got -1"),
    ("bad discrete_contact_approximation",
     scenario("plant_config: {discrete_contact_approximation: bogus}\n"), 2,
     r"s\.yaml: plant_config\.discrete_contact_approximation: .*bogus"),
    ("bad contact_model", scenario("plant_config: {contact_model: bogus}\n"), 2,
     r"s\.yaml: plant_config\.contact_model: .*bogus"),
    ("bad integration_scheme", scenario("simulator_config: {integration_scheme: bogus}\n"), 2,
     r"s\.yaml: simulator_config\.integration_scheme: must be one of .*got 'bogus'"),
    ("box overhanging the table", scenario("scene: {box_xy: [-0.05, 0.60]}\n"), 2,
     r"s\.yaml: scene\.box_xy: the box overhangs the table by 0\.138 m \(at most a quarter"),
    ("rotated box overhanging", scenario("scene: {box_xy: [-0.05, 0.55], box_yaw: 0.785}\n"), 2,
     r"s\.yaml: scene\.box_xy: the box overhangs the table by 0\.145 m"),
    ("--set blamed, not the file",
     lambda tmp: ["simulate", DEFAULT, "--set", "supervisor.method=!Intent {threshold: 0.9}"], 2,
     r"^hrc: error: --set supervisor\.method=!Intent \{threshold: 0\.9\}: "
     r"supervisor\.method\.threshold: must not exceed likely_threshold"),
    ("--set of a coverage field blamed",
     lambda tmp: ["simulate", INTENT, "--set", "human.height=1.62"], 2,
     r"^hrc: error: --set human\.height=1\.62: human\.height: the surrogate was trained"),
    # --- the estimator's fields under !Intent
    ("kernel: triangle", intent("estimator: {kernel: triangle}\n"), 2,
     r"s\.yaml: estimator\.kernel: must be one of uniform, gaussian, got 'triangle'"),
    ("durations: [-1, 0]", intent("estimator: {durations: [-1, 0]}\n"), 2,
     r"s\.yaml: estimator\.durations: must be positive durations"),
    ("window: 0", intent("estimator: {window: 0}\n"), 2,
     r"s\.yaml: estimator\.window: must be at least 1, got 0"),
    ("tolerance: -1", intent("estimator: {tolerance: -1}\n"), 2,
     r"s\.yaml: estimator\.tolerance: must be positive, got -1"),
    ("threads: -3", intent("estimator: {threads: -3}\n"), 2,
     r"s\.yaml: estimator\.threads: must be non-negative"),
    ("surrogate: /nonexistent", intent("estimator: {surrogate: /nonexistent}\n"), 2,
     r"s\.yaml: estimator\.surrogate: /nonexistent: no such surrogate folder"),
    ("surrogate: /nonexistent under !Hold", scenario("estimator: {surrogate: /nonexistent}\n"), 2,
     r"s\.yaml: estimator\.surrogate: /nonexistent: no such surrogate folder"),
    # --- durations
    ("--duration nan", lambda tmp: ["simulate", SMALL, "--duration", "nan", "--quiet"], 2,
     r"--duration: must be a positive finite number of seconds, at most 3600, got nan"),
    ("--duration inf", lambda tmp: ["simulate", SMALL, "--duration", "inf", "--quiet"], 2,
     r"--duration: must be a positive finite number of seconds, at most 3600, got inf"),
    ("--duration 1e300", lambda tmp: ["simulate", SMALL, "--duration", "1e300", "--quiet"], 2,
     r"--duration: must be a positive finite number of seconds, at most 3600, got 1e\+300"),
    ("duration: 1e9 in the file", scenario("duration: 1e9\n"), 2,
     r"s\.yaml: duration: must be positive and at most 3600 s, got 1000000000\.0"),
    # --- seeds of the offline tools
    ("dataset --seed -1", lambda tmp: [*DATASET, "--seed", "-1", "--out", f"{tmp}/r.npz"], 2,
     r"--seed: must be non-negative, got -1"),
    ("evaluate-intent --seed-offset -5",
     lambda tmp: ["evaluate-intent", "--seed-offset", "-5", "--quiet", "--out", str(tmp)], 2,
     r"--seed-offset: must be non-negative, got -5"),
    ("train-surrogate --seed -1",
     lambda tmp: ["train-surrogate", "--seed", "-1", "--quiet", "--out", str(tmp)], 2,
     r"--seed: must be non-negative, got -1"),
    # --- outputs
    ("simulate --out read-only", outputs("simulate", SMALL, "--quiet", "--out", "{ro}"), 2,
     r"--out /\S+: not writable"),
    ("simulate --out inside read-only",
     outputs("simulate", SMALL, "--quiet", "--out", "{ro}/sub"), 2, r"--out /\S+: cannot create"),
    ("simulate --out a file", outputs("simulate", SMALL, "--quiet", "--out", "{file}"), 2,
     r"--out /\S+: not a directory"),
    ("simulate --html a directory", outputs("simulate", SMALL, "--quiet", "--html", "{tmp}"), 2,
     r"--html /\S+: is a directory"),
    ("predict --out read-only", predict(REACH, "{ro}/probs.csv"), 2,
     r"--out /\S+probs\.csv: not writable"),
    ("predict --out a directory", predict(REACH, "{tmp}"), 2, r"--out /\S+: is a directory"),
    ("experiment --out read-only", outputs(*EXPERIMENT, "--out", "{ro}"), 2,
     r"--out /\S+: not writable"),
    ("experiment --out a file", outputs(*EXPERIMENT, "--out", "{file}"), 2,
     r"--out /\S+: not a directory"),
    ("dataset --out read-only", outputs(*DATASET, "--out", "{ro}/reaches.npz"), 2,
     r"--out /\S+reaches\.npz: not writable"),
    ("dataset --out a directory", outputs(*DATASET, "--out", "{tmp}"), 2,
     r"--out /\S+: is a directory"),
    ("evaluate-intent --out a file",
     outputs("evaluate-intent", "--layouts", "1", "--quiet", "--out", "{file}"), 2,
     r"--out /\S+: not a directory"),
    ("train-surrogate --out read-only",
     outputs("train-surrogate", "--data", "{file}", "--quiet", "--out", "{ro}"), 2,
     r"--out /\S+: not writable"),
    ("train-surrogate --data not a dataset",
     outputs("train-surrogate", "--data", "{file}", "--quiet", "--out", "{tmp}/s"), 2,
     r"--data /\S+: not a dataset \.npz"),
    # --- CSV for hrc predict
    ("binary reach.csv", predict(b"\x89PNG\r\n\x1a\n\x00\xff\xfe"), 2,
     r"reach\.csv: not a UTF-8 text CSV file"),
    ("NUL in reach.csv", predict("t,x,y,z\n0,\x00,0,0\n"), 2,
     r"reach\.csv: line 2: x = '\\x00' is not a number"),
    ("directory as reach.csv", lambda tmp: ["predict", "--trajectory", str(tmp), "--objects",
                                           _file(tmp, "cubes.csv", CUBES)], 2,
     r"in: is a directory, not a CSV file"),
    ("byte-order mark in reach.csv", predict("\ufefft,x,y,z\n0,abc,0,0\n"), 2,
     r"reach\.csv: line 2: x = 'abc' is not a number"),
    ("a 1e9 s gap in one reach", predict(REACH + "1e9,-0.3,0.1,1.0\n"), 2,
     r"reach\.csv: reach 0: its rows span 1e\+09 s \(lines 2-7\); a reach lasts at most"),
]  # fmt: skip


def _no_partial_outputs(tmp: Path) -> list[str]:
    return [str(p) for p in tmp.rglob("*") if ".tmp" in p.name]


@pytest.mark.parametrize(("build", "status", "pattern"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])  # fmt: skip
def test_bad_input_ends_in_one_line_and_its_exit_status(tmp_path, capsys, monkeypatch,
                                                        build, status, pattern):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    work = tmp_path / "in"
    work.mkdir()
    argv = build(work)
    assert main(argv) == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("hrc: error: "), err
    assert re.search(pattern, err[0]), err[0]
    assert _no_partial_outputs(tmp_path) == []


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigterm_stops_the_experiment_and_its_workers_with_a_message(tmp_path):
    out = tmp_path / "results"
    argv = [sys.executable, "-m", "diagrams.cli", "experiment", "--scenario", SMALL]
    argv += ["--runs", "2", "--methods", "hold", "--set", "duration=200", "--workers", "2"]
    argv += ["--out", str(out)]
    proc = subprocess.Popen(argv + ["--quiet"], cwd=REPO, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = _children(proc.pid)
        assert workers, "the experiment started no worker"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM
    lines = err.strip().splitlines()
    assert lines == ["hrc: terminated: finished runs are kept; the same command resumes"], lines
    time.sleep(1.0)
    assert [w for w in workers if _alive(w)] == []
    assert (out / "runs" / "manifest.json").exists()  # resumable: the same folder is accepted


def test_an_output_is_written_whole_or_not_at_all(tmp_path):
    target = tmp_path / "probs.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"  # the old file stays whole
    with atomic_path(target) as tmp:
        tmp.write_text("new\n")
        assert target.read_text() == "old\n"  # nothing shows until the block ends
    assert target.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["probs.csv"]
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
