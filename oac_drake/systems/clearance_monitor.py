"""LeafSystem measuring the physical clearance of the arm to each obstacle."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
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

    ``clearance`` (k) holds, for obstacle (shape id) j, the smallest signed
    distance [m] from any arm geometry to it (+inf while it is absent). For a
    sphere, SceneGraph's signed distance to its centre minus its radius; for
    a shape registered with SceneGraph (``obstacle_geometry_ids[j]`` given),
    SceneGraph's signed distance between each arm geometry and the shape's
    geometry (``ComputeSignedDistancePairClosestPoints``), so a box is
    measured as a box. It measures the model's collision shapes, not the
    segment model the controllers use.
    """

    def __init__(
        self,
        arm_geometry_ids: Iterable[GeometryId],
        num_obstacles: int,
        max_distance: float = np.inf,
        obstacle_geometry_ids: Sequence[GeometryId | None] | None = None,
    ):
        """Declares the ports.

        Args:
            arm_geometry_ids: the arm's collision geometry.
            num_obstacles: k, the obstacles (shapes) measured.
            max_distance: spheres farther than this from the arm read +inf.
            obstacle_geometry_ids: per obstacle j, its geometry, measured
                pairwise; None (or an entry None) measures a sphere from its centre.
        """
        super().__init__()
        self._arm_ids = list(arm_geometry_ids)
        self._ids = set(self._arm_ids)
        self._shape_geometry = (
            [None] * num_obstacles if obstacle_geometry_ids is None else list(obstacle_geometry_ids)
        )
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
        """SceneGraph's query object."""
        return self._query_port

    def get_obstacles_input_port(self) -> InputPort:
        """The obstacles present (an ObstacleSet)."""
        return self._obstacles_port

    def get_clearance_output_port(self) -> OutputPort:
        """(k) clearance per obstacle [m]."""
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
        pairwise = {
            j
            for j in np.unique(obstacles.shape_ids).tolist()
            if self._shape_geometry[j] is not None
        }
        for j in pairwise:
            shape = self._shape_geometry[j]
            clearance[j] = min(
                query.ComputeSignedDistancePairClosestPoints(arm, shape).distance
                for arm in self._arm_ids
            )
        for center, radius, obstacle_id in zip(
            obstacles.centers, obstacles.physical_radii, obstacles.shape_ids
        ):
            if int(obstacle_id) in pairwise:
                continue
            nearest = np.inf
            for result in query.ComputeSignedDistanceToPoint(center, self._max_distance):
                if result.id_G in self._ids and result.distance < nearest:
                    nearest = result.distance
            clearance[obstacle_id] = min(clearance[obstacle_id], nearest - radius)
        output.SetFromVector(clearance)
