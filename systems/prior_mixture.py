"""The prior over the reach grid as a Drake system (the densities: :mod:`systems.priors`).

.. pydrake_system::
    name: PriorMixture
    input_ports:
    - human_pose
    - gaze_ray (optional: no gaze)
    - object_positions (optional: no objects)
    - object_mask (optional: all rows valid)
    - object_confidence (optional: all 1)
    output_ports:
    - prior_log_weights
    - prior
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from systems.priors import MixturePrior, PriorParams, grid_log_weights, in_gaze_window, make_mixture
from systems.rates import OBSERVATION_PERIOD


class PriorMixture(LeafSystem):
    """The prior over the reach grid from the person's pose, gaze and the detected objects.

    Ports (world frame): ``human_pose`` (3) the person's base (x, y, yaw) (unconnected: no
    proximity prior); ``gaze_ray`` (6) origin and direction of the gaze (NaN or unconnected:
    no ray this frame); ``object_positions`` (3 x max_objects) stacked centres,
    ``object_mask`` (max_objects) > 0.5 where a row is a detected object, ``object_confidence``
    (max_objects) in (0, 1] (unconnected: 1).

    Outputs: ``prior_log_weights`` (cells) the mixture's log density at each grid cell (zeros
    when no component has data); ``prior`` (abstract) the :class:`MixturePrior` itself, which
    samples and scores.

    State: the gaze rays of the last ``gaze_window`` s, a ring of ``(t, origin, direction)`` rows
    in discrete state, written every ``period`` s by a periodic update (the ray at that instant);
    an initialization event clears it. The outputs read the rays younger than the window.
    """

    def __init__(
        self,
        grid,
        params: PriorParams | None = None,
        max_objects: int = 16,
        table_half=None,
        period: float = OBSERVATION_PERIOD,
    ):
        super().__init__()
        self._params = params or PriorParams()
        self._cells = np.asarray(grid.cells_world, dtype=float).copy()
        self._cells_xy = np.ascontiguousarray(self._cells[:, :2])  # what the densities read
        self._z = float(self._cells[0, 2])
        self._max = int(max_objects)
        self._table_half = None if table_half is None else np.asarray(table_half, float).copy()
        self._period = float(period)
        self._slots = int(math.ceil(self._params.gaze_window / self._period)) + 1

        self._pose = self.DeclareVectorInputPort("human_pose", 3)
        self._ray = self.DeclareVectorInputPort("gaze_ray", 6)
        self._objects = self.DeclareVectorInputPort("object_positions", 3 * self._max)
        self._mask = self.DeclareVectorInputPort("object_mask", self._max)
        self._conf = self.DeclareVectorInputPort("object_confidence", self._max)

        self._rays = self.DeclareDiscreteState(self._empty_ring())
        self.DeclareInitializationDiscreteUpdateEvent(self._reset)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._record)

        tickets = {
            self.discrete_state_ticket(self._rays),
            self._pose.ticket(),
            self._objects.ticket(),
            self._mask.ticket(),
            self._conf.ticket(),
            self.time_ticket(),
        }
        self._entry = self.DeclareCacheEntry(
            "mixture",
            ValueProducer(
                allocate=AbstractValue.Make(MixturePrior({}, {})).Clone, calc=self._calc_mixture
            ),
            tickets,
        )
        mix = {self._entry.ticket()}
        self.DeclareVectorOutputPort(
            "prior_log_weights", BasicVector(len(self._cells)), self._out_log_weights, mix
        )
        self.DeclareAbstractOutputPort(
            "prior", lambda: AbstractValue.Make(MixturePrior({}, {})), self._out_prior, mix
        )

    @property
    def params(self) -> PriorParams:
        return self._params

    # ---- state: the ring of the last rays, rows (t, ox, oy, oz, dx, dy, dz); t NaN: empty

    def _empty_ring(self) -> np.ndarray:
        ring = np.full((self._slots, 7), np.nan)
        return np.concatenate([[0.0], ring.ravel()])  # [next slot, rows...]

    def _reset(self, context, discrete_state):
        discrete_state.set_value(self._rays, self._empty_ring())

    def _record(self, context, discrete_state):
        s = context.get_discrete_state(self._rays).get_value().copy()
        ray = np.asarray(self._ray.Eval(context)) if self._ray.HasValue(context) else None
        if ray is None or not np.all(np.isfinite(ray)):
            return
        slot = int(s[0])
        rows = s[1:].reshape(self._slots, 7)
        rows[slot] = (context.get_time(), *ray)
        s[0] = (slot + 1) % self._slots
        s[1:] = rows.ravel()
        discrete_state.set_value(self._rays, s)

    def recent_rays(self, context) -> np.ndarray:
        """``(k, 6)`` rays (origin, direction) recorded within the gaze window, oldest first."""
        return self._recent(context)[:, 1:]

    def _recent(self, context) -> np.ndarray:
        """``(k, 7)`` rows (t, origin, direction) within the gaze window, oldest first."""
        s = context.get_discrete_state(self._rays).get_value()
        rows = s[1:].reshape(self._slots, 7)
        rows = rows[in_gaze_window(rows[:, 0], context.get_time(), self._params.gaze_window)]
        return rows[np.argsort(rows[:, 0])]

    # ---- outputs

    def _calc_mixture(self, context, value):
        pose = np.asarray(self._pose.Eval(context)) if self._pose.HasValue(context) else None
        if pose is not None and not np.isfinite(pose).all():
            pose = None
        recent = self._recent(context)
        rays, ages = recent[:, 1:], context.get_time() - recent[:, 0]
        objects, conf = None, None
        if self._objects.HasValue(context):
            rows = np.asarray(self._objects.Eval(context)).reshape(self._max, 3)
            valid = np.isfinite(rows).all(axis=1)
            if self._mask.HasValue(context):
                valid &= np.asarray(self._mask.Eval(context)) > 0.5
            c = (
                np.asarray(self._conf.Eval(context))
                if self._conf.HasValue(context)
                else np.ones(self._max)
            )
            if valid.any():
                objects, conf = rows[valid], c[valid]
        mixture = make_mixture(
            self._params,
            self._z,
            pose,
            rays[:, :3] if len(rays) else None,
            rays[:, 3:] if len(rays) else None,
            objects,
            conf,
            self._table_half,
            ages if len(rays) else None,
        )
        value.set_value(mixture)

    def mixture(self, context) -> MixturePrior:
        """The :class:`MixturePrior` behind the outputs."""
        return self._entry.Eval(context)

    def _out_log_weights(self, context, output):
        output.SetFromVector(grid_log_weights(self.mixture(context), self._cells_xy))

    def _out_prior(self, context, value):
        value.set_value(self.mixture(context))
