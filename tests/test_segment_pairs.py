"""Closest points of segment pairs against brute force, parallel and degenerate pairs included."""

from __future__ import annotations

import numpy as np

from oac_drake.core.segment_pairs import closest_segment_points

RNG = np.random.default_rng(2026)
GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def _point_segment(p: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """Distance of a point to a segment: the clipped projection."""
    d = b1 - b0
    length = d @ d
    t = 0.0 if length == 0.0 else float(np.clip((p - b0) @ d / length, 0.0, 1.0))
    return float(np.linalg.norm(p - b0 - t * d))


def _brute_force(a0, a1, b0, b1, argmin: bool = False):
    """The minimum over s of the point-segment distance of A(s): convex in s, by golden section."""

    def along(s):
        return _point_segment(a0 + s * (a1 - a0), b0, b1)

    low, high = 0.0, 1.0
    for _ in range(80):
        x1 = high - GOLDEN * (high - low)
        x2 = low + GOLDEN * (high - low)
        if along(x1) <= along(x2):
            high = x2
        else:
            low = x1
    if argmin:
        return 0.5 * (low + high)
    grid = np.linspace(0.0, 1.0, 41)  # guards the search's ends
    return min(along(0.5 * (low + high)), min(along(s) for s in grid))


def _cases(count: int) -> list[tuple[np.ndarray, ...]]:
    cases = []
    for i in range(count):
        a0, a1, b0, b1 = RNG.normal(size=(4, 3)) * RNG.choice([0.05, 0.3, 1.0])
        kind = i % 6
        if kind == 1:  # parallel, overlapping or not
            b1 = b0 + (a1 - a0) * RNG.uniform(-2.0, 2.0)
        elif kind == 2:  # collinear
            b0 = a0 + (a1 - a0) * RNG.uniform(-1.5, 1.5)
            b1 = a0 + (a1 - a0) * RNG.uniform(-1.5, 1.5)
        elif kind == 3:  # the first segment is a point
            a1 = a0.copy()
        elif kind == 4:  # both are points
            a1, b1 = a0.copy(), b0.copy()
        elif kind == 5:  # crossing: distance 0
            s, t = RNG.uniform(0.0, 1.0, 2)
            b0 = a0 + s * (a1 - a0) - t * (b1 - b0)
            b1 = b0 + (b1 - b0)
        cases.append((a0, a1, b0, b1))
    return cases


def test_against_brute_force_to_1e_9():
    cases = _cases(300)
    a0, a1, b0, b1 = (np.array(x) for x in zip(*cases))
    result = closest_segment_points(a0, a1, b0, b1)
    for i, case in enumerate(cases):
        assert abs(result.distances[i] - _brute_force(*case)) <= 1e-9, (i, case)
    # The points are on their segments, at the parameters reported, at the distance reported.
    assert np.all((result.s >= 0) & (result.s <= 1) & (result.t >= 0) & (result.t <= 1))
    np.testing.assert_allclose(result.points_a, a0 + result.s[:, None] * (a1 - a0), atol=1e-15)
    np.testing.assert_allclose(result.points_b, b0 + result.t[:, None] * (b1 - b0), atol=1e-15)
    np.testing.assert_allclose(
        result.distances, np.linalg.norm(result.points_b - result.points_a, axis=1), atol=1e-15
    )


def test_known_configurations():
    a0 = np.array([[0.0, 0, 0], [0.0, 0, 0], [0.0, 0, 0], [0.0, 0, 0]])
    a1 = np.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [0.0, 0, 0]])
    b0 = np.array([[0.5, -1, 1], [2.0, 1, 0], [3.0, 0, 0], [1.0, 1, 0]])
    b1 = np.array([[0.5, 1, 1], [3.0, 1, 0], [4.0, 0, 0], [1.0, -1, 0]])
    result = closest_segment_points(a0, a1, b0, b1)
    np.testing.assert_allclose(result.distances, [1.0, np.sqrt(2.0), 2.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(result.points_a[0], [0.5, 0, 0], atol=1e-15)
    np.testing.assert_allclose(result.points_b[0], [0.5, 0, 1], atol=1e-15)
    np.testing.assert_allclose(result.points_a[1], [1.0, 0, 0], atol=1e-15)  # parallel, beyond
    np.testing.assert_allclose(result.points_b[3], [1.0, 0, 0], atol=1e-15)  # a point


def test_unique_minimum_points_match_brute_force():
    # Skew segments (a unique closest pair): the parameters themselves agree.
    for _ in range(100):
        a0, a1, b0, b1 = RNG.normal(size=(4, 3))
        result = closest_segment_points(a0[None], a1[None], b0[None], b1[None])
        assert abs(result.s[0] - _brute_force(a0, a1, b0, b1, argmin=True)) <= 1e-6
        assert abs(result.t[0] - _brute_force(b0, b1, a0, a1, argmin=True)) <= 1e-6
