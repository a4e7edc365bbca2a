"""The neural surrogate of the human-arm generator: a small torch MLP, and its fast evaluator.

The network is the paper's shape (hidden layers of 32 and 64, output 90 x 3 = 270) with more
inputs than the paper's: the hand start (the original authors' stated future work) and the
nuisances the dataset varies (a surrogate cannot learn variation it is not told about): the
reference's duration and its shape (:data:`systems.reach_nuisance.SHAPE_NAMES`: speed-peak
fraction, lift, bow, correction). Inputs ``[start (3), target (3), duration, shape (4)]`` and
the output trajectory are in the person's **base frame** (``human_base``, the grid's frame), so
one surrogate serves any placement of the person; :class:`FoldedSurrogate` maps its output into
the world, for a left arm as trained or for a right arm as its mirror image (the person's
sagittal plane, base y = 0, reflects one into the other).

Normalisation: inputs are standardised; the output is the trajectory **relative to the start**
(sample 0 is the start itself), standardised per output value (a floor on the spread keeps the
early, nearly constant samples finite). Both normalisations are buffers of the module, so a
``state_dict`` holds everything; the activation and sizes are in the card (``card.json``).

Fast evaluation (:class:`FoldedSurrogate`, float32, inference only): the input normalisation is
folded into the first layer, the output normalisation and the base-to-world transform into the
last, and the per-call start into the last layer's bias column; the trajectories come out
**time-major**, ``(90, 3, rows)``, so a later observation reads one contiguous ``(3, rows)`` slab.
A duration that depends on the start (Fitts' law over the start-target distance) is added to
the first layer per call (one rank-1 update).
The shipped model lives in ``models/surrogate/`` (:func:`load_surrogate`).
"""

from __future__ import annotations

import pathlib
import pickle

import numpy as np
import torch
from pydrake.math import RigidTransform

from models import SURROGATE_DIR
from systems.reach_nuisance import SHAPE_NAMES, fitts_duration
from systems.surrogate_card import (  # noqa: F401 (the card is part of this module's API)
    ACTIVATION_NAMES,
    CARD_FILE,
    N_SAMPLES,
    WEIGHTS_FILE,
    SurrogateCard,
    SurrogateCoverageError,
    SurrogateFileError,
    check_weights,
    read_card,
)

N_OUTPUTS = 3 * N_SAMPLES
INPUT_NAMES = (
    "start_x", "start_y", "start_z", "target_x", "target_y", "target_z", "duration", *SHAPE_NAMES
)  # fmt: skip
#: The shape nuisances where a caller gives none: the middle of the priors' ranges.
DEFAULT_SHAPE = (0.425, 0.06, 0.0, 0.0)
#: Reflection across the person's sagittal plane (base y = 0): the right arm's mirror.
MIRROR = np.diag([1.0, -1.0, 1.0])
HIDDEN = (32, 64)  # the paper's hidden sizes
ACTIVATIONS = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "silu": torch.nn.SiLU}
OUTPUT_STD_FLOOR = 1e-3  # m: the smallest output spread used for normalisation
# The load-time self-check: from the card's start-region centre, every reach to a trained grid
# cell must end this close to its target (the dataset keeps only reaches ending within 3 cm;
# the shipped weights end within 0.6 cm, a changed activation or other weights 5-20 cm away).
SELF_CHECK_DISTANCE = 0.03  # m


class ReachSurrogateNet(torch.nn.Module):
    """MLP ``11 -> 32 -> 64 -> 270`` with input and output normalisation buffers.

    ``forward(inputs)``: ``(B, 11)`` rows ``[start, target, duration, shape]`` (base frame, m,
    s) to
    ``(B, 90, 3)`` hand positions (base frame, m).
    """

    def __init__(self, hidden=HIDDEN, activation: str = "relu"):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        self.activation = activation
        sizes = (len(INPUT_NAMES), *hidden, N_OUTPUTS)
        layers: list[torch.nn.Module] = []
        for i in range(len(sizes) - 1):
            layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2:
                layers.append(ACTIVATIONS[activation]())
        self.layers = torch.nn.Sequential(*layers)
        self.register_buffer("in_mean", torch.zeros(len(INPUT_NAMES)))
        self.register_buffer("in_std", torch.ones(len(INPUT_NAMES)))
        self.register_buffer("out_mean", torch.zeros(N_OUTPUTS))
        self.register_buffer("out_std", torch.ones(N_OUTPUTS))

    def set_normalisation(self, inputs: np.ndarray, trajectories: np.ndarray) -> None:
        """Sets the buffers from training inputs ``(B, 11)`` and trajectories ``(B, 90, 3)``."""
        rel = relative_outputs(inputs, trajectories)
        with torch.no_grad():
            self.in_mean.copy_(torch.as_tensor(inputs.mean(axis=0)))
            self.in_std.copy_(torch.as_tensor(np.maximum(inputs.std(axis=0), 1e-6)))
            self.out_mean.copy_(torch.as_tensor(rel.mean(axis=0)))
            self.out_std.copy_(torch.as_tensor(np.maximum(rel.std(axis=0), OUTPUT_STD_FLOOR)))

    def normalised(self, inputs: torch.Tensor) -> torch.Tensor:
        """The network's raw output (normalised, relative to the start), ``(B, 270)``."""
        return self.layers((inputs - self.in_mean) / self.in_std)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        rel = self.normalised(inputs) * self.out_std + self.out_mean
        return rel.view(-1, N_SAMPLES, 3) + inputs[:, None, :3]


def relative_outputs(inputs: np.ndarray, trajectories: np.ndarray) -> np.ndarray:
    """Trajectories ``(B, 90, 3)`` minus their start input, flattened time-major ``(B, 270)``."""
    return (np.asarray(trajectories) - np.asarray(inputs)[:, None, :3]).reshape(len(inputs), -1)


def make_inputs(starts, targets, durations, shapes=None) -> np.ndarray:
    """Network input rows ``(B, 11)`` from starts ``(B, 3)``, targets ``(B, 3)``, durations
    and shapes ``(B, 4)`` (None: :data:`DEFAULT_SHAPE`)."""
    starts, targets = np.atleast_2d(starts), np.atleast_2d(targets)
    shapes = np.atleast_2d(DEFAULT_SHAPE if shapes is None else shapes)
    n = max(len(starts), len(targets), len(np.atleast_1d(durations)), len(shapes))
    d = np.broadcast_to(np.asarray(durations, dtype=float).reshape(-1, 1), (n, 1))
    return np.concatenate(
        [
            np.broadcast_to(starts, (n, 3)),
            np.broadcast_to(targets, (n, 3)),
            d,
            np.broadcast_to(shapes, (n, len(SHAPE_NAMES))),
        ],
        axis=1,
    ).astype(float)


class ReachSurrogate:
    """A trained :class:`ReachSurrogateNet` with its card (the plain, Drake-free model)."""

    def __init__(self, net: ReachSurrogateNet, card: SurrogateCard):
        self.net = net.eval()
        self.card = card

    @classmethod
    def load(cls, folder=None) -> ReachSurrogate:
        """Loads ``surrogate.pt`` (a ``state_dict``) and ``card.json`` from ``folder``.

        Raises :class:`SurrogateFileError` (one line naming the file) for a missing, damaged
        or malformed card, weights whose sha256 is not the card's, weights torch cannot read
        as a plain ``state_dict`` (``weights_only``: no pickled code runs), sizes other than
        the card's, non-finite values, or a network whose reaches do not end at their targets
        (:meth:`self_check`: the card's activation or sizes do not fit the weights).
        """
        folder = pathlib.Path(folder) if folder is not None else SURROGATE_DIR
        card = read_card(folder)
        path = check_weights(folder, card)
        try:
            state = torch.load(path, weights_only=True, map_location="cpu")
        except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise SurrogateFileError(f"{path}: not a loadable state_dict ({first})") from None
        net = ReachSurrogateNet(card.hidden, card.activation)
        if not isinstance(state, dict) or set(state) != set(net.state_dict()):
            keys = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise SurrogateFileError(
                f"{path}: holds {keys}, not the state_dict of the card's network "
                f"({sorted(net.state_dict())})"
            )
        for key, value in state.items():
            expected = net.state_dict()[key].shape
            if not isinstance(value, torch.Tensor) or value.shape != expected:
                shape = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value)
                raise SurrogateFileError(
                    f"{path}: {key} has shape {shape}, the card's network (model.hidden "
                    f"{list(card.hidden)} in {card.path}) needs {tuple(expected)}"
                )
            if not torch.isfinite(value).all():
                raise SurrogateFileError(f"{path}: {key} holds NaN or infinite values")
        net.load_state_dict(state)
        surrogate = cls(net, card)
        surrogate.self_check(str(path))
        return surrogate

    def self_check(self, source: str = WEIGHTS_FILE) -> None:
        """Raises :class:`SurrogateFileError` unless every reach from the start-region centre to
        a trained grid cell, at the Fitts duration for its distance (the card's priors) and one
        scatter sigma either side, the shape nuisances at their ranges' middles, ends within :data:`SELF_CHECK_DISTANCE` of its target."""
        card = self.card
        ij = np.argwhere(card.grid_mask) + card.grid_origin
        cells = np.concatenate([ij * card.spacing, np.full((len(ij), 1), card.grasp_z)], axis=1)
        distance = np.linalg.norm(cells - card.start_centre, axis=1)
        shape = [float(np.mean(getattr(card.priors, name))) for name in SHAPE_NAMES]
        worst, where = 0.0, None
        for z in (-1.0, 0.0, 1.0):
            d = fitts_duration(distance, card.priors, z)
            end = self.trajectories(card.start_centre, cells, d, shape)[:, -1]
            miss = np.linalg.norm(end - cells, axis=1)
            miss[~np.isfinite(miss)] = np.inf
            k = int(np.argmax(miss))
            if len(miss) and miss[k] > worst:
                worst, where = float(miss[k]), (cells[k], float(d[k]))
        if worst > SELF_CHECK_DISTANCE:
            cell, d = where
            raise SurrogateFileError(
                f"{source}: the network's reach to {np.round(cell, 3).tolist()} (base frame, "
                f"{d:.2f} s) ends {100 * worst:.1f} cm from it (at most "
                f"{100 * SELF_CHECK_DISTANCE:.0f} cm): the weights do not fit the card's "
                f"activation {card.activation!r} and sizes in {card.path}, or the network is "
                "not trained"
            )

    def trajectories(self, starts, targets, durations, shapes=None) -> np.ndarray:
        """``(B, 90, 3)`` base-frame hand positions (float64) for base-frame inputs."""
        x = torch.as_tensor(make_inputs(starts, targets, durations, shapes), dtype=torch.float32)
        with torch.no_grad():
            return self.net(x).double().numpy()

    def folded(self, X_W_base: RigidTransform | None = None, mirror: bool = False):
        """The fast evaluator, its output in the world for a person placed at ``X_W_base``
        (``mirror``: reaching with the right arm, the trained left arm's mirror image)."""
        return FoldedSurrogate(self.net, X_W_base, mirror)


_DEFAULT: dict[str, ReachSurrogate] = {}


def load_surrogate(folder=None) -> ReachSurrogate:
    """The shipped surrogate (``models/surrogate/``) or the one in ``folder``, loaded once."""
    key = str(pathlib.Path(folder).resolve()) if folder is not None else "<shipped>"
    if key not in _DEFAULT:
        _DEFAULT[key] = ReachSurrogate.load(folder)
    return _DEFAULT[key]


class FoldedSurrogate:
    """The surrogate as three float32 matrix products writing a time-major world trajectory.

    ``prepare(targets_W, durations, shapes)`` computes the start-independent part of the first
    layer once per set of rows (``durations`` None: given to each ``run`` instead);
    ``run(prepared, start_W, out)`` is the per-start work: one bias add
    and activation, one ``(64, 33)`` and one ``(270, 65)`` product (each last column carries
    the layer's bias against a constant row of ones, so no separate bias pass). ``out`` is ``(270, rows)`` float32; viewed as
    ``(90, 3, rows)`` it holds sample ``k``, axis ``a`` of row ``r`` at ``[k, a, r]``.
    """

    def __init__(
        self, net: ReachSurrogateNet, X_W_base: RigidTransform | None = None, mirror=False
    ):
        X = X_W_base if X_W_base is not None else RigidTransform()
        self.X_W_base = X
        self.mirror = bool(mirror)
        # World from the (mirrored) base: the trained frame's points map by R_eff, orthogonal.
        R = X.rotation().matrix() @ (MIRROR if self.mirror else np.eye(3))
        self._R_BW = R.T
        self._p_WB = X.translation().copy()
        lin = [m for m in net.layers if isinstance(m, torch.nn.Linear)]
        if len(lin) != 3:
            raise ValueError("FoldedSurrogate expects three linear layers")
        self._act = ACTIVATIONS[net.activation]()
        with torch.no_grad():
            in_mean, in_std = net.in_mean.double(), net.in_std.double()
            W1 = lin[0].weight.double() / in_std
            b1 = lin[0].bias.double() - W1 @ in_mean
            out_std = net.out_std.double().view(N_SAMPLES, 3)
            out_mean = net.out_mean.double().view(N_SAMPLES, 3)
            W3 = lin[2].weight.double().view(N_SAMPLES, 3, -1) * out_std[:, :, None]
            b3 = lin[2].bias.double().view(N_SAMPLES, 3) * out_std + out_mean
            Rt = torch.as_tensor(R)
            W3w = torch.einsum("ab,kbh->kah", Rt, W3).reshape(N_OUTPUTS, -1)
            b3w = torch.einsum("ab,kb->ka", Rt, b3).reshape(N_OUTPUTS)
        self._W1_start = W1[:, :3].float().contiguous()
        self._W1_target = W1[:, 3:6].double()
        self._W1_duration = W1[:, 6].float().contiguous()
        self._W1_shape = W1[:, 7:].double()
        self._b1 = b1
        W2, b2 = lin[1].weight.detach().float(), lin[1].bias.detach().float()
        self._W2 = torch.cat([W2, b2[:, None]], dim=1).contiguous()  # (64, 33)
        self._W3 = torch.cat([W3w, b3w[:, None]], dim=1).float().contiguous()  # (270, 65)
        self._b3_rel = b3w.float().clone()  # the bias before the start is added
        self.hidden = (W1.shape[0], W2.shape[0])

    def to_base(self, points_W) -> np.ndarray:
        """World points ``(..., 3)`` to the base frame."""
        return (np.asarray(points_W, dtype=float) - self._p_WB) @ self._R_BW.T

    def prepare(self, targets_W, durations=None, shapes=None) -> torch.Tensor:
        """The first layer's start-free part ``(32, rows)`` for world targets, durations (None:
        left to :meth:`run`) and shapes ``(rows, 4)`` (None: :data:`DEFAULT_SHAPE`)."""
        t_B = self.to_base(np.atleast_2d(targets_W))
        rows = len(t_B)
        shapes = np.broadcast_to(
            np.asarray(DEFAULT_SHAPE if shapes is None else shapes, dtype=float),
            (rows, len(SHAPE_NAMES)),
        )
        pre = self._W1_target @ torch.as_tensor(t_B.T.copy())
        pre += self._W1_shape @ torch.as_tensor(shapes.T.copy()) + self._b1[:, None]
        if durations is not None:
            d = np.broadcast_to(np.asarray(durations, dtype=float).reshape(-1), (rows,))
            pre += self._W1_duration.double()[:, None] * torch.as_tensor(d.copy())[None, :]
        return pre.float().contiguous()

    def buffers(self, rows: int) -> dict[str, torch.Tensor]:
        """Scratch buffers for :meth:`run` over ``rows`` rows (reuse them across calls)."""
        h1 = torch.empty(self.hidden[0] + 1, rows)
        h2 = torch.empty(self.hidden[1] + 1, rows)
        h1[-1], h2[-1] = 1.0, 1.0  # constant rows: the next layer's bias column
        return {"h1": h1, "h2": h2, "W3": self._W3.clone()}

    def run(
        self,
        prepared: torch.Tensor,
        start_W,
        out: torch.Tensor,
        scratch=None,
        durations=None,
        samples: int | None = None,
    ):
        """Writes the trajectories from ``start_W`` into ``out`` ``(270, rows)``; returns out.

        ``durations``: ``(rows,)`` float32 tensor, when :meth:`prepare` was given none.
        ``samples``: only the first this many samples (the rest: :meth:`rest`, from the same
        ``scratch`` before it is used again).
        """
        rows = prepared.shape[1]
        scratch = scratch if scratch is not None else self.buffers(rows)
        start_W = np.asarray(start_W, dtype=float)
        s_B = torch.as_tensor(self.to_base(start_W), dtype=torch.float32)
        h1, h2 = scratch["h1"], scratch["h2"]
        torch.add(prepared, (self._W1_start @ s_B)[:, None], out=h1[:-1])
        if durations is not None:
            h1[:-1].addr_(self._W1_duration, durations)
        self._activate(h1[:-1])
        torch.mm(self._W2, h1, out=h2[:-1])
        self._activate(h2[:-1])
        bias = self._b3_rel.view(N_SAMPLES, 3) + torch.as_tensor(start_W, dtype=torch.float32)
        W3 = scratch["W3"]
        W3[:, -1] = bias.view(-1)
        if samples is None or samples >= N_SAMPLES:
            torch.mm(W3, h2, out=out)
        else:
            torch.mm(W3[: 3 * samples], h2, out=out[: 3 * samples])
        return out

    @staticmethod
    def rest(scratch, out: torch.Tensor, samples: int):
        """A callable that writes samples ``samples``.. of the last :meth:`run` on ``scratch``
        into ``out`` (it keeps copies of what it needs, so ``scratch`` may be reused)."""
        h2 = scratch["h2"].clone()
        W3 = scratch["W3"][3 * samples :].clone()

        def fill() -> None:
            with torch.no_grad():
                torch.mm(W3, h2, out=out[3 * samples :])

        return fill

    def _activate(self, h: torch.Tensor) -> None:
        if isinstance(self._act, torch.nn.ReLU):
            h.clamp_(min=0.0)
        elif isinstance(self._act, torch.nn.Tanh):
            torch.tanh(h, out=h)
        else:
            torch.nn.functional.silu(h, inplace=True)

    def trajectories(self, start_W, targets_W, durations, shapes=None) -> np.ndarray:
        """Convenience: ``(rows, 90, 3)`` world trajectories (a strided view, float32)."""
        pre = self.prepare(targets_W, durations, shapes)
        out = torch.empty(N_OUTPUTS, pre.shape[1])
        with torch.no_grad():
            self.run(pre, start_W, out)
        return out.numpy().reshape(N_SAMPLES, 3, -1).transpose(2, 0, 1)
