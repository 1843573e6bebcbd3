"""Pruning far obstacles changes nothing that a controller sees."""

import numpy as np
import pytest

from oac_drake.core.broadphase import candidate_obstacles
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet

CHAIN = np.array(
    [
        [0, 0, 0.1575],
        [0, 0, 0.36],
        [0.1, 0.02, 0.53],
        [0.2, 0.05, 0.72],
        [0.37, 0.08, 0.7],
        [0.58, 0.1, 0.68],
        [0.64, 0.12, 0.62],
        [0.67, 0.13, 0.59],
    ]
)
AXES = np.array([[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1.0]])


def _field(k, seed):
    rng = np.random.default_rng(seed)
    centers = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.4], size=(k, 3))
    velocities = rng.normal(scale=0.2, size=(k, 3))
    radii = rng.uniform(0.05, 0.2, size=k)
    return ObstacleSet(centers, velocities, radii)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("influence", [0.0, 0.08])
def test_rows_identical_with_and_without_pruning(seed, influence):
    obstacles = _field(3000, seed)
    v = np.random.default_rng(seed).normal(size=7)
    exact = evaluate_constraints(CHAIN, AXES, v, obstacles, 16, "closest", None, influence)
    pruned = evaluate_constraints(
        CHAIN, AXES, v, obstacles, 16, "closest", None, influence, prune_margin=0.1
    )
    assert exact.active.count > 0
    for name in ("error", "error_rate", "jacobian", "g", "links", "obstacle_ids", "points"):
        np.testing.assert_array_equal(getattr(pruned.active, name), getattr(exact.active, name))
    assert pruned.active.count == exact.active.count
    kept = pruned.kept
    assert kept is not None and kept.size < obstacles.count
    np.testing.assert_array_equal(pruned.g[:, kept], exact.g[:, kept])
    skipped = np.setdiff1d(np.arange(obstacles.count), kept)
    assert np.all(exact.g[:, skipped] >= 0.1 - 1e-12)


def test_candidates_are_a_superset_of_near_obstacles():
    obstacles = _field(5000, 7)
    exact = evaluate_constraints(CHAIN, AXES, np.zeros(7), obstacles, 4, "closest")
    near = np.flatnonzero((exact.g < 0.05).any(axis=0))
    kept = candidate_obstacles(CHAIN, obstacles.centers_by_axis, obstacles.soi_radii, 0.05)
    assert set(near) <= set(kept)
