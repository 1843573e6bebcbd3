"""LeafSystem measuring the physical clearance of the arm to each obstacle."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import GeometryId, QueryObject
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.validation import check_number
from oac_drake.errors import InvalidInputError
from oac_drake.systems.pair_distance import pair_signed_distance
from oac_drake.systems.self_clearance_monitor import SEARCH_MARGIN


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

    A sphere's query is bounded by the last evaluation's distance plus
    ``SEARCH_MARGIN``, so that SceneGraph's broadphase skips the far arm
    geometry; when no arm geometry lies within the bound the query is
    repeated with ``max_distance``, so the output is exact either way.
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

        Raises:
            InvalidInputError: ``num_obstacles`` is not an integer >= 0, or
                ``obstacle_geometry_ids`` does not hold one entry per obstacle.
                An obstacle whose shape id is not below ``num_obstacles`` is
                refused when the clearance is evaluated.
        """
        super().__init__()
        check_number(num_obstacles, "num_obstacles", low=0, integer=True)
        num_obstacles = int(num_obstacles)
        self._arm_ids = list(arm_geometry_ids)
        self._ids = set(self._arm_ids)
        self._shape_geometry = (
            [None] * num_obstacles if obstacle_geometry_ids is None else list(obstacle_geometry_ids)
        )
        if len(self._shape_geometry) != num_obstacles:
            raise InvalidInputError(
                f"obstacle_geometry_ids must hold one entry per obstacle ({num_obstacles}); "
                f"got {len(self._shape_geometry)}"
            )
        self._k = num_obstacles
        self._max_distance = max_distance
        # Search radii only (per obstacle, the last nearest distance plus
        # SEARCH_MARGIN): the output never depends on them.
        self._reach = np.full(num_obstacles, np.inf)
        self._laid_out: tuple[ObstacleSet, tuple[list, list]] | None = None
        self._query_port = self.DeclareAbstractInputPort("query_object", Value[QueryObject]())
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        self._clearance_port = self.DeclareVectorOutputPort(
            "clearance", BasicVector(num_obstacles), self._calc
        )

    @property
    def arm_geometry_ids(self) -> list[GeometryId]:
        """The arm's collision geometry measured."""
        return list(self._arm_ids)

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
        pairwise, spheres = self._layout(obstacles)
        clearance = np.full(self._k, np.inf)
        for j, shape in pairwise:
            clearance[j] = min(pair_signed_distance(query, arm, shape) for arm in self._arm_ids)
        reach = self._reach
        for center, radius, j in spheres:
            nearest = self._nearest_to(query, center, min(reach[j], self._max_distance))
            if nearest == np.inf and reach[j] < self._max_distance:
                nearest = self._nearest_to(query, center, self._max_distance)
            # Exact either way: a geometry not reported is farther than the reach.
            reach[j] = max(nearest, 0.0) + SEARCH_MARGIN
            clearance[j] = min(clearance[j], nearest - radius)
        output.SetFromVector(clearance)

    def _nearest_to(self, query: QueryObject, center: np.ndarray, reach: float) -> float:
        """The smallest distance from ``center`` to an arm geometry within ``reach`` (else inf)."""
        ids = self._ids
        return min(
            (
                result.distance
                for result in query.ComputeSignedDistanceToPoint(center, reach)  # type: ignore[arg-type]  # pydrake stub
                if result.id_G in ids
            ),
            default=np.inf,
        )

    def _layout(self, obstacles: ObstacleSet) -> tuple[list, list]:
        """The shapes measured pairwise and the spheres measured from their centres.

        Kept for the last ObstacleSet seen (immutable): a fixed set is laid
        out once.
        """
        if self._laid_out is not None and self._laid_out[0] is obstacles:
            return self._laid_out[1]
        ids = obstacles.shape_ids.tolist()
        # Shape ids are >= 0 (ObstacleSet checks); one past k has no output slot.
        beyond = [j for j in ids if j >= self._k]
        if beyond:
            raise InvalidInputError(
                f"the obstacles input has shape id {beyond[0]}; this monitor measures "
                f"num_obstacles = {self._k}: shape ids in [0, {self._k})"
            )
        pairwise_ids = {j for j in ids if self._shape_geometry[j] is not None}
        pairwise = [(j, self._shape_geometry[j]) for j in sorted(pairwise_ids)]
        spheres = [
            (center, radius, j)
            for center, radius, j in zip(obstacles.centers, obstacles.physical_radii.tolist(), ids)
            if j not in pairwise_ids
        ]
        self._laid_out = (obstacles, (pairwise, spheres))
        return pairwise, spheres
