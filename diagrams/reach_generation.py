"""The reach-generation Diagram: the HumanArmGenerator integrating q in its own discrete state.

Nothing but kinematics: the generator's commanded joints are not sent to a plant (no PD lag);
a :class:`systems.hand_reference.HandReference` feeds it the reference, a constant source gives
its initial arm state, and a logger records the hand at 30 Hz. The result equals the plain core
(:meth:`systems.human_arm_generator.HumanArmCore.reach`) sample by sample; the Diagram is the
form the full simulation uses, the core the form the dataset uses.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from models import human_model
from systems.hand_reference import HandReference
from systems.human_arm_generator import (
    DEFAULT_REFERENCE,
    N_SAMPLES,
    SAMPLE_RATE,
    GeneratorParams,
    HumanArmGenerator,
)


def make_reach_generation_diagram(
    target_W,
    q0=None,
    *,
    height: float = human_model.DEFAULT_HEIGHT,
    duration: float = 0.9,
    reference_kind: str = DEFAULT_REFERENCE,
    params: GeneratorParams | None = None,
    obstacles_W=None,
    X_W_base: RigidTransform | None = None,
):
    """(diagram, generator, logger): one reach from posture ``q0`` (default home) to a target.

    Points are world-frame; ``X_W_base`` places the person (default: at the origin).
    """
    X = X_W_base if X_W_base is not None else RigidTransform()
    q0 = np.asarray(human_model.HOME_POSTURE if q0 is None else q0, dtype=float)
    builder = DiagramBuilder()
    obstacles = np.zeros((0, 3)) if obstacles_W is None else np.atleast_2d(obstacles_W)
    generator = builder.AddSystem(
        HumanArmGenerator(height, params, max_obstacles=max(len(obstacles), 1), X_W_base=X)
    )
    generator.set_name("human_arm_generator")
    start_W = X.multiply(generator.core.hand_position(np.clip(q0, *generator.core_limits)))
    reference = builder.AddSystem(HandReference(start_W, target_W, duration, reference_kind))
    builder.Connect(
        reference.GetOutputPort("hand_reference"), generator.GetInputPort("hand_reference")
    )
    builder.Connect(
        reference.GetOutputPort("hand_reference_velocity"),
        generator.GetInputPort("hand_reference_velocity"),
    )
    arm = builder.AddSystem(ConstantVectorSource(np.concatenate([q0, np.zeros_like(q0)])))
    builder.Connect(arm.get_output_port(), generator.GetInputPort("arm_state"))
    if len(obstacles):
        points = builder.AddSystem(ConstantVectorSource(obstacles.ravel()))
        builder.Connect(points.get_output_port(), generator.GetInputPort("obstacle_points"))
    logger = LogVectorOutput(
        generator.GetOutputPort("hand_position"), builder, publish_period=1.0 / SAMPLE_RATE
    )
    return builder.Build(), generator, logger


def simulate_reach(diagram, logger, simulator: Simulator | None = None) -> np.ndarray:
    """Runs (or re-runs, from t = 0) a reach Diagram; returns the (90, 3) world hand samples."""
    if simulator is None:
        simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetDefaultContext(context)
    context.SetTime(0.0)
    logger.FindMutableLog(context).Clear()
    simulator.Initialize()
    simulator.AdvanceTo((N_SAMPLES - 1) / SAMPLE_RATE)
    data = logger.FindLog(context).data().T
    return data[:N_SAMPLES]


def generate_reach(target_W, q0=None, **kwargs) -> np.ndarray:
    """One reach by the Diagram: the (90, 3) hand samples at k / 30 s (world frame)."""
    diagram, _generator, logger = make_reach_generation_diagram(target_W, q0, **kwargs)
    return simulate_reach(diagram, logger)
