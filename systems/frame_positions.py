"""Positions and headings of named plant frames as one vector output (for sensors and agents).

The plant's ``body_poses`` output is an abstract list of every body's pose; systems that need a
few points (the robot's tcp, the person's eyes, its torso) read them from this system's vector
outputs instead, which keeps those systems testable with fixed vector inputs.

.. pydrake_system::
    name: FramePositions
    input_ports:
    - body_poses
    output_ports:
    - positions   (3 k: each frame's origin in world)
    - headings    (k: each frame's yaw, the rotation of its x axis about world z)
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem


class FramePositions(LeafSystem):
    """World positions (and yaws) of ``frames``, computed from the plant's body poses."""

    def __init__(self, frames):
        super().__init__()
        self._bodies = [int(f.body().index()) for f in frames]
        self._X_BF = [f.GetFixedPoseInBodyFrame() for f in frames]
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        k = len(self._bodies)
        self.DeclareVectorOutputPort("positions", BasicVector(3 * k), self._calc_positions)
        self.DeclareVectorOutputPort("headings", BasicVector(k), self._calc_headings)

    def _poses_of(self, context):
        poses = self._poses.Eval(context)
        return [poses[b] @ X for b, X in zip(self._bodies, self._X_BF, strict=True)]

    def _calc_positions(self, context, output: BasicVector):
        output.SetFromVector(np.concatenate([X.translation() for X in self._poses_of(context)]))

    def _calc_headings(self, context, output: BasicVector):
        yaws = []
        for X in self._poses_of(context):
            x_axis = X.rotation().matrix()[:, 0]
            yaws.append(math.atan2(x_axis[1], x_axis[0]))
        output.SetFromVector(np.asarray(yaws))
