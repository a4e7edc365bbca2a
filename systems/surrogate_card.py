"""A trained surrogate's card (``card.json`` beside its weights): what it covers, without torch.

The card says which person (height), grid (cells at the grasp height), start region and
durations the surrogate was trained for; :class:`SurrogateCoverageError` names what it does not
cover. Scenario validation reads cards through this module, so checking a scenario loads no
network.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

N_SAMPLES = 90  # points of a surrogate trajectory: 3 s at 30 Hz (as systems.human_arm_generator)
WEIGHTS_FILE = "surrogate.pt"
CARD_FILE = "card.json"


class SurrogateCoverageError(ValueError):
    """A person, grid or start the shipped surrogate was not trained for."""


@dc.dataclass(frozen=True)
class SurrogateCard:
    """What a trained surrogate is for and how good it is (the JSON card beside the weights)."""

    data: dict  # raw card fields (see diagrams/train_surrogate.py)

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
