"""LeafSystem measuring the physical clearance of the arm to each obstacle."""

from __future__ import annotations

from collections.abc import Iterable
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import GeometryId, QueryObject
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError


class ClearanceMonitor(LeafSystem):
    """Signed distance between the arm's collision geometry and each obstacle.

    .. pydrake_system::

        name: ClearanceMonitor
        input_ports:
        - query_object
        - obstacles
        output_ports:
        - clearance

    ``clearance`` (k) holds, for obstacle id j, the smallest signed distance
    [m] from any arm geometry to its physical sphere (+inf while it is absent):
    SceneGraph's signed distance to the obstacle's centre minus its physical
    radius. It measures the model's collision shapes, not the segment model
    the controllers use.
    """

    def __init__(
        self,
        arm_geometry_ids: Iterable[GeometryId],
        num_obstacles: int,
        max_distance: float = np.inf,
    ):
        super().__init__()
        self._ids = set(arm_geometry_ids)
        self._k = num_obstacles
        self._max_distance = max_distance
        self._query_port = self.DeclareAbstractInputPort("query_object", Value[QueryObject]())
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        self._clearance_port = self.DeclareVectorOutputPort(
            "clearance", BasicVector(num_obstacles), self._calc
        )

    def get_query_object_input_port(self) -> InputPort:
        return self._query_port

    def get_obstacles_input_port(self) -> InputPort:
        return self._obstacles_port

    def get_clearance_output_port(self) -> OutputPort:
        return self._clearance_port

    def _calc(self, context, output) -> None:
        query = cast(QueryObject, self._query_port.Eval(context))
        obstacles = self._obstacles_port.Eval(context)
        if not isinstance(obstacles, ObstacleSet):
            raise InvalidInputError(
                f"the obstacles input port carries {type(obstacles).__name__}; "
                "it takes an ObstacleSet"
            )
        clearance = np.full(self._k, np.inf)
        for center, radius, obstacle_id in zip(
            obstacles.centers, obstacles.physical_radii, obstacles.ids
        ):
            nearest = np.inf
            for result in query.ComputeSignedDistanceToPoint(center, self._max_distance):
                if result.id_G in self._ids and result.distance < nearest:
                    nearest = result.distance
            clearance[obstacle_id] = nearest - radius
        output.SetFromVector(clearance)
