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


def frame_origin(frame) -> tuple[int, np.ndarray | None]:
    """(body index, the frame's origin in its body, or None where that is the body's origin):
    what :func:`origin_in_world` reads."""
    p_B = frame.GetFixedPoseInBodyFrame().translation()
    return int(frame.body().index()), (p_B.copy() if np.any(p_B != 0.0) else None)


def origin_in_world(poses, origin) -> list[float]:
    """The world position of a :func:`frame_origin` from the plant's ``body_poses`` list (the
    body's own translation where the origin is the body's: the same numbers as ``multiply`` by
    zero, without the product)."""
    body, p_B = origin
    return (poses[body].translation() if p_B is None else poses[body].multiply(p_B)).tolist()


class FramePositions(LeafSystem):
    """World positions (and yaws) of ``frames``, computed from the plant's body poses."""

    def __init__(self, frames):
        super().__init__()
        self._bodies = [int(f.body().index()) for f in frames]
        self._X_BF = [f.GetFixedPoseInBodyFrame() for f in frames]
        # A frame that is its body's own has its body's origin: no product per call.
        self._offset = [None if X.IsExactlyIdentity() else X for X in self._X_BF]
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
        poses = self._poses.Eval(context)
        out = output.get_mutable_value()
        for i, (b, X_BF) in enumerate(zip(self._bodies, self._offset, strict=True)):
            X = poses[b] if X_BF is None else poses[b] @ X_BF
            out[3 * i : 3 * i + 3] = X.translation()

    def _calc_headings(self, context, output: BasicVector):
        yaws = []
        for X in self._poses_of(context):
            x_axis = X.rotation().matrix()[:, 0]
            yaws.append(math.atan2(x_axis[1], x_axis[0]))
        output.SetFromVector(np.asarray(yaws))
