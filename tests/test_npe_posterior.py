"""The NPE peer: its features, per-cube probabilities, files and training (tiny), and the
shipped weights on simulated reaches."""

import json
import shutil

import numpy as np
import pytest
import torch

from diagrams import intent_evaluation as ie
from diagrams.cli import main
from diagrams.layout import human_base_pose
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from models import NPE_DIR
from systems import npe_posterior as npe


def test_features_resample_the_prefix_since_the_onset():
    start = np.array([0.3, 0.1, 0.9])
    times = np.arange(20) / 30.0
    vel = np.array([0.3, -0.15, 0.0])  # m/s from the onset at 0.1 s
    points = start + np.clip(times - 0.1, 0.0, None)[:, None] * vel
    points[12] = np.nan  # a dropout: interpolated over
    f = npe.features(times, points, 0.1, start, 0.5)
    assert f.shape == (npe.N_FEATURES,)
    pts = f[: 3 * npe.POINTS].reshape(npe.POINTS, 3)
    want = (0.4 * np.arange(1, npe.POINTS + 1) / npe.POINTS)[:, None] * vel
    np.testing.assert_allclose(pts, want, atol=1e-12)
    np.testing.assert_allclose(f[3 * npe.POINTS : 3 * npe.POINTS + 3], npe.VELOCITY_SPAN * vel)
    assert f[3 * npe.POINTS + 3] == pytest.approx(0.4)
    np.testing.assert_allclose(f[-3:], start)
    # Frames after now or before the onset are not read.
    later = points.copy()
    later[16:] = 5.0
    later[:3] = -5.0
    np.testing.assert_allclose(npe.features(times, later, 0.1, start, 0.5), f)


class _Gaussian:
    """A stand-in density estimator: log p(theta | x) = -|theta - x[:2]|^2 / (2 * 0.01^2)."""

    def eval(self):
        return self

    def log_prob(self, theta, condition):
        d = theta[..., :2] - condition[None, :, :2]
        return -(d**2).sum(-1) / (2 * 0.01**2)


def test_cube_probabilities_normalise_the_density_over_the_cubes():
    post = npe.NpePosterior(_Gaussian(), {})
    cubes = np.array([[0.30, 0.00, 0.8], [0.32, 0.00, 0.8], [0.50, 0.20, 0.8]])
    feats = np.zeros(npe.N_FEATURES)
    feats[:2] = [0.305, 0.0]
    p = post.cube_probabilities(feats, cubes)
    assert p.sum() == pytest.approx(1.0)
    # exp(-(0.005^2) / 2e-4) against exp(-(0.015^2) / 2e-4): odds exp(1)
    assert p[0] / p[1] == pytest.approx(np.exp(1.0), rel=1e-4)  # float32 flow
    assert p[2] < 1e-100
    np.testing.assert_allclose(post.cube_probabilities(None, cubes), 1 / 3)


def test_loading_refuses_missing_or_altered_files(tmp_path):
    with pytest.raises(npe.NpeFileError, match="not a readable NPE card"):
        npe.NpePosterior.load(tmp_path)
    if not (NPE_DIR / npe.CARD_FILE).exists():
        pytest.skip("no shipped NPE")
    shutil.copytree(NPE_DIR, tmp_path / "npe")
    weights = tmp_path / "npe" / npe.WEIGHTS_FILE
    weights.write_bytes(weights.read_bytes()[:-7] + b"1234567")
    with pytest.raises(npe.NpeFileError, match="sha256"):
        npe.NpePosterior.load(tmp_path / "npe")
    card = json.loads((NPE_DIR / npe.CARD_FILE).read_text())
    card["model"]["features"] = 5
    (tmp_path / "npe" / npe.CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(npe.NpeFileError, match="retrain"):
        npe.NpePosterior.load(tmp_path / "npe")


@pytest.mark.slow
def test_train_npe_writes_weights_and_a_card_that_load(tmp_path, capsys):
    out = tmp_path / "npe"
    args = ["train-npe", "--reaches", "60", "--prefixes", "2", "--epochs", "1", "--quiet"]
    assert main([*args, "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    card = json.loads((out / npe.CARD_FILE).read_text())
    assert card["model"]["weights_sha256"] == npe.sha256(out / npe.WEIGHTS_FILE)
    assert card["simulator"]["reaches"] == 60 and card["training"]["epochs_trained"] >= 1
    post = npe.NpePosterior.load(out)
    p = post.cube_probabilities(np.zeros(npe.N_FEATURES), np.random.default_rng(0).random((5, 3)))
    assert p.shape == (5,) and p.sum() == pytest.approx(1.0) and torch.get_num_threads() >= 1
    assert main(["train-npe", "--reaches", "3", "--out", str(out)]) == 2


@pytest.mark.slow
@pytest.mark.skipif(not (NPE_DIR / npe.CARD_FILE).exists(), reason="no shipped NPE")
def test_shipped_npe_finds_the_cube_of_a_whole_simulated_reach():
    scenario = load_scenario(SCENARIOS_DIR / "default.yaml")
    config = ie.EvaluationConfig(layouts=1, seed_offset=555, npe=str(NPE_DIR))
    est = ie._Estimator(scenario, config)
    X = human_base_pose(scenario)
    hits = 0
    for record in ie.simulate_layout(scenario, 0, config):
        frame = int((record.onset_time + record.duration) * est.rate)
        state = est.track(record, [frame])[frame]
        p = est.npe.state_probabilities(state, record.mocap, frame, est.rate, record.cubes, X)
        assert p.sum() == pytest.approx(1.0)
        hits += int(np.argmax(p) == record.target)
    assert hits >= 13


@pytest.mark.slow
@pytest.mark.skipif(not (NPE_DIR / npe.CARD_FILE).exists(), reason="no shipped NPE")
def test_predict_with_the_npe_writes_probabilities_and_ends_on_the_target(tmp_path):
    scenario = load_scenario(SCENARIOS_DIR / "default.yaml")
    record = ie.simulate_layout(scenario, 0, ie.EvaluationConfig(seed_offset=556))[3]
    with (tmp_path / "reach.csv").open("w") as f:
        f.write("t,x,y,z\n")
        for k, p in enumerate(record.mocap):
            f.write(f"{k / 30:.6f}," + ",".join(f"{v:.5f}" for v in p) + "\n")
    with (tmp_path / "cubes.csv").open("w") as f:
        f.write("name,x,y,z\n")
        for i, c in enumerate(record.cubes):
            f.write(f"c{i}," + ",".join(f"{v:.5f}" for v in c) + "\n")
    out = tmp_path / "probs.csv"
    args = ["predict", "--trajectory", str(tmp_path / "reach.csv"), "--objects"]
    args += [str(tmp_path / "cubes.csv"), "--out", str(out), "--method", "npe"]
    assert main(args) == 0
    columns = out.read_text().splitlines()[0].split(",")
    assert columns[:2] == ["t", "status"]
    keep = [i for i in range(len(columns)) if i != 1]  # t, the cubes, none
    data = np.loadtxt(out, delimiter=",", skiprows=1, usecols=keep)
    probs = data[:, 1:-1]
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(probs[0], 1 / 16, atol=1e-6)  # at rest: no onset yet
    assert np.argmax(probs[-1]) == record.target
