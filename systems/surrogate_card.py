"""A trained surrogate's card (``card.json`` beside its weights): what it covers, without torch.

The card says which person (height), grid (cells at the grasp height), start region and
durations the surrogate was trained for, the network's sizes and activation, and the sha256 of
the weights file it describes (``model.weights_sha256``); :class:`SurrogateCoverageError` names
what it does not cover. A card is checked field by field when it is made
(:class:`SurrogateCard`), and :func:`check_weights` compares the weights file with its hash, so
a damaged or mismatched file is one line (:class:`SurrogateFileError`) naming the file and what
is wrong. Scenario validation reads cards through this module, so checking a scenario loads no
network.
"""

from __future__ import annotations

import dataclasses as dc
import hashlib
import json
import math
import pathlib

import numpy as np

from systems.reach_nuisance import DEFAULT_PRIORS, NuisancePriors

N_SAMPLES = 90  # points of a surrogate trajectory: 3 s at 30 Hz (as systems.human_arm_generator)
WEIGHTS_FILE = "surrogate.pt"
CARD_FILE = "card.json"
ACTIVATION_NAMES = ("relu", "silu", "tanh")  # systems.reach_surrogate.ACTIVATIONS' keys


class SurrogateCoverageError(ValueError):
    """A person, grid or start the shipped surrogate was not trained for."""


class SurrogateFileError(SurrogateCoverageError):
    """A surrogate folder whose weights or card are missing, damaged or do not belong together
    (the surrogate cannot serve, as for a coverage error); the message names the file."""


def file_sha256(path) -> str:
    """The sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _numbers(value, n: int | None = None) -> bool:
    """Whether ``value`` is a list of finite numbers (of length ``n``)."""
    return (
        isinstance(value, list)
        and (n is None or len(value) == n)
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
    )


def _number(value) -> bool:
    return _numbers([value])


def _short(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def card_problem(data) -> str | None:
    """What is wrong with a card's fields (the first problem found), or None."""
    if not isinstance(data, dict):
        return f"must be a JSON object, got a {type(data).__name__}"
    for key in ("model", "person", "start_region", "nuisance", "grid"):
        if key not in data:
            return f"no '{key}' section"
        if not isinstance(data[key], dict):
            return f"{key}: must be an object, got {_short(data[key])}"
    model = data["model"]
    hidden = model.get("hidden")
    if not (
        isinstance(hidden, list)
        and len(hidden) == 2
        and all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden)
    ):
        return f"model.hidden: must be two positive layer sizes, got {_short(hidden)}"
    if model.get("activation") not in ACTIVATION_NAMES:
        return (
            f"model.activation: must be one of {', '.join(ACTIVATION_NAMES)}, "
            f"got {_short(model.get('activation'))}"
        )
    sha = model.get("weights_sha256")
    if not (isinstance(sha, str) and len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
        return (
            f"model.weights_sha256: must be the 64 hex digits of the sha256 of {WEIGHTS_FILE} "
            f"(hrc train-surrogate writes it), got {_short(sha)}"
        )
    height = data["person"].get("height")
    if not (_number(height) and height > 0):
        return f"person.height: must be a positive number, got {_short(height)}"
    region = data["start_region"]
    for key in ("centre", "half_widths"):
        if not _numbers(region.get(key), 3):
            return (
                f"start_region.{key}: must be three finite numbers, got {_short(region.get(key))}"
            )
    if min(region["half_widths"]) <= 0:
        return f"start_region.half_widths: must be positive, got {region['half_widths']}"
    durations = data["nuisance"].get("duration_range")
    if not (_numbers(durations, 2) and 0 < durations[0] <= durations[1]):
        return (
            "nuisance.duration_range: must be [low, high] s with 0 < low <= high, got "
            f"{_short(durations)}"
        )
    return _grid_problem(data["grid"])


def _grid_problem(grid: dict) -> str | None:
    for key in ("spacing", "z"):
        if not _number(grid.get(key)) or (key == "spacing" and grid[key] <= 0):
            kind = "positive number" if key == "spacing" else "number"
            return f"grid.{key}: must be a {kind}, got {_short(grid.get(key))}"
    for key in ("origin", "shape"):
        v = grid.get(key)
        if not (_numbers(v, 2) and all(isinstance(x, int) for x in v)):
            return f"grid.{key}: must be two integers, got {_short(v)}"
    if min(grid["shape"]) < 1:
        return f"grid.shape: must be positive, got {grid['shape']}"
    bits = grid.get("mask_packbits_hex")
    need = -(-grid["shape"][0] * grid["shape"][1] // 8)
    try:
        ok = isinstance(bits, str) and len(bytes.fromhex(bits)) == need
    except ValueError:
        ok = False
    if not ok:
        return (
            f"grid.mask_packbits_hex: must be {need} bytes in hex (the packed mask of grid.shape)"
        )
    if not (isinstance(grid.get("n_cells"), int) and grid["n_cells"] >= 1):
        return f"grid.n_cells: must be a positive integer, got {_short(grid.get('n_cells'))}"
    return None


@dc.dataclass(frozen=True)
class SurrogateCard:
    """What a trained surrogate is for and how good it is (the JSON card beside the weights)."""

    data: dict  # raw card fields (see diagrams/train_surrogate.py)
    path: str = CARD_FILE  # where the card was read (named in its errors)

    def __post_init__(self):
        problem = card_problem(self.data)
        if problem is not None:
            raise SurrogateFileError(f"{self.path}: {problem}")

    @property
    def weights_sha256(self) -> str:
        return self.data["model"]["weights_sha256"]

    @property
    def hidden(self) -> tuple[int, ...]:
        return tuple(self.data["model"]["hidden"])

    @property
    def activation(self) -> str:
        return self.data["model"]["activation"]

    @property
    def height(self) -> float:
        return float(self.data["person"]["height"])

    @property
    def grasp_z(self) -> float:
        return float(self.data["grid"]["z"])

    @property
    def spacing(self) -> float:
        return float(self.data["grid"]["spacing"])

    @property
    def grid_origin(self) -> np.ndarray:
        return np.asarray(self.data["grid"]["origin"], dtype=int)

    @property
    def grid_mask(self) -> np.ndarray:
        g = self.data["grid"]
        bits = np.frombuffer(bytes.fromhex(g["mask_packbits_hex"]), dtype=np.uint8)
        shape = tuple(g["shape"])
        return np.unpackbits(bits)[: shape[0] * shape[1]].reshape(shape).astype(bool)

    @property
    def start_centre(self) -> np.ndarray:
        return np.asarray(self.data["start_region"]["centre"], dtype=float)

    @property
    def start_half_widths(self) -> np.ndarray:
        return np.asarray(self.data["start_region"]["half_widths"], dtype=float)

    @property
    def priors(self) -> NuisancePriors:
        """The nuisance priors the training data were drawn from (a card without them: the
        defaults)."""
        raw = self.data["nuisance"].get("priors")
        if not isinstance(raw, dict):
            return DEFAULT_PRIORS
        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
        return NuisancePriors(**fields)

    @property
    def duration_range(self) -> tuple[float, float]:
        lo, hi = self.data["nuisance"]["duration_range"]
        return float(lo), float(hi)

    def check_person(self, height: float) -> None:
        """Raises :class:`SurrogateCoverageError` for a person of another height (1 mm)."""
        if abs(float(height) - self.height) > 1e-3:
            raise SurrogateCoverageError(
                f"the surrogate was trained for a person of height {self.height:.3f} m, not "
                f"{float(height):.3f} m: generate a dataset and train one for that person "
                "(hrc dataset ..., hrc train-surrogate ...)"
            )

    def uncovered(self, cells_base: np.ndarray) -> np.ndarray:
        """Which base-frame cells ``(N, 3)`` lie outside the trained grid (or off its height)."""
        cells = np.atleast_2d(np.asarray(cells_base, dtype=float))
        ij = np.rint(cells[:, :2] / self.spacing).astype(int) - self.grid_origin
        mask = self.grid_mask
        nx, ny = mask.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        ok = np.zeros(len(cells), dtype=bool)
        ok[inside] = mask[ij[inside, 0], ij[inside, 1]]
        ok &= np.abs(cells[:, 2] - self.grasp_z) <= 1e-3
        return ~ok

    def check_grid(self, cells_base: np.ndarray, height: float) -> None:
        """Raises :class:`SurrogateCoverageError` unless every cell is one the data covered."""
        self.check_person(height)
        bad = self.uncovered(cells_base)
        if bad.any():
            first = np.round(np.atleast_2d(cells_base)[bad][0], 3)
            raise SurrogateCoverageError(
                f"{int(bad.sum())} of {len(bad)} grid cells lie outside the grid the surrogate "
                f"was trained on (first: {first} in the person's base frame; trained: "
                f"{self.data['grid']['n_cells']} cells at z = {self.grasp_z:.4f} m)"
            )

    def start_excess(self, start_base) -> float:
        """How far (m, the largest axis) a base-frame start lies outside the start region."""
        d = np.abs(np.asarray(start_base, dtype=float) - self.start_centre)
        return float(np.max(np.maximum(d - self.start_half_widths, 0.0)))


def read_card(folder) -> SurrogateCard:
    """The checked card of the surrogate in ``folder``; :class:`SurrogateFileError` when it is
    missing, unreadable, not JSON or a field is wrong."""
    path = pathlib.Path(folder) / CARD_FILE
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SurrogateFileError(
            f"{path}: no such file (a surrogate folder holds its card)"
        ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SurrogateFileError(f"{path}: cannot be read ({type(e).__name__}: {e})") from None
    if not text.strip():
        raise SurrogateFileError(f"{path}: empty file (expected the surrogate's JSON card)")
    try:
        data = json.loads(text)
    except ValueError as e:
        raise SurrogateFileError(f"{path}: not valid JSON ({e})") from None
    return SurrogateCard(data, str(path))


def check_weights(folder, card: SurrogateCard) -> pathlib.Path:
    """The weights file of ``folder``, checked against the card's sha256; returns its path."""
    path = pathlib.Path(folder) / WEIGHTS_FILE
    if not path.is_file():
        raise SurrogateFileError(f"{path}: no such file (a surrogate folder holds its weights)")
    if path.stat().st_size == 0:
        raise SurrogateFileError(f"{path}: empty file (expected the surrogate's weights)")
    digest = file_sha256(path)
    if digest != card.weights_sha256:
        raise SurrogateFileError(
            f"{path}: sha256 {digest[:12]}... differs from the card's model.weights_sha256 "
            f"{card.weights_sha256[:12]}...: these are not the weights the card describes "
            "(retrain with hrc train-surrogate, or restore the file)"
        )
    return path


def check_folder(folder) -> SurrogateCard:
    """The card of ``folder`` after checking it and its weights' hash (no network is loaded)."""
    card = read_card(folder)
    check_weights(folder, card)
    return card
