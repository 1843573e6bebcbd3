"""LeafSystem measuring how close the arm comes to itself, from SceneGraph's collision geometry."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import GeometryId, QueryObject
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

from oac_drake.systems.pair_distance import pair_signed_distance

_log = logging.getLogger(__name__)

#: How far past the last evaluation's nearest pair the next one searches [m].
SEARCH_MARGIN = 0.02


class SelfClearanceMonitor(LeafSystem):
    """The smallest signed distance between the arm's non-adjacent link volumes.

    .. pydrake_system::

        name: SelfClearanceMonitor
        input_ports:
        - query_object
        output_ports:
        - self_clearance

    ``self_clearance`` (1) is the minimum over the measured geometry pairs of
    SceneGraph's signed distance (``ComputeSignedDistancePairClosestPoints``)
    [m]: negative while two link volumes overlap, +inf with no pair. The pairs
    come from :func:`~oac_drake.model.self_pairs.self_collision_geometry_pairs`
    (adjacent and welded links skipped). A pair that already overlaps when
    the context is initialized is a structural overlap of the model (two
    wrist links across a short one), not a collision of the run: it is left
    out until the next initialization (a discrete state of one flag per pair).
    It measures the model's collision shapes, not the capsules the
    controllers use.

    Each evaluation asks SceneGraph once for every unfiltered pair within a
    search distance (``ComputeSignedDistancePairwiseClosestPoints``, whose
    broadphase skips the far pairs) and measures the pairs SceneGraph filters
    one by one. The search distance is the last evaluation's result plus
    ``SEARCH_MARGIN``; when no measured pair lies within it the search is
    repeated without a bound, so the output is the exact minimum whatever the
    distance (docs/design.md, "Measuring a run").
    """

    def __init__(self, geometry_pairs: Iterable[tuple[GeometryId, GeometryId]]):
        """Declares the ports.

        Args:
            geometry_pairs: the collision geometry pairs measured.
        """
        super().__init__()
        self._pairs = list(geometry_pairs)
        # (id_A, id_B) -> pair index, both orders, for the pairs SceneGraph
        # reports; the indices of the pairs it filters. Set at initialization.
        self._reported: dict[tuple[GeometryId, GeometryId], int] | None = None
        self._filtered: list[int] = []
        # A search radius only: the output never depends on it.
        self._search = np.inf
        self._query_port = self.DeclareAbstractInputPort("query_object", Value[QueryObject]())
        self._measured = self.DeclareDiscreteState(np.ones(len(self._pairs)))  # type: ignore[arg-type]  # pydrake stub
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self._clearance_port = self.DeclareVectorOutputPort(
            "self_clearance",
            BasicVector(1),
            self._calc,
            prerequisites_of_calc={self.all_input_ports_ticket(), self.all_state_ticket()},
        )

    @property
    def num_pairs(self) -> int:
        """The number of geometry pairs measured."""
        return len(self._pairs)

    def measured_pairs(self, context) -> list[tuple[GeometryId, GeometryId]]:
        """The pairs measured in ``context``: those apart at its initialization."""
        flags = context.get_discrete_state(self._measured).value()
        return [pair for pair, flag in zip(self._pairs, flags) if flag > 0.0]

    def get_query_object_input_port(self) -> InputPort:
        """SceneGraph's query object."""
        return self._query_port

    def get_self_clearance_output_port(self) -> OutputPort:
        """(1) the smallest signed distance of the pairs [m]."""
        return self._clearance_port

    def _distances(self, context, measured: np.ndarray) -> np.ndarray:
        """Signed distances of the pairs flagged in ``measured``, one query each."""
        query = cast(QueryObject, self._query_port.Eval(context))
        return np.array(
            [
                pair_signed_distance(query, a, b)
                for (a, b), flag in zip(self._pairs, measured)
                if flag
            ]
        )

    def _sort_pairs(self, query: QueryObject) -> None:
        """Splits the pairs into those SceneGraph reports and those it filters."""
        inspector = query.inspector()
        reported: dict[tuple[GeometryId, GeometryId], int] = {}
        self._filtered = []
        for i, (a, b) in enumerate(self._pairs):
            if inspector.CollisionFiltered(a, b):
                self._filtered.append(i)
            else:
                reported[(a, b)] = reported[(b, a)] = i
        self._reported = reported
        self._search = np.inf

    def _nearest(self, query: QueryObject, measured: np.ndarray) -> float:
        """The smallest signed distance of the measured pairs (see the class notes)."""
        if self._reported is None:
            self._sort_pairs(query)
        reported = cast(dict, self._reported)
        nearest = min(
            (pair_signed_distance(query, *self._pairs[i]) for i in self._filtered if measured[i]),
            default=np.inf,
        )
        if not reported:
            return nearest
        for reach in (self._search, np.inf):
            try:
                pairs = query.ComputeSignedDistancePairwiseClosestPoints(reach)
            except RuntimeError:
                # A pair of shapes SceneGraph cannot measure, outside the
                # arm: measure the arm's pairs one by one from now on.
                self._reported, self._filtered = {}, list(range(len(self._pairs)))
                return self._nearest(query, measured)
            for pair in pairs:
                i = reported.get((pair.id_A, pair.id_B))
                if i is not None and measured[i]:
                    nearest = min(nearest, pair.distance)
            # Exact: every measured pair not reported is farther than reach.
            if nearest <= reach:
                break
        self._search = max(nearest, 0.0) + SEARCH_MARGIN
        return nearest

    def _initialize(self, context, discrete_state) -> None:
        """Flags the pairs that do not overlap at the initial configuration.

        Warns when such an overlap is between shapes SceneGraph does not
        filter: the plant's contact then pushes the two links apart from
        the first step, whatever the controller does.
        """
        if self._pairs:
            query = cast(QueryObject, self._query_port.Eval(context))
            self._sort_pairs(query)
            every = np.ones(len(self._pairs), dtype=bool)
            distances = self._distances(context, every)
            discrete_state.set_value(self._measured, (distances >= 0.0).astype(float))
            filtered = set(self._filtered)
            touching = [i for i in np.flatnonzero(distances < 0.0) if i not in filtered]
            if touching:
                _warn_of_contact(query.inspector(), self._pairs, distances, touching)

    def _calc(self, context, output) -> None:
        measured = context.get_discrete_state(self._measured).value() > 0.0
        nearest = np.inf
        if measured.any():
            nearest = self._nearest(cast(QueryObject, self._query_port.Eval(context)), measured)
        output.SetAtIndex(0, nearest)


def _warn_of_contact(inspector, pairs, distances: np.ndarray, touching: list) -> None:
    """Warns of the arm's own shapes that overlap at the start with their contact not filtered."""
    deepest = min(touching, key=lambda i: distances[i])
    a, b = (inspector.GetName(inspector.GetFrameId(g)) for g in pairs[deepest])
    _log.warning(
        "the arm's links %s and %s overlap by %.1f mm at the start (%d such pair(s) in all), "
        "and their contact is not filtered: the plant pushes them apart from the first step, "
        "whatever the controller does. Filter the pair in the model (a "
        "drake:collision_filter_group, or CollisionFilterDeclaration in your diagram) or "
        "fix its collision geometry",
        a,
        b,
        -1e3 * distances[deepest],
        len(touching),
    )
