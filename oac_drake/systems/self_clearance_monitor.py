"""LeafSystem measuring how close the arm comes to itself, from SceneGraph's collision geometry."""

from __future__ import annotations

from collections.abc import Iterable
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import GeometryId, QueryObject
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort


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
    """

    def __init__(self, geometry_pairs: Iterable[tuple[GeometryId, GeometryId]]):
        """Declares the ports.

        Args:
            geometry_pairs: the collision geometry pairs measured.
        """
        super().__init__()
        self._pairs = list(geometry_pairs)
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

    def get_query_object_input_port(self) -> InputPort:
        """SceneGraph's query object."""
        return self._query_port

    def get_self_clearance_output_port(self) -> OutputPort:
        """(1) the smallest signed distance of the pairs [m]."""
        return self._clearance_port

    def _distances(self, context, measured: np.ndarray) -> np.ndarray:
        """Signed distances of the pairs flagged in ``measured``."""
        query = cast(QueryObject, self._query_port.Eval(context))
        return np.array(
            [
                query.ComputeSignedDistancePairClosestPoints(a, b).distance
                for (a, b), flag in zip(self._pairs, measured)
                if flag
            ]
        )

    def _initialize(self, context, discrete_state) -> None:
        """Flags the pairs that do not overlap at the initial configuration."""
        if self._pairs:
            every = np.ones(len(self._pairs), dtype=bool)
            flags = (self._distances(context, every) >= 0.0).astype(float)
            discrete_state.set_value(self._measured, flags)

    def _calc(self, context, output) -> None:
        measured = context.get_discrete_state(self._measured).value() > 0.0
        nearest = np.inf
        if measured.any():
            nearest = float(self._distances(context, measured).min())
        output.SetAtIndex(0, nearest)
