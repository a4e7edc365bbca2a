"""The plant-pose adapters on fixed-input Contexts: FramePositions (frame origins and yaws, a
body's own frame and a fixed offset frame) and CubePoses ([x, y, z, yaw] per cube body)."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia

from systems.cube_poses import CubePoses, pose_rows
from systems.frame_positions import FramePositions, frame_origin, origin_in_world


@pytest.fixture(scope="module")
def plant():
    """Two free bodies; body ``b`` carries a frame 0.1 m along its x axis, turned 90 deg."""
    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia.SolidCubeWithDensity(1000.0, 0.1)
    plant.AddRigidBody("a", inertia)
    b = plant.AddRigidBody("b", inertia)
    offset = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [0.1, 0.0, 0.0])
    plant.AddFrame(FixedOffsetFrame("tip", b.body_frame(), offset))
    plant.Finalize()
    return plant


def _poses(plant):
    """Body poses for every body of ``plant`` (world first): a at (1, 2, 3) yawed 30 deg, b at
    (0, 0, 0.5) yawed 90 deg."""
    poses = [RigidTransform() for _ in range(plant.num_bodies())]
    a, b = plant.GetBodyByName("a"), plant.GetBodyByName("b")
    poses[int(a.index())] = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 6), [1, 2, 3])
    poses[int(b.index())] = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [0, 0, 0.5])
    return poses


def test_frame_positions_are_the_origins_and_yaws_of_body_and_offset_frames(plant):
    frames = [plant.GetBodyByName("a").body_frame(), plant.GetFrameByName("tip")]
    system = FramePositions(frames)
    context = system.CreateDefaultContext()
    system.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(_poses(plant)))
    positions = system.GetOutputPort("positions").Eval(context)
    # The tip lies 0.1 m along b's x axis, which points along world y.
    np.testing.assert_allclose(positions, [1, 2, 3, 0, 0.1, 0.5], atol=1e-15)
    headings = system.GetOutputPort("headings").Eval(context)
    np.testing.assert_allclose(headings, [np.pi / 6, np.pi], atol=1e-12)


def test_frame_origins_in_world_of_a_body_frame_and_an_offset_frame(plant):
    body_frame, tip = plant.GetBodyByName("a").body_frame(), plant.GetFrameByName("tip")
    assert frame_origin(body_frame)[1] is None  # the body's own origin: no offset kept
    np.testing.assert_array_equal(frame_origin(tip)[1], [0.1, 0.0, 0.0])
    poses = _poses(plant)
    assert origin_in_world(poses, frame_origin(body_frame)) == [1.0, 2.0, 3.0]
    np.testing.assert_allclose(origin_in_world(poses, frame_origin(tip)), [0, 0.1, 0.5], atol=1e-15)


def test_cube_poses_are_position_and_yaw_rows_in_body_order(plant):
    bodies = [plant.GetBodyByName("b"), plant.GetBodyByName("a")]
    system = CubePoses(bodies)
    context = system.CreateDefaultContext()
    system.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(_poses(plant)))
    out = system.GetOutputPort("cube_poses").Eval(context)
    np.testing.assert_allclose(out, [0, 0, 0.5, math.pi / 2, 1, 2, 3, math.pi / 6], atol=1e-15)
    assert pose_rows([]).shape == (0, 4)
