"""The real-time ABC intent estimator as a Drake system.

The inference itself is plain code: the grid ABC (:mod:`systems.grid_abc`), its posterior
(:mod:`systems.posterior`) and the per-frame loop of onset, first inference, replay and
running sums (:mod:`systems.reach_tracker`), the one loop that ``hrc predict`` and ``hrc
evaluate-intent`` run too. The paper's Algorithm 1 in its direct form is
:mod:`systems.abc_algorithm1`.

.. pydrake_system::
    name: AbcIntentEstimator
    input_ports:
    - hand_position
    - prior_log_weights (optional: uniform)
    - reach_gate (optional: open)
    - object_positions (optional: no objects)
    - object_mask (optional: all rows valid)
    output_ports:
    - posterior
    - object_probabilities
    - map_target
    - estimator_status
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from systems.grid_abc import GridAbc
from systems.posterior import DEFAULT_OBJECT_RADIUS, Posterior
from systems.rates import OBSERVATION_PERIOD
from systems.reach_onset import OnsetParams
from systems.reach_tracker import ReachTracker

STATUS_NAMES = (
    "reaching",
    "frames_since_onset",
    "accepted",
    "tolerance",
    "fallback",
    "entropy",
    "skipped",
    "onset_time",
)


class AbcIntentEstimator(LeafSystem):
    """The grid ABC at the observation rate: onset detection, per-reach cache, posterior.

    Ports (world frame): ``hand_position`` (3) the observed hand (NaN: a dropout);
    ``prior_log_weights`` (cells) log prior weights over the grid (unconnected: uniform);
    ``reach_gate`` (1) > 0.5 while the hand may be reaching, i.e. the human is idle or reaching
    (connect it from the phase so transports and retreats are not read as reaches; unconnected:
    always open); ``object_positions`` (3 x max_objects) stacked object centres and
    ``object_mask`` (max_objects) > 0.5 where a row is a present object.

    Outputs: ``posterior`` (cells) normalised weights (the prior before an onset and while the
    gate is closed); ``object_probabilities`` (max_objects + 1) each object's probability of
    being the target, the last entry "none" (sums to 1); ``map_target`` (3) the MAP cell;
    ``estimator_status`` (8): :data:`STATUS_NAMES`.

    Every ``period`` s a periodic update feeds the hand and the gate to a
    :class:`~systems.reach_tracker.ReachTracker` (``onset``: its detector's thresholds; None:
    the defaults at ``1 / period`` Hz). State: the tracker's
    :class:`~systems.reach_tracker.TrackerState`, one abstract-state value whose copy is free
    (the update makes a new one). An initialization event resets it, so re-initialising a
    Context reproduces a run.
    """

    def __init__(
        self,
        abc: GridAbc | None = None,
        max_objects: int = 16,
        object_radius: float = DEFAULT_OBJECT_RADIUS,
        onset: OnsetParams | None = None,
        period: float = OBSERVATION_PERIOD,
    ):
        super().__init__()
        self._abc = abc if abc is not None else GridAbc()
        self._tracker = ReachTracker(self._abc, onset or OnsetParams(rate=1.0 / period))
        self._max_objects = int(max_objects)
        self._radius = float(object_radius)
        n = self._abc.n_cells

        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self._prior = self.DeclareVectorInputPort("prior_log_weights", n)
        self._gate = self.DeclareVectorInputPort("reach_gate", 1)
        self._objects = self.DeclareVectorInputPort("object_positions", 3 * self._max_objects)
        self._object_mask = self.DeclareVectorInputPort("object_mask", self._max_objects)

        self._state = self.DeclareAbstractState(AbstractValue.Make(self._tracker.initial_state()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._reset)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

        tickets = {self.abstract_state_ticket(self._state), self._prior.ticket()}
        self._posterior_entry = self.DeclareCacheEntry(
            "posterior",
            ValueProducer(
                allocate=AbstractValue.Make(self._abc.prior_posterior()).Clone,
                calc=self._calc_posterior,
            ),
            tickets,
        )
        post = {self._posterior_entry.ticket()}
        self.DeclareVectorOutputPort("posterior", BasicVector(n), self._out_posterior, post)
        self.DeclareVectorOutputPort(
            "object_probabilities",
            BasicVector(self._max_objects + 1),
            self._out_objects,
            post | {self._objects.ticket(), self._object_mask.ticket()},
        )
        self.DeclareVectorOutputPort("map_target", BasicVector(3), self._out_map, post)
        self.DeclareVectorOutputPort(
            "estimator_status", BasicVector(len(STATUS_NAMES)), self._out_status, post
        )

    @property
    def abc(self) -> GridAbc:
        """The grid ABC core this system wraps."""
        return self._abc

    @property
    def tracker(self) -> ReachTracker:
        """The per-frame loop this system runs."""
        return self._tracker

    # ---- state

    def _reset(self, context, state):
        state.get_mutable_abstract_state(self._state).set_value(self._tracker.initial_state())

    def _update(self, context, state):
        gate = not self._gate.HasValue(context) or self._gate.Eval(context)[0] > 0.5
        old = context.get_abstract_state(self._state).get_value()
        new = self._tracker.step(old, self._hand.Eval(context), gate)
        state.get_mutable_abstract_state(self._state).set_value(new)

    # ---- outputs

    def _calc_posterior(self, context, value):
        tracked = context.get_abstract_state(self._state).get_value()
        prior = self._prior.Eval(context) if self._prior.HasValue(context) else None
        value.set_value(self._tracker.posterior(tracked, prior))

    def posterior(self, context) -> Posterior:
        """The :class:`~systems.posterior.Posterior` behind the outputs."""
        return self._posterior_entry.Eval(context)

    def _out_posterior(self, context, output):
        output.SetFromVector(self.posterior(context).weights)

    def _out_objects(self, context, output):
        post = self.posterior(context)
        out = np.zeros(self._max_objects + 1)
        if self._objects.HasValue(context):
            objects = np.asarray(self._objects.Eval(context)).reshape(self._max_objects, 3)
            valid = (
                np.asarray(self._object_mask.Eval(context)) > 0.5
                if self._object_mask.HasValue(context)
                else None
            )
            probs = post.object_probabilities(objects, self._radius, valid)
            out[:-1], out[-1] = probs.per_object, probs.none
        else:
            out[-1] = 1.0
        output.SetFromVector(out)

    def _out_map(self, context, output):
        output.SetFromVector(self.posterior(context).map_target)

    def _out_status(self, context, output):
        tracked = context.get_abstract_state(self._state).get_value()
        post = self.posterior(context)
        reaching = tracked.reaching
        output.SetFromVector(
            [
                float(reaching),
                post.frames if reaching else 0.0,
                post.accepted,
                post.tolerance,
                float(post.fallback),
                post.entropy,
                post.skipped,
                tracked.onset_time,
            ]
        )
