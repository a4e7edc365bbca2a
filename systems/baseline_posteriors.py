"""Target probabilities for the intent supervisor's two reference methods, in the layout of the
ABC estimator's ``object_probabilities`` (N + 1: per cube, then "none").

* :class:`UniformPosterior` (``phase_only``): no prediction. Every cube the robot could see
  resting on the table (a valid, confident position, not in the box, at most ``lift_tolerance``
  above its resting height) gets the same probability, at every update; with no such cube all
  the mass is on "none". The supervisor's rules then act on the human's phase alone.
* :class:`OraclePosterior` (``oracle``): the simulated person's committed cube (its ground truth,
  held from the fixation before the reach until the grasp) as a one-hot vector. While the person
  is committed to no cube (idle at home with no target chosen yet, transporting, releasing,
  retreating) all the mass is on "none": the oracle knows that no cube on the table is the
  target then. It reads what no real robot can measure: an upper bound on what prediction
  can give, never a method to deploy.

Neither system has state: each output is a function of the current inputs.

.. pydrake_system::
    name: UniformPosterior
    input_ports:
    - object_positions      (3 N: measured cube centres, NaN: not seen)
    - object_confidence     (N: optional, all confident)
    output_ports:
    - object_probabilities  (N + 1)

.. pydrake_system::
    name: OraclePosterior
    input_ports:
    - committed_cube        (1: the simulated person's, or -1)
    output_ports:
    - object_probabilities  (N + 1)
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems import packing_task as task
from systems.anticipation_supervisor import on_table


def uniform_probabilities(
    positions: np.ndarray,
    valid: np.ndarray,
    box: task.BoxRegion,
    rest_z: float,
    lift_tolerance: float,
) -> np.ndarray:
    """(N + 1,) the same probability on every cube with a valid position resting on the table
    outside the box (centre at most ``rest_z + lift_tolerance`` high); all on "none" when there is
    no such cube."""
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        in_box = box.contains(p)
    ok = on_table(p, valid, in_box, rest_z, lift_tolerance)
    out = np.zeros(len(p) + 1)
    if np.any(ok):
        out[:-1][ok] = 1.0 / np.count_nonzero(ok)
    else:
        out[-1] = 1.0
    return out


def one_hot_probabilities(cube: float, cube_count: int) -> np.ndarray:
    """(N + 1,) all the mass on ``cube``; on "none" (the last entry) when ``cube`` names no cube
    (negative, out of range or not finite)."""
    out = np.zeros(int(cube_count) + 1)
    k = int(round(cube)) if np.isfinite(cube) else -1
    out[k if 0 <= k < cube_count else cube_count] = 1.0
    return out


class UniformPosterior(LeafSystem):
    """``object_probabilities`` uniform over the cubes seen resting on the table.

    Args:
        cube_count: how many cubes there are (N).
        box: the :class:`~systems.packing_task.BoxRegion` (cubes in it are not targets).
        rest_z: a cube's centre height resting on the table, m.
        lift_tolerance: m above ``rest_z``: higher is held or lifted (not a target).
        min_confidence: detections below this confidence are not used.
    """

    def __init__(
        self,
        cube_count: int,
        box: task.BoxRegion,
        rest_z: float,
        lift_tolerance: float,
        min_confidence: float,
    ):
        super().__init__()
        if cube_count < 1:
            raise ValueError(f"cube_count must be at least 1, got {cube_count}")
        self._n = int(cube_count)
        self._box = box
        self._rest_z, self._lift, self._min_confidence = rest_z, lift_tolerance, min_confidence
        self._positions = self.DeclareVectorInputPort("object_positions", 3 * self._n)
        self._confidence = self.DeclareVectorInputPort("object_confidence", self._n)
        self.DeclareVectorOutputPort("object_probabilities", BasicVector(self._n + 1), self._calc)

    def _calc(self, context, out):
        p = np.asarray(self._positions.Eval(context), dtype=float).reshape(self._n, 3)
        valid = np.ones(self._n, dtype=bool)
        if self._confidence.HasValue(context):
            valid = np.asarray(self._confidence.Eval(context)) >= self._min_confidence
        out.SetFromVector(uniform_probabilities(p, valid, self._box, self._rest_z, self._lift))


class OraclePosterior(LeafSystem):
    """``object_probabilities`` one-hot on the simulated person's committed cube (ground truth:
    an upper bound, see the module docstring).

    Args:
        cube_count: how many cubes there are (N).
    """

    def __init__(self, cube_count: int):
        super().__init__()
        if cube_count < 1:
            raise ValueError(f"cube_count must be at least 1, got {cube_count}")
        self._n = int(cube_count)
        self._committed = self.DeclareVectorInputPort("committed_cube", 1)
        self.DeclareVectorOutputPort("object_probabilities", BasicVector(self._n + 1), self._calc)

    def _calc(self, context, out):
        cube = float(self._committed.Eval(context)[0])
        out.SetFromVector(one_hot_probabilities(cube, self._n))
