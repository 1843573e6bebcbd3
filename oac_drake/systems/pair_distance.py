"""SceneGraph's signed distance of one geometry pair, through FCL's failure on touching shapes."""

from __future__ import annotations

import logging

from pydrake.geometry import GeometryId, QueryObject

_log = logging.getLogger(__name__)

#: What FCL's penetration solver (EPA) raises when two convex shapes touch to
#: within rounding: GJK finds them intersecting by ~1e-15 m, and EPA's
#: polytope then leaves the origin outside it ("This should already have
#: been identified as separating"; fcl issues 390, 408, 445). Two capsules
#: of a prismatic joint sliding along each other meet it.
TOUCHING_FAILURE = "validateNearestFeatureOfPolytopeBeing"

_reported: set[tuple[GeometryId, GeometryId]] = set()


def pair_signed_distance(query: QueryObject, a: GeometryId, b: GeometryId) -> float:
    """The signed distance [m] of geometries ``a`` and ``b``: SceneGraph's, or 0 where FCL fails.

    ``query.ComputeSignedDistancePairClosestPoints(a, b).distance``. Where FCL
    raises its touching-shapes failure (:data:`TOUCHING_FAILURE`), the shapes
    are within rounding of contact and the distance is 0, with a warning
    naming the pair, once per pair; any other error is raised.
    """
    try:
        return query.ComputeSignedDistancePairClosestPoints(a, b).distance
    except RuntimeError as error:
        if TOUCHING_FAILURE not in str(error):
            raise
        if (a, b) not in _reported:
            _reported.add((a, b))
            inspector = query.inspector()
            _log.warning(
                "SceneGraph could not measure %s against %s, which touch to within rounding "
                "(FCL's EPA failure on touching shapes): taken as 0 m apart",
                inspector.GetName(a),
                inspector.GetName(b),
            )
        return 0.0
