"""The phase-only and oracle posteriors: uniform over the cubes resting on the table, and one-hot
on the person's committed cube ("none" when it has none)."""

import numpy as np
import pytest

from systems import packing_task as task
from systems.baseline_posteriors import (
    OraclePosterior,
    UniformPosterior,
    one_hot_probabilities,
    uniform_probabilities,
)

BOX = task.BoxRegion(
    center=(-0.05, 0.48), yaw=0.0, inner_size=(0.26, 0.26), floor_z=0.008, rim_z=0.108
)
Z = 0.0225
# c0, c1 resting on the table; c2 in the box; c3 lifted (held); c4 not seen.
POSITIONS = np.array(
    [[0.0, 0.0, Z], [-0.2, 0.1, Z], [-0.05, 0.48, 0.03], [-0.1, 0.0, 0.15], [np.nan] * 3]
)


def test_uniform_over_the_resting_cubes_outside_the_box():
    valid = np.ones(5, bool)
    p = uniform_probabilities(POSITIONS, valid, BOX, Z, 0.02)
    np.testing.assert_allclose(p, [0.5, 0.5, 0.0, 0.0, 0.0, 0.0])
    valid[1] = False  # not confident: not used
    np.testing.assert_allclose(uniform_probabilities(POSITIONS, valid, BOX, Z, 0.02)[:2], [1, 0])
    # Nothing on the table: all the mass on "none".
    p = uniform_probabilities(POSITIONS[2:], np.ones(3, bool), BOX, Z, 0.02)
    np.testing.assert_allclose(p, [0, 0, 0, 1])


def test_one_hot_on_the_committed_cube_or_none():
    np.testing.assert_allclose(one_hot_probabilities(2.0, 4), [0, 0, 1, 0, 0])
    for cube in (-1.0, 4.0, np.nan):
        np.testing.assert_allclose(one_hot_probabilities(cube, 4), [0, 0, 0, 0, 1])


def test_uniform_posterior_system_reads_positions_and_confidence():
    system = UniformPosterior(5, BOX, Z, 0.02, 0.5)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("object_positions").FixValue(ctx, POSITIONS.ravel())
    out = system.GetOutputPort("object_probabilities")
    np.testing.assert_allclose(out.Eval(ctx), [0.5, 0.5, 0, 0, 0, 0])
    system.GetInputPort("object_confidence").FixValue(ctx, [0.9, 0.3, 0.9, 0.9, 0.9])
    np.testing.assert_allclose(out.Eval(ctx), [1, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="cube_count"):
        UniformPosterior(0, BOX, Z, 0.02, 0.5)


def test_oracle_posterior_system_follows_the_committed_cube():
    system = OraclePosterior(3)
    ctx = system.CreateDefaultContext()
    port = system.GetInputPort("committed_cube")
    out = system.GetOutputPort("object_probabilities")
    port.FixValue(ctx, [1.0])
    np.testing.assert_allclose(out.Eval(ctx), [0, 1, 0, 0])
    port.FixValue(ctx, [-1.0])
    np.testing.assert_allclose(out.Eval(ctx), [0, 0, 0, 1])
