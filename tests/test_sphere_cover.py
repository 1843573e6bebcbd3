"""Sphere covers contain their shape and reach at most the margin beyond it."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.core.obstacles import ObstacleSet, nearest_per_shape
from oac_drake.core.sphere_cover import shape_signed_distance, sphere_cover
from oac_drake.errors import InvalidInputError

SHAPES = [
    ("sphere", [0.1], 0.01),
    ("box", [0.3, 0.2, 0.04], 0.01),
    ("box", [0.1, 0.1, 0.1], 0.02),
    ("box", [0.4, 0.05, 0.005], 0.01),
    ("cylinder", [0.05, 0.3], 0.01),
    ("cylinder", [0.15, 0.02], 0.01),
    ("capsule", [0.04, 0.25], 0.01),
    ("capsule", [0.04, 0.0], 0.01),
]


def _union_distance(cover, points):
    """Signed distance of points to the union of the cover's spheres."""
    gaps = np.linalg.norm(points[:, None, :] - cover.centers[None], axis=2) - cover.radii
    return gaps.min(axis=1)


@pytest.mark.parametrize(("kind", "size", "margin"), SHAPES)
def test_cover_contains_the_shape(kind, size, margin):
    rng = np.random.default_rng(0)
    cover = sphere_cover(kind, size, margin)
    points = rng.uniform(-1.0, 1.0, (15_000, 3)) * _half_extents(kind, size)
    inside = points[shape_signed_distance(kind, size, points) <= 0.0]
    assert len(inside) > 500
    assert _union_distance(cover, inside).max() <= 1e-12


def _half_extents(kind, size):
    """The half widths of the shape's bounding box."""
    if kind == "sphere":
        return np.full(3, size[0])
    if kind == "box":
        return np.asarray(size) / 2.0
    cap = size[0] if kind == "capsule" else 0.0
    return np.array([size[0], size[0], size[1] / 2.0 + cap])


@pytest.mark.parametrize(("kind", "size", "margin"), SHAPES)
def test_cover_reaches_at_most_the_margin_beyond_the_shape(kind, size, margin):
    rng = np.random.default_rng(1)
    cover = sphere_cover(kind, size, margin)
    directions = rng.normal(size=(60_000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    sphere = rng.integers(len(cover.radii), size=len(directions))
    # Points on the spheres' surfaces: the farthest the union reaches.
    surface = cover.centers[sphere] + directions * cover.radii[sphere, None]
    beyond = shape_signed_distance(kind, size, surface)
    assert beyond.max() <= margin + 1e-12
    assert beyond.max() <= cover.excess + 1e-12
    assert cover.excess <= margin


def test_signed_distance_of_a_box_is_exact_at_known_points():
    size = [0.2, 0.4, 0.6]
    points = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.2, 0.3, 0.0]])
    expected = [-0.1, 0.2, np.hypot(0.1, 0.1)]
    np.testing.assert_allclose(shape_signed_distance("box", size, points), expected)


@pytest.mark.parametrize(
    ("kind", "size", "margin", "match"),
    [
        ("cone", [0.1], 0.01, "unknown shape kind"),
        ("box", [0.1, 0.1], 0.01, "3 finite numbers"),
        ("box", [0.1, -0.1, 0.1], 0.01, "positive"),
        ("capsule", [0.1, 0.2], 0.0, "margin"),
        ("box", [10.0, 10.0, 10.0], 0.001, "more than"),
    ],
)
def test_bad_requests_are_refused(kind, size, margin, match):
    with pytest.raises(InvalidInputError, match=match):
        sphere_cover(kind, size, margin)


def test_nearest_per_shape_keeps_one_candidate_per_link_and_shape():
    g = np.array([[0.3, 0.1, 0.1, 0.5, -0.2], [0.0, 0.4, 0.2, 0.1, 0.3]])
    shapes = np.array([7, 7, 7, 2, 9])
    kept = nearest_per_shape(g, shapes)
    inf = np.inf
    np.testing.assert_array_equal(kept, [[inf, 0.1, inf, 0.5, -0.2], [0.0, inf, inf, 0.1, 0.3]])


def test_obstacle_set_refuses_a_shape_split_in_two_runs():
    with pytest.raises(InvalidInputError, match="contiguous"):
        ObstacleSet(np.zeros((3, 3)), soi_radii=0.1, shape_ids=np.array([1, 2, 1]))
