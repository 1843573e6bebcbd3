"""SceneGraph's signed distance through FCL's failure on touching shapes."""

import logging

import numpy as np
import pytest
from pydrake.geometry import Capsule, GeometryInstance, ProximityProperties, SceneGraph
from pydrake.math import RigidTransform

from oac_drake.systems.pair_distance import TOUCHING_FAILURE, pair_signed_distance

# Two link capsules of a 7-joint arm with a prismatic joint, where a run's
# self-clearance measurement stopped with FCL's error (digits as FCL printed them).
POSE_A = [
    [0.95865704242147276037, -0.28456400864430225761, 0, 0],
    [0.28456400864430225761, 0.95865704242147276037, 0, 0],
    [0, 0, 1, 0.22857142857142859205],
    [0, 0, 0, 1],
]
POSE_B = [
    [0.75625385175923431902, -0.28456400864430225761, 0.58915484949511154333,
     0.11296370618050018131],
    [0.2244834368146100545, 0.95865704242147276037, 0.17488242224882269427,
     0.033531704915914624376],
    [-0.61456268866180208121, 0, 0.78886798750156983395, 0.45839927407924907499],
    [0, 0, 0, 1],
]  # fmt: skip
LENGTH = 0.15714285714285716744
_keep: list = []


def _query(shapes):
    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("test")
    ids = []
    for name, (pose, shape) in shapes.items():
        instance = GeometryInstance(RigidTransform(np.array(pose)), shape, name)
        instance.set_proximity_properties(ProximityProperties())
        ids.append(scene_graph.RegisterAnchoredGeometry(source, instance))
    context = scene_graph.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(context)
    _keep.append((scene_graph, context))  # the query reads both
    return query, ids


def test_touching_capsules_fcl_cannot_measure_are_zero_apart(caplog):
    query, (a, b) = _query(
        {
            "upper": (POSE_A, Capsule(0.05999999999999999778, LENGTH)),
            "lower": (POSE_B, Capsule(0.053333333333333329818, LENGTH)),
        }
    )
    try:
        exact = query.ComputeSignedDistancePairClosestPoints(a, b).distance
    except RuntimeError as error:  # Drake 1.51's FCL
        assert TOUCHING_FAILURE in str(error)
        exact = None
    with caplog.at_level(logging.WARNING):
        distance = pair_signed_distance(query, a, b)
        pair_signed_distance(query, a, b)
    if exact is None:
        assert distance == 0.0
        # One warning for the pair, naming both shapes.
        warnings = [r.getMessage() for r in caplog.records if "taken as 0 m" in r.getMessage()]
        assert len(warnings) == 1 and "upper" in warnings[0] and "lower" in warnings[0]
    else:  # an FCL that measures the pair: its value, which is contact
        assert distance == exact and abs(exact) < 1e-9


def test_separate_shapes_get_the_scene_graphs_distance():
    lifted = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.0], [0, 0, 0, 1]]
    query, (a, b) = _query(
        {"low": (np.eye(4), Capsule(0.1, 0.4)), "high": (lifted, Capsule(0.1, 0.4))}
    )
    assert pair_signed_distance(query, a, b) == pytest.approx(
        1.0 - 0.4 - 0.2, abs=1e-6
    )  # GJK tolerance


def test_other_query_errors_are_raised():
    class Failing:
        def ComputeSignedDistancePairClosestPoints(self, a, b):  # noqa: N802 (Drake's name)
            raise RuntimeError("the geometry pair is not supported")

    with pytest.raises(RuntimeError, match="not supported"):
        pair_signed_distance(Failing(), None, None)
