"""The cubes' true poses as one vector, read from the plant's body poses.

Controllers and supervisors take cube poses as a plain ``4 N`` vector
``[x0, y0, z0, yaw0, x1, ...]`` (world frame, m and rad; yaw about world z, the heading of the
cube's x axis, meaningful modulo 90 degrees for a cube lying flat), the layout a perception
system's estimate will have too; this adapter supplies the ground truth.

.. pydrake_system::
    name: CubePoses
    input_ports:
    - body_poses    (the plant's body poses)
    output_ports:
    - cube_poses    (4 N)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem


def pose_rows(poses: Sequence[RigidTransform]) -> np.ndarray:
    """(N, 4) rows ``[x, y, z, yaw]`` of poses."""
    rows = np.empty((len(poses), 4))
    if len(poses):
        M = np.array([X.GetAsMatrix34() for X in poses])
        rows[:, :3] = M[:, :, 3]
        rows[:, 3] = np.arctan2(M[:, 1, 0], M[:, 0, 0])
    return rows


class CubePoses(LeafSystem):
    """Gathers ``[x, y, z, yaw]`` of ``cube_bodies`` from the plant's ``body_poses`` output."""

    def __init__(self, cube_bodies: Sequence):
        super().__init__()
        self._indices = [int(b.index()) for b in cube_bodies]
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareVectorOutputPort("cube_poses", BasicVector(4 * len(self._indices)), self._calc)

    def _calc(self, context, output):
        poses = self._poses.Eval(context)
        output.SetFromVector(pose_rows([poses[i] for i in self._indices]).reshape(-1))
