"""A hand reference source: the generator's human-like ramp (or plain minimum jerk, or the step).

.. pydrake_system::
    name: HandReference
    output_ports:
    - hand_reference
    - hand_reference_velocity
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.human_arm_generator import DEFAULT_REFERENCE, reference


class HandReference(LeafSystem):
    """x_des(t) and its velocity v_ff(t) from ``start`` to ``target`` (3 each, any one frame).

    ``kind`` ``"human_like"`` (default): the time-warped minimum jerk with a lift of
    :func:`systems.human_arm_generator.human_like` over ``duration`` s starting at t = 0;
    ``"min_jerk"``: a plain minimum-jerk ramp; ``"step"``: the target from t = 0 with zero
    velocity. Both outputs depend on time only.
    """

    def __init__(self, start, target, duration: float = 0.9, kind: str = DEFAULT_REFERENCE):
        super().__init__()
        self._start = np.asarray(start, dtype=float).copy()
        self._target = np.asarray(target, dtype=float).copy()
        self._duration = float(duration)
        self._kind = kind
        reference(kind, self._start, self._target, self._duration, [0.0])  # checks ``kind``
        self.DeclareVectorOutputPort(
            "hand_reference", BasicVector(3), lambda c, o: o.SetFromVector(self._at(c)[0])
        )
        self.DeclareVectorOutputPort(
            "hand_reference_velocity", BasicVector(3), lambda c, o: o.SetFromVector(self._at(c)[1])
        )

    def _at(self, context) -> tuple[np.ndarray, np.ndarray]:
        x, v = reference(
            self._kind, self._start, self._target, self._duration, [context.get_time()]
        )
        return x[0], v[0]
