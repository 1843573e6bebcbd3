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

    ``self_clearance`` (1) is the minimum over the given geometry pairs of
    SceneGraph's signed distance (``ComputeSignedDistancePairClosestPoints``)
    [m]: negative while two link volumes overlap, +inf with no pair. The pairs
    come from :func:`~oac_drake.model.self_pairs.self_collision_geometry_pairs`
    (adjacent and welded links skipped). It measures the model's collision
    shapes, not the capsules the controllers use.
    """

    def __init__(self, geometry_pairs: Iterable[tuple[GeometryId, GeometryId]]):
        """Declares the ports.

        Args:
            geometry_pairs: the collision geometry pairs measured.
        """
        super().__init__()
        self._pairs = list(geometry_pairs)
        self._query_port = self.DeclareAbstractInputPort("query_object", Value[QueryObject]())
        self._clearance_port = self.DeclareVectorOutputPort(
            "self_clearance", BasicVector(1), self._calc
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

    def _calc(self, context, output) -> None:
        query = cast(QueryObject, self._query_port.Eval(context))
        nearest = np.inf
        for a, b in self._pairs:
            distance = query.ComputeSignedDistancePairClosestPoints(a, b).distance
            if distance < nearest:
                nearest = distance
        output.SetAtIndex(0, nearest)
