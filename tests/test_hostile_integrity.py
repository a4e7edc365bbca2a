"""Damaged or mismatched files the project reads back: the surrogate's weights and card, run
summaries, dataset chunks, the reach-grid cache, and implausible ``hrc predict`` inputs.

Each table row is one hostile input and the outcome it must get: one line naming the file and
what is wrong (the error class the CLI turns into exit status 2), a rerun or rebuild with a
warning line, or a refusal; never a traceback, never a silent reuse or a confident answer.
Every case works on ``tmp_path`` copies; the shipped files are never edited.
"""

import hashlib
import json
import logging
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from pydrake.common.yaml import yaml_dump_typed

from diagrams import dataset
from diagrams import experiment as ex
from diagrams.collaboration import RunSummary
from diagrams.scenario import ScenarioError, load_scenario
from models import SURROGATE_DIR
from systems import reach_grid
from systems.reach_surrogate import ReachSurrogate, SurrogateCoverageError

REPO = Path(__file__).resolve().parents[1]
INTENT = REPO / "scenarios/intent.yaml"
WEIGHTS, CARD = "surrogate.pt", "card.json"


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_line(error: BaseException) -> str:
    """What a command shows for ``error``: its one line when the CLI maps it to exit 2."""
    text = str(error)
    mapped = isinstance(error, SurrogateCoverageError | ScenarioError)
    if mapped and "\n" not in text:
        return f"exit 2: {text}"
    return f"traceback: {type(error).__name__}: {text.splitlines()[0] if text else ''}"


# ---------------------------------------------------------------------------------- surrogate


class Payload:
    """A pickled object of a class of its own: ``torch.load(weights_only=True)`` refuses it."""


def _state() -> dict:
    return torch.load(SURROGATE_DIR / WEIGHTS, weights_only=True)


def _save(state):
    def damage(folder: Path):
        torch.save(state() if callable(state) else state, folder / WEIGHTS)

    return damage


def _random_weights():
    gen = torch.Generator().manual_seed(0)
    return {
        k: (torch.randn(v.shape, generator=gen) if k.startswith("layers") else v)
        for k, v in _state().items()
    }


def _nan_weights():
    state = _state()
    state["layers.0.weight"][0, 0] = float("nan")
    return state


def _wrong_shape():
    state = _state()
    state["layers.0.weight"] = state["layers.0.weight"][:16]
    return state


def _extra_key():
    return {**_state(), "extra": torch.zeros(3)}


def _write_bytes(data):
    def damage(folder: Path):
        (folder / WEIGHTS).write_bytes(data(folder) if callable(data) else data)

    return damage


def _pickle_payload(folder: Path):
    (folder / WEIGHTS).write_bytes(pickle.dumps({"layers.0.weight": Payload()}, protocol=2))


def _edit_card(edit):
    def damage(folder: Path):
        card = json.loads((folder / CARD).read_text())
        card = edit(card)
        (folder / CARD).write_text(card if isinstance(card, str) else json.dumps(card))

    return damage


def _without(section):
    return _edit_card(lambda c: {k: v for k, v in c.items() if k != section})


def _model(**fields):
    return _edit_card(lambda c: {**c, "model": {**c["model"], **fields}})


def _rehash(folder: Path):
    """The card's hash made to match whatever weights the folder now holds (a careless
    rewrite), so the checks behind the hash are reached."""
    card = json.loads((folder / CARD).read_text())
    card["model"]["weights_sha256"] = _sha(folder / WEIGHTS)
    (folder / CARD).write_text(json.dumps(card))


def _delete(name):
    def damage(folder: Path):
        (folder / name).unlink()

    return damage


# (id, damage, rehash, what the one line must say)
SURROGATE_CASES = [
    ("weights missing", _delete(WEIGHTS), False, f"{WEIGHTS}: no such file"),
    ("weights truncated", _write_bytes(lambda f: (f / WEIGHTS).read_bytes()[:5000]), False,
     "differs from the card's model.weights_sha256"),
    ("weights random bytes", _write_bytes(np.random.default_rng(0).bytes(85_797)), False,
     "differs from the card's model.weights_sha256"),
    ("weights empty", _write_bytes(b""), False, f"{WEIGHTS}: empty file"),
    ("weights wrong shape", _save(_wrong_shape), False, "differs from the card's"),
    ("weights wrong shape, card rehashed", _save(_wrong_shape), True,
     "layers.0.weight has shape (16, 11)"),
    ("weights NaN", _save(_nan_weights), False, "differs from the card's"),
    ("weights NaN, card rehashed", _save(_nan_weights), True, "NaN or infinite"),
    ("weights extra key", _save(_extra_key), False, "differs from the card's"),
    ("weights extra key, card rehashed", _save(_extra_key), True, "not the state_dict"),
    ("weights pickle payload", _pickle_payload, False, "differs from the card's"),
    ("weights pickle payload, card rehashed", _pickle_payload, True,
     "not a loadable state_dict"),
    ("weights random, same shapes", _save(_random_weights), False, "differs from the card's"),
    ("weights random, same shapes, card rehashed", _save(_random_weights), True,
     "do not fit the card's activation"),
    ("weights truncated, card rehashed",
     _write_bytes(lambda f: (f / WEIGHTS).read_bytes()[:5000]), True, "not a loadable"),
    ("card missing", _delete(CARD), False, f"{CARD}: no such file"),
    ("card truncated", _edit_card(lambda c: json.dumps(c)[:300]), False, "not valid JSON"),
    ("card empty", _edit_card(lambda c: ""), False, f"{CARD}: empty file"),
    ("card binary", _edit_card(lambda c: "\x00\x01\x02 not json"), False, "not valid JSON"),
    ("card without model", _without("model"), False, "no 'model' section"),
    ("card without start_region", _without("start_region"), False,
     "no 'start_region' section"),
    ("card a list", _edit_card(lambda c: [c]), False, "must be a JSON object, got a list"),
    ("card hidden wrong", _model(hidden=[32, 65]), False, "needs (65, 32)"),
    ("card hidden not sizes", _model(hidden="big"), False, "model.hidden: must be"),
    ("card activation bad", _model(activation="sigmoid"), False,
     "model.activation: must be one of"),
    ("card activation edited", _model(activation="tanh"), False,
     "do not fit the card's activation 'tanh'"),
    ("card without weights hash", _model(weights_sha256=None), False,
     "model.weights_sha256: must be"),
    ("card start region malformed",
     _edit_card(lambda c: {**c, "start_region": {"centre": [0, 0], "half_widths": [1, 1, 1]}}),
     False, "start_region.centre: must be three finite numbers"),
]  # fmt: skip


def _damaged_copy(tmp_path, damage, rehash) -> Path:
    folder = tmp_path / "surrogate"
    shutil.copytree(SURROGATE_DIR, folder)
    damage(folder)
    if rehash:
        _rehash(folder)
    return folder


@pytest.mark.parametrize(
    ("damage", "rehash", "message"),
    [c[1:] for c in SURROGATE_CASES],
    ids=[c[0] for c in SURROGATE_CASES],
)
def test_a_damaged_surrogate_is_one_line_naming_the_file_when_loaded(
    tmp_path, damage, rehash, message
):
    folder = _damaged_copy(tmp_path, damage, rehash)
    try:
        ReachSurrogate.load(folder)
        outcome = "loaded: runs silently"
    except Exception as e:  # noqa: BLE001 (the outcome is what the table checks)
        outcome = _one_line(e)
    assert outcome.startswith("exit 2: ") and str(folder) in outcome, outcome
    assert message in outcome, outcome


# The card's problems scenario validation sees (it reads the card, not the weights).
CARD_AT_VALIDATION = [c for c in SURROGATE_CASES if c[0].startswith("card") and c[3] not in (
    "needs (65, 32)", "do not fit the card's activation 'tanh'")]  # fmt: skip


@pytest.mark.parametrize(
    ("damage", "rehash", "message"),
    [c[1:] for c in CARD_AT_VALIDATION],
    ids=[c[0] for c in CARD_AT_VALIDATION],
)
def test_a_damaged_card_is_one_line_at_scenario_validation(tmp_path, damage, rehash, message):
    folder = _damaged_copy(tmp_path, damage, rehash)
    try:
        load_scenario(INTENT, [f"estimator.surrogate={folder}"])
        outcome = "validated"
    except Exception as e:  # noqa: BLE001
        outcome = _one_line(e)
    assert outcome.startswith("exit 2: ") and "estimator.surrogate" in outcome, outcome
    assert CARD in outcome, outcome
    if message not in (f"{CARD}: no such file", "not valid JSON", f"{CARD}: empty file"):
        assert message in outcome, outcome  # else: the schema's own words for unreadable JSON


def test_the_shipped_card_holds_the_sha256_of_the_shipped_weights():
    card = json.loads((SURROGATE_DIR / CARD).read_text())
    assert card["model"]["weights_sha256"] == _sha(SURROGATE_DIR / WEIGHTS)
    ReachSurrogate.load(SURROGATE_DIR)  # and passes every check, the self-check included


def test_the_cli_turns_damaged_weights_into_exit_2_and_one_line(tmp_path, capsys):
    from diagrams.cli import main

    folder = _damaged_copy(tmp_path, _save(_random_weights), False)
    args = ["simulate", str(INTENT), "--duration", "0.1", "--quiet"]
    assert main([*args, "--set", f"estimator.surrogate={folder}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrc: error: ") and WEIGHTS in err[0], err


def test_an_experiment_with_damaged_weights_stops_before_any_run(tmp_path, capsys):
    from diagrams.cli import main

    folder = _damaged_copy(tmp_path, _save(_random_weights), False)
    out = tmp_path / "exp"
    args = ["experiment", "--scenario", str(INTENT), "--methods", "intent", "--runs", "1"]
    args += ["--out", str(out), "--quiet", "--set", f"estimator.surrogate={folder}"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "estimator.surrogate" in err[0] and WEIGHTS in err[0], err
    assert not (out / "runs" / "intent").exists()  # no run was started


# ------------------------------------------------------------------------------ run summaries

SCENARIO = REPO / "scenarios/test_experiment_4.yaml"
METHODS = ["solo_human", "solo_robot"]


def _run_hash(base, method: str, run: int) -> str:
    return hashlib.sha256(yaml_dump_typed(ex.run_scenario(base, method, run)).encode()).hexdigest()


def _fake_imap(fn, jobs, *args, **kwargs):
    """The pool, without simulating: each job's summary as a finished run would write it."""
    for base, method, run in jobs:
        seed = base.seed + run
        summary = RunSummary(method, seed, True, 50.0 + run, cubes_in_box=4, cubes=4)
        summary.run, summary.layout_seed = run, seed
        summary.scenario_sha256 = _run_hash(base, method, run)
        yield ex.RunOutcome(summary)


@pytest.fixture(scope="module")
def base_scenarios():
    return load_scenario(SCENARIO), load_scenario(SCENARIO, ["duration=25"])


def _summary_path(out, method="solo_robot"):
    return ex.run_path(out, method, 0)


def _legacy(out, a):
    """Summaries as written before they held a scenario hash."""
    for m in METHODS:
        p = _summary_path(out, m)
        d = json.loads(p.read_text())
        d.pop("scenario_sha256", None)
        p.write_text(json.dumps(d))


def _copy_human_into_robot(out, a):
    shutil.copy(_summary_path(out, "solo_human"), _summary_path(out))


def _write(text):
    def damage(out, a):
        _summary_path(out).write_text(text)

    return damage


def _other_seed(out, a):
    p = _summary_path(out)
    d = json.loads(p.read_text())
    p.write_text(json.dumps({**d, "seed": d["seed"] + 7}))


def _raised(out, a):
    p = _summary_path(out)
    d = json.loads(p.read_text())
    p.write_text(json.dumps({**d, "success": False, "T": None, "error": True}))


def _no_manifest(out, a):
    (out / "runs" / "manifest.json").unlink()


def _both(*steps):
    def damage(out, a):
        for step in steps:
            step(out, a)

    return damage


# (id, damage, run the second time with the other scenario, expected outcome)
SUMMARY_CASES = [
    ("intact", lambda out, a: None, False, "reused 2"),
    ("manifest deleted, another scenario", _no_manifest, True,
     "refused: made for another scenario"),
    ("manifest deleted, same scenario", _no_manifest, False, "reused 2"),
    ("empty {} summary", _write("{}"), False, "rerun 1 with a warning: holds no method"),
    ("solo_human summary in solo_robot/run_000", _copy_human_into_robot, False,
     "rerun 1 with a warning: a summary of method 'solo_human'"),
    ("summary a JSON list", _write("[1, 2]"), False,
     "rerun 1 with a warning: not a JSON object"),
    ("summary truncated", _write('{"method": "solo_rob'), False,
     "rerun 1 with a warning: unreadable"),
    ("summary of another seed", _other_seed, False,
     "rerun 1 with a warning: a summary of seed"),
    ("summary of a run that raised", _raised, False, "rerun 1"),
    ("legacy summaries, manifest kept", _legacy, False, "reused 2"),
    ("legacy summaries, manifest deleted", _both(_legacy, _no_manifest), False,
     "refused: records no scenario hash"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("damage", "other", "expected"),
    [c[1:] for c in SUMMARY_CASES],
    ids=[c[0] for c in SUMMARY_CASES],
)
def test_a_resume_reuses_only_the_runs_made_for_this_scenario_method_and_seed(
    tmp_path, monkeypatch, caplog, base_scenarios, damage, other, expected
):
    monkeypatch.setattr(ex, "imap_unordered", _fake_imap)
    a, b = base_scenarios
    ex.run_experiment(a, METHODS, 1, tmp_path, workers=1)
    damage(tmp_path, a)
    caplog.clear()
    try:
        with caplog.at_level(logging.WARNING):
            result = ex.run_experiment(b if other else a, METHODS, 1, tmp_path, workers=1)
    except Exception as e:  # noqa: BLE001
        text = str(e).split(": ", 1)[-1] if str(e).startswith(str(tmp_path)) else str(e)
        outcome = f"refused: {text}" if isinstance(e, ValueError) else f"traceback: {e!r}"
        assert "\n" not in outcome
    else:
        warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
        outcome = f"reused {result.resumed}" if not result.computed else f"rerun {result.computed}"
        if warnings:
            assert len(warnings) == 1 and str(_summary_path(tmp_path)) in warnings[0], warnings
            outcome += f" with a warning: {warnings[0].split(': ', 3)[-1]}"
        for m in METHODS:  # what the table reads is the run's own summary
            s = result.summaries[m][0]
            assert (s["method"], s["seed"], s.get("run")) == (m, a.seed, 0), s
    assert expected in outcome, outcome
    if outcome.startswith("refused"):
        assert "made for another scenario" in outcome or "no scenario hash" in outcome


# ----------------------------------------------------------------------------- dataset chunks


@pytest.fixture(scope="module")
def default_scenario():
    return load_scenario(REPO / "scenarios/default.yaml")


@pytest.fixture(scope="module")
def clean_dataset(default_scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "r.npz"
    dataset.generate_dataset(default_scenario, 4, out, workers=1, chunk_size=2)
    with np.load(out) as d:
        return out, {k: d[k] for k in d.files}


def _chunk(out, k):
    return dataset.chunk_dir(out) / f"chunk_{k:05d}.npz"


def _truncate_chunk(out):
    p = _chunk(out, 1)
    p.write_bytes(p.read_bytes()[:400])


def _drop_key(out):
    p = _chunk(out, 1)
    with np.load(p) as d:
        arrays = {k: d[k] for k in d.files if k != "trajectories"}
    np.savez(p, **arrays)


def _copy_chunk0(out):
    shutil.copy(_chunk(out, 0), _chunk(out, 1))


def _copy_chunk0_without_records(out):
    with np.load(_chunk(out, 0)) as d:
        arrays = {k: d[k] for k in d.files if k not in ("chunk_index", "fingerprint")}
    np.savez(_chunk(out, 1), **arrays)


# (id, damage, outcome: resumed/computed chunks and the warning's words)
CHUNK_CASES = [
    ("intact", lambda out: None, "resumed 2, computed 0"),
    ("chunk truncated", _truncate_chunk, "resumed 1, computed 1, warning: unreadable"),
    ("chunk random bytes", lambda out: _chunk(out, 1).write_bytes(b"\x13" * 999),
     "resumed 1, computed 1, warning: unreadable"),
    ("chunk empty", lambda out: _chunk(out, 1).write_bytes(b""),
     "resumed 1, computed 1, warning: unreadable"),
    ("chunk missing a key", _drop_key, "resumed 1, computed 1, warning: lacks trajectories"),
    ("chunk 0 copied over chunk 1", _copy_chunk0, "resumed 1, computed 1, warning: is chunk 0"),
    ("chunk 0 copied over chunk 1, no records", _copy_chunk0_without_records,
     "resumed 1, computed 1, warning: not chunk 1's draws"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("damage", "expected"), [c[1:] for c in CHUNK_CASES], ids=[c[0] for c in CHUNK_CASES]
)
def test_a_damaged_or_mismatched_chunk_is_made_again_with_a_warning(
    tmp_path, caplog, default_scenario, clean_dataset, damage, expected
):
    clean_out, clean = clean_dataset
    out = tmp_path / "r.npz"
    shutil.copytree(dataset.chunk_dir(clean_out), dataset.chunk_dir(out))
    damage(out)
    try:
        with caplog.at_level(logging.WARNING):
            s = dataset.generate_dataset(default_scenario, 4, out, workers=1, chunk_size=2)
    except Exception as e:  # noqa: BLE001
        outcome = f"traceback: {type(e).__name__}: {e}"
    else:
        outcome = f"resumed {s.resumed_chunks}, computed {s.computed_chunks}"
        warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
        if warnings:
            assert len(warnings) == 1 and str(_chunk(out, 1)) in warnings[0], warnings
            outcome += f", warning: {warnings[0]}"
        with np.load(out) as d:  # the dataset is the clean one: no duplicate rows
            for key in ("targets", "trajectories", "cell_index"):
                np.testing.assert_array_equal(d[key], clean[key])
    words = expected.split(", warning: ")
    assert outcome.startswith(words[0]), outcome
    if len(words) > 1:
        assert words[1] in outcome, outcome


# --------------------------------------------------------------------------- reach-grid cache


def _cache_damage(kind):
    def damage(path: Path):
        if kind == "truncated":
            path.write_bytes(path.read_bytes()[:60])
        elif kind == "random bytes":
            path.write_bytes(np.random.default_rng(1).bytes(500))
        elif kind == "empty":
            path.write_bytes(b"")
        elif kind == "no mask":
            np.savez(path, origin=np.array([1, 2]))
        elif kind == "mask of the wrong shape":
            np.savez(path, origin=np.array([1, 2]), mask=np.zeros(5, bool))

    return damage


CACHE_CASES = ["truncated", "random bytes", "empty", "no mask", "mask of the wrong shape"]


@pytest.mark.parametrize("kind", CACHE_CASES)
def test_a_corrupt_reach_grid_cache_is_rebuilt_with_a_warning(tmp_path, monkeypatch, caplog, kind):
    monkeypatch.setenv("HRC_CACHE_DIR", str(tmp_path))
    truth = (np.array([3, -4]), np.eye(6, dtype=bool))
    calls = []

    def compute(height, z, spacing):  # the IK (12 s) replaced: the cache logic is under test
        calls.append(height)
        return truth[0], truth[1], 36

    monkeypatch.setattr(reach_grid, "_compute_mask", compute)
    reach_grid.reachable_mask.cache_clear()
    args = (1.234, 0.9, 0.01)
    reach_grid.reachable_mask(*args)
    reach_grid.reachable_mask.cache_clear()
    path = next(tmp_path.glob("reach_mask_*.npz"))
    _cache_damage(kind)(path)
    try:
        with caplog.at_level(logging.WARNING):
            origin, mask = reach_grid.reachable_mask(*args)
        outcome = "rebuilt" if len(calls) == 2 else "loaded as it is"
        assert np.array_equal(origin, truth[0]) and np.array_equal(mask, truth[1])
        warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
        if warnings:
            assert len(warnings) == 1 and str(path) in warnings[0], warnings
            outcome += " with a warning"
    except Exception as e:  # noqa: BLE001
        outcome = f"traceback: {type(e).__name__}"
    finally:
        reach_grid.reachable_mask.cache_clear()
    assert outcome == "rebuilt with a warning", outcome
    reach_grid.reachable_mask.cache_clear()
    again = reach_grid.reachable_mask(*args)  # and the rebuilt file loads
    assert len(calls) == 2 and np.array_equal(again[1], truth[1])
    reach_grid.reachable_mask.cache_clear()


# ------------------------------------------------------------------------ hrc predict inputs


@pytest.fixture(scope="module")
def reach_files(default_scenario, tmp_path_factory):
    """A reach to a grid cell (the surrogate's, after 15 frames at rest) and three cubes on
    grid cells, the first at the target: world frame, metres."""
    from diagrams.layout import reach_grid as scenario_grid
    from systems.reach_surrogate import load_surrogate

    grid = scenario_grid(default_scenario)
    surrogate = load_surrogate()
    cells = grid.cells_base
    target = cells[
        np.argmin(np.linalg.norm(cells - (surrogate.card.start_centre + [0.25, -0.1, 0]), axis=1))
    ]
    hand_B = surrogate.trajectories(surrogate.card.start_centre, target, 0.9)[0]
    hand_B = np.concatenate([np.repeat(hand_B[:1], 15, axis=0), hand_B])
    others = [cells[np.argmin(np.linalg.norm(cells - (target + d), axis=1))] for d in
              ([0.0, 0.15, 0.0], [-0.12, -0.12, 0.0])]  # fmt: skip
    cubes_W = grid.to_world(np.array([target, *others]))
    folder = tmp_path_factory.mktemp("predict")
    return folder, grid.to_world(hand_B), hand_B, cubes_W


def _write_csv(path, header, rows):
    lines = [",".join(header)] + [
        ",".join(f"{v:.6g}" if not isinstance(v, str) else v for v in r) for r in rows
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _predict(folder, hand, cubes, names=("c0", "c1", "c2")):
    from diagrams.cli import main

    t = np.arange(len(hand)) / 30.0
    reach = _write_csv(folder / "reach.csv", ["t", "x", "y", "z"], np.column_stack([t, hand]))
    objs = _write_csv(folder / "cubes.csv", ["name", "x", "y", "z"],
                      [[n, *c] for n, c in zip(names, cubes, strict=True)])  # fmt: skip
    out = folder / "probs.csv"
    out.unlink(missing_ok=True)
    code = main(["predict", "--trajectory", str(reach), "--objects", str(objs), "--out", str(out)])
    return code, out


def _hand_at(rows, point):
    def change(hand_W, hand_B, cubes_W):
        hand = hand_W.copy()
        hand[rows] = point
        return hand, cubes_W

    return change


# (id, how the inputs change, expected: exit status and the words of its one line or warnings)
PREDICT_CASES = [
    ("as recorded", lambda h, b, c: (h, c), "exit 0"),
    ("the hand in centimetres", lambda h, b, c: (100 * h, c),
     "exit 2: reach.csv: line 2: the hand at"),
    ("the hand at 1e6 m on one row", _hand_at([40], [1e6, 0.0, 0.0]),
     "exit 2: reach.csv: line 42: the hand at (1e+06, 0, 0)"),
    ("the hand in the person's base frame", lambda h, b, c: (b, c),
     "exit 2: reach.csv: no reach answered: reach 0 (t ... start ... outside the start region"),
    ("the hand below the floor", lambda h, b, c: (h - [0.0, 0.0, 2.0], c),
     "exit 2: reach.csv: line 2: the hand at ... above the floor"),
    ("the hand in millimetres", lambda h, b, c: (1000 * h, c),
     "exit 2: reach.csv: line 2: the hand at ... from the person's feet"),
    ("a cube 10 m away", lambda h, b, c: (h, c + [[10.0, 0, 0], [0, 0, 0], [0, 0, 0]]),
     "exit 2: cubes.csv: cube 'c0' at"),
    ("every cube 10 m away", lambda h, b, c: (h, c + [10.0, 0.0, 0.0]),
     "exit 2: cubes.csv: cube 'c0' at"),
    ("cubes off the reach grid, on the table's far end",
     lambda h, b, c: (h, np.array([[0.7, -0.3, c[0, 2]], [0.7, 0.0, c[0, 2]], [0.7, 0.3, c[0, 2]]])),
     "exit 0, 3 warnings: ... from the person's reach grid ... , none"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("change", "expected"), [c[1:] for c in PREDICT_CASES], ids=[c[0] for c in PREDICT_CASES]
)
def test_predict_refuses_or_warns_about_inputs_outside_the_scene(
    reach_files, capsys, caplog, change, expected
):
    folder, hand_W, hand_B, cubes_W = reach_files
    hand, cubes = change(hand_W, hand_B, cubes_W)
    capsys.readouterr()
    with caplog.at_level(logging.WARNING):
        code, out = _predict(folder, hand, cubes)
    err = capsys.readouterr().err.strip().splitlines()
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    if code == 2:
        assert len(err) == 1, err
        outcome = "exit 2: " + err[0].removeprefix("hrc: error: ").replace(str(folder) + "/", "")
    else:
        header = out.read_text().splitlines()[0].split(",")
        numbers = [i for i, h in enumerate(header) if h != "status"]  # a word per row
        rows = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2, usecols=numbers)
        header = [header[i] for i in numbers]
        outcome = f"exit {code}"
        if warnings:
            outcome += f", {len(warnings)} warnings: " + " | ".join(warnings)
        last = dict(zip(header, rows[-1], strict=True))
        np.testing.assert_allclose(rows[:, 1:].sum(axis=1), 1.0, atol=1e-5)
        best = max(last, key=lambda k: last[k] if k != "t" else -1)
        outcome += f", {best}"
        if not warnings:
            assert best == "c0", outcome  # the recorded reach's target
    for words in expected.split(" ... "):
        assert words in outcome, outcome


def test_the_nearest_cube_fallback_names_no_cube_beyond_its_distance_limit():
    from systems.posterior import cube_probabilities

    cells = np.array([[0.0, 0.0, 0.02], [0.5, 0.0, 0.02]])
    weights = np.array([1.0, 0.0])  # all mass on a cell 6 cm (then 10 m) from the one cube
    near = cube_probabilities(weights, cells, np.array([[0.06, 0.0, 0.02]]), 0.05)
    far = cube_probabilities(weights, cells, np.array([[10.0, 0.0, 0.02]]), 0.05)
    assert near.tolist() == [1.0]  # the fallback: the cube nearest the MAP cell
    assert far.tolist() == [0.0]  # beyond the limit: no cube (probs.csv's "none" is 1)
