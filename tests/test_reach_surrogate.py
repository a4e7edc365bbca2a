"""The reach surrogate: folding, training, the shipped weights and card, coverage checks."""

import hashlib
import json

import numpy as np
import pytest
import torch
from pydrake.math import RigidTransform, RollPitchYaw

from diagrams.cli import main
from diagrams.train_surrogate import TrainConfig, errors, settle_index, train_surrogate
from systems.grid_abc import default_grid
from systems.human_arm_generator import SAMPLE_RATE, HumanArmCore, minimum_jerk
from systems.reach_nuisance import draw
from systems.reach_surrogate import (
    ACTIVATION_NAMES,
    ACTIVATIONS,
    DEFAULT_SHAPE,
    FoldedSurrogate,
    ReachSurrogate,
    ReachSurrogateNet,
    SurrogateCoverageError,
    load_surrogate,
    make_inputs,
)


def test_folded_surrogate_equals_the_network_in_the_world_frame():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    for activation in ("relu", "tanh"):
        net = ReachSurrogateNet(activation=activation)
        net.set_normalisation(rng.normal(size=(64, 11)), rng.normal(size=(64, 90, 3)))
        X = RigidTransform(RollPitchYaw(0.0, 0.0, 0.7), [0.3, -0.2, -0.9])
        start_B = np.array([0.25, 0.2, 1.0])
        targets_B = rng.normal(size=(40, 3))
        durations = rng.uniform(0.6, 1.2, 40)
        shapes = rng.uniform(0.0, 0.1, (40, 4))
        x = torch.as_tensor(make_inputs(start_B, targets_B, durations, shapes), dtype=torch.float32)
        for mirror in (False, True):
            M = np.diag([1.0, -1.0, 1.0]) if mirror else np.eye(3)
            R = X.rotation().matrix() @ M  # world from the mirrored base
            expected = net(x).detach().double().numpy() @ R.T + X.translation()
            folded = FoldedSurrogate(net, X, mirror)
            got = folded.trajectories(
                R @ start_B + X.translation(), targets_B @ R.T + X.translation(), durations, shapes
            )
            np.testing.assert_allclose(got, expected, atol=2e-6)
            # durations given per run (the Fitts durations) equal durations prepared
            pre = folded.prepare(targets_B @ R.T + X.translation(), None, shapes)
            out = torch.empty(270, 40)
            with torch.no_grad():
                folded.run(
                    pre, R @ start_B + X.translation(), out,
                    durations=torch.as_tensor(durations, dtype=torch.float32),
                )  # fmt: skip
            np.testing.assert_allclose(
                out.numpy().reshape(90, 3, -1).transpose(2, 0, 1), expected, atol=2e-6
            )


def synthetic_dataset(path, n=300, seed=0):
    """A dataset in ``hrc dataset``'s format made of minimum-jerk reaches (fast)."""
    rng = np.random.default_rng(seed)
    spacing = 0.01
    ij = np.stack(np.meshgrid(np.arange(30, 50), np.arange(-10, 20), indexing="ij"), -1)
    cells = np.concatenate([ij.reshape(-1, 2) * spacing, np.full((ij[..., 0].size, 1), 0.92)], 1)
    centre, half = np.array([0.25, 0.2, 1.02]), np.array([0.05, 0.05, 0.03])
    starts = centre + rng.uniform(-half, half, size=(n, 3))
    targets = cells[rng.integers(len(cells), size=n)]
    durations = rng.uniform(0.6, 1.2, n)
    shapes = np.tile(DEFAULT_SHAPE, (n, 1))  # minimum-jerk reaches: one shape
    t = np.arange(90) / SAMPLE_RATE
    traj = np.stack(
        [minimum_jerk(s, g, d, t)[0] for s, g, d in zip(starts, targets, durations, strict=True)]
    )
    np.savez(
        path,
        trajectories=traj,
        targets=targets,
        starts=starts,
        duration=durations,
        shape=shapes,
        shape_names=np.array(["peak_fraction", "lift", "bow", "correction"]),
        shape_ranges=np.zeros((4, 2)),
        reference=np.array(json.dumps({"kind": "min_jerk"})),
        height=np.array(1.69),
        frame=np.array("human_base"),
        grid_cells=cells,
        grid_spacing=np.array(spacing),
        X_W_base=np.eye(4),
        duration_range=np.array([0.6, 1.2]),
        start_centre=centre,
        start_half_widths=half,
        requested=np.array(n),
        excluded=np.array(0),
        seed=np.array(seed),
    )
    return cells


@pytest.mark.slow  # trains for a few epochs: about 20 s
def test_training_writes_weights_loadable_with_weights_only_and_a_card(tmp_path):
    data = tmp_path / "reaches.npz"
    cells = synthetic_dataset(data)
    card = train_surrogate(data, tmp_path / "s", TrainConfig(epochs=30, batch_size=32))
    state = torch.load(tmp_path / "s" / "surrogate.pt", weights_only=True)
    assert set(state) >= {"in_mean", "out_std", "layers.0.weight", "layers.4.bias"}
    on_disk = json.loads((tmp_path / "s" / "card.json").read_text())
    assert on_disk["dataset"]["size"] == 300
    assert (on_disk["split"]["train"], on_disk["split"]["test"]) == (240, 60)
    assert on_disk["grid"]["n_cells"] == len(cells)
    digest = hashlib.sha256((tmp_path / "s" / "surrogate.pt").read_bytes()).hexdigest()
    assert on_disk["model"]["weights_sha256"] == digest  # the loader checks the weights by it
    assert card["mean_error_cm"] < 3.0  # a short run on 240 reaches still learns the shape
    model = ReachSurrogate.load(tmp_path / "s")
    assert model.card.uncovered(cells).sum() == 0
    assert model.card.uncovered(cells + [0.5, 0.0, 0.0]).all()


def test_the_cards_activation_names_are_the_networks():
    # The card's module keeps its own list so that validation imports no torch; they must agree.
    assert tuple(sorted(ACTIVATIONS)) == ACTIVATION_NAMES


def test_errors_count_only_the_moving_part_as_moving():
    t = np.arange(90) / SAMPLE_RATE
    truth = minimum_jerk(np.zeros(3), [0.3, 0.0, 0.0], 0.9, t)[0][None]
    k = settle_index(truth)[0]
    assert 20 < k < 30  # settles within 1 cm of the end after about 0.8 s
    off = truth.copy()
    off[0, k + 5 :] += [0.0, 0.02, 0.0]  # wrong only after settling
    e = errors(off, truth)
    assert e["moving_error_cm"] == pytest.approx(0.0)
    assert e["max_error_cm"] == pytest.approx(2.0)


# ---------------------------------------------------------------- the shipped surrogate


def test_the_shipped_card_beats_the_paper():
    card = load_surrogate().card.data
    assert card["mean_error_cm"] <= 1.0  # the paper: 1.7 cm
    assert card["moving_error_cm"] <= 1.5
    assert card["dataset"]["size"] >= 10_000
    assert card["split"]["test"] == round(0.2 * card["dataset"]["size"])
    assert card["person"]["height"] == pytest.approx(1.69)
    assert card["grid"]["n_cells"] > 3000


@pytest.fixture(scope="module")
def fresh_generator_reaches():
    """A fresh seeded sample of physics-generator reaches over the card's ranges (base frame)."""
    surrogate = load_surrogate()
    card = surrogate.card
    rng = np.random.default_rng(20261213)
    cells = default_grid(surrogate).cells_base
    core = HumanArmCore(card.height)
    starts, targets, durations, shapes, hands = [], [], [], [], []
    for _ in range(40):
        target = cells[rng.integers(len(cells))] + np.r_[rng.uniform(-0.005, 0.005, 2), 0.0]
        start = card.start_centre + rng.uniform(-card.start_half_widths, card.start_half_widths)
        (duration,), (shape,) = draw(rng, [np.linalg.norm(target - start)], card.priors)
        hand = core.reach(target, q0=core.start_posture(start), duration=duration, shape=shape).hand
        starts.append(hand[0])
        targets.append(target)
        durations.append(duration)
        shapes.append(shape)
        hands.append(hand)
    return tuple(map(np.array, (starts, targets, durations, shapes, hands)))


def test_shipped_weights_match_fresh_generator_reaches_as_the_card_says(fresh_generator_reaches):
    surrogate = load_surrogate()
    starts, targets, durations, shapes, truth = fresh_generator_reaches
    predicted = surrogate.trajectories(starts, targets, durations, shapes)
    e = errors(predicted, truth)
    assert e["mean_error_cm"] <= 1.2 * surrogate.card.data["mean_error_cm"]
    assert e["moving_error_cm"] <= 1.2 * surrogate.card.data["moving_error_cm"]


def test_the_card_refuses_another_person_uncovered_cells_and_far_starts():
    card = load_surrogate().card
    with pytest.raises(SurrogateCoverageError, match="height"):
        card.check_person(1.80)
    cells = default_grid(load_surrogate()).cells_base
    card.check_grid(cells, card.height)  # its own grid is covered
    with pytest.raises(SurrogateCoverageError, match="outside the grid"):
        card.check_grid(cells + [0.0, 0.0, 0.1], card.height)
    assert card.start_excess(card.start_centre) == 0.0
    far = card.start_half_widths[1] + 0.10
    assert card.start_excess(card.start_centre + [0.0, far, 0.0]) == pytest.approx(0.10)


def test_the_train_surrogate_command_writes_the_card_and_refuses_a_missing_dataset(
    tmp_path, capsys
):
    data = tmp_path / "reaches.npz"
    synthetic_dataset(data, n=100)
    out = tmp_path / "model"
    assert (
        main(
            ["train-surrogate", "--data", str(data), "--out", str(out), "--epochs", "2", "--quiet"]
        )
        == 0
    )
    assert "test mean" in capsys.readouterr().out
    assert json.loads((out / "card.json").read_text())["training"]["epochs"] == 2
    assert main(["train-surrogate", "--data", str(tmp_path / "none.npz"), "--quiet"]) == 2
    assert "no such dataset" in capsys.readouterr().err
