"""critical_points (eqs. 17-19) against brute force and an exact projection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oac_drake.core.critical_points import critical_points
from oac_drake.errors import InvalidInputError

SETTINGS = settings(
    derandomize=True,
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

SAMPLES = np.linspace(0.0, 1.0, 2001)
GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0

coordinate = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
point3 = st.tuples(coordinate, coordinate, coordinate)
unit_interval = st.floats(0.0, 1.0, allow_nan=False)
KINDS = ("free", "before_start", "beyond_end", "on_segment", "beside", "at_joint")


@st.composite
def chains_and_obstacles(draw):
    """Chain points (some consecutive ones repeated) and obstacles of every kind."""
    count = draw(st.integers(2, 6))
    chain = [np.array(draw(point3))]
    for _ in range(count - 1):
        if draw(st.integers(0, 4)) == 0:
            chain.append(chain[-1].copy())  # zero-length link
        else:
            chain.append(np.array(draw(point3)))
    X = np.array(chain)
    n = count - 1
    obstacles = []
    for _ in range(draw(st.integers(1, 5))):
        kind = draw(st.sampled_from(KINDS))
        i = draw(st.integers(0, n - 1))
        a, b = X[i], X[i + 1]
        seg = b - a
        s = draw(unit_interval)
        noise = np.array(draw(st.tuples(*[st.floats(-0.3, 0.3)] * 3)))
        if kind == "free":
            obstacles.append(np.array(draw(point3)))
        elif kind == "before_start":
            obstacles.append(a - (0.05 + 2.0 * s) * seg + 0.1 * noise)
        elif kind == "beyond_end":
            obstacles.append(b + (0.05 + 2.0 * s) * seg + 0.1 * noise)
        elif kind == "on_segment":
            obstacles.append(a + s * seg)
        elif kind == "beside":
            obstacles.append(a + s * seg + noise)
        else:
            obstacles.append(X[draw(st.integers(0, n))].copy())
    return X, np.array(obstacles)


def exact_projection(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Closest point to p on segment [a, b], independently of the package."""
    seg = b - a
    length2 = float(seg @ seg)
    if length2 == 0.0:
        return a.copy()
    t = min(max(float((p - a) @ seg) / length2, 0.0), 1.0)
    return a + t * seg


def golden_min_distance(a, b, p, iterations: int = 120) -> float:
    """min_t |a + t (b - a) - p| over [0, 1] by golden-section search (convex in t)."""
    seg = b - a

    def f(t):
        return float(np.linalg.norm(a + t * seg - p))

    lo, hi = 0.0, 1.0
    x1, x2 = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iterations):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - GOLDEN * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + GOLDEN * (hi - lo)
            f2 = f(x2)
    return min(f1, f2, f(0.0), f(1.0), f(0.5 * (lo + hi)))


@SETTINGS
@given(chains_and_obstacles())
def test_matches_brute_force_and_exact_projection(case):
    X, X_o = case
    n, k = X.shape[0] - 1, X_o.shape[0]
    result = critical_points(X, X_o)
    assert result.alpha.shape == (n, k)
    assert result.points.shape == (n, k, 3)
    assert result.distances.shape == (n, k)
    assert result.directions.shape == (n, 3)
    assert result.lengths.shape == (n,)
    for field in result:
        assert np.all(np.isfinite(field))

    for i in range(n):
        a, b = X[i], X[i + 1]
        seg = b - a
        length = float(np.linalg.norm(seg))
        np.testing.assert_allclose(result.lengths[i], length, rtol=0, atol=1e-15)
        samples = a[None, :] + SAMPLES[:, None] * seg[None, :]
        for j in range(k):
            p = X_o[j]
            alpha = result.alpha[i, j]
            point = result.points[i, j]
            distance = result.distances[i, j]
            # the point lies on the segment, at distance alpha from X_i
            assert 0.0 <= alpha <= result.lengths[i]
            np.testing.assert_allclose(point, a + alpha * result.directions[i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.linalg.norm(point - a), alpha, rtol=0, atol=1e-12)
            np.testing.assert_allclose(distance, np.linalg.norm(point - p), rtol=0, atol=1e-12)
            # no sampled point of the segment is closer
            sampled = np.linalg.norm(samples - p, axis=1)
            assert distance <= sampled.min() + 1e-12
            # agreement with the exact projection and a golden-section minimum
            np.testing.assert_allclose(point, exact_projection(a, b, p), rtol=0, atol=1e-9)
            golden = golden_min_distance(a, b, p)
            assert abs(distance - golden) <= 1e-9
            assert distance <= golden + 1e-12


@SETTINGS
@given(chains_and_obstacles())
def test_zero_length_links_give_alpha_zero(case):
    X, X_o = case
    result = critical_points(X, X_o)
    zero = np.all(X[1:] == X[:-1], axis=1)
    assert not np.isnan(result.directions).any()
    np.testing.assert_array_equal(result.lengths[zero], 0.0)
    np.testing.assert_array_equal(result.directions[zero], 0.0)
    np.testing.assert_array_equal(result.alpha[zero], 0.0)
    for i in np.flatnonzero(zero):
        np.testing.assert_array_equal(result.points[i], np.broadcast_to(X[i], (len(X_o), 3)))
        np.testing.assert_allclose(
            result.distances[i], np.linalg.norm(X_o - X[i], axis=1), rtol=0, atol=1e-15
        )
    long = ~zero & (result.lengths > 1e-6)
    np.testing.assert_allclose(
        np.linalg.norm(result.directions[long], axis=1), 1.0, rtol=0, atol=1e-12
    )


def test_clipping_beyond_either_end_and_on_segment():
    X = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]])
    X_o = np.array(
        [
            [-0.5, 0.3, 0.0],  # before link 0's start
            [1.7, -0.2, 0.1],  # beyond link 0's end
            [0.25, 0.0, 0.0],  # exactly on link 0
            [1.0, 1.5, 0.0],  # exactly on link 1
            [1.0, 3.0, 0.4],  # beyond link 1's end
        ]
    )
    result = critical_points(X, X_o)
    np.testing.assert_array_equal(result.lengths, [1.0, 2.0])
    np.testing.assert_array_equal(result.alpha[0], [0.0, 1.0, 0.25, 1.0, 1.0])
    np.testing.assert_array_equal(result.alpha[1], [0.3, 0.0, 0.0, 1.5, 2.0])
    np.testing.assert_allclose(result.points[0, 0], X[0])
    np.testing.assert_allclose(result.points[0, 1], X[1])
    np.testing.assert_allclose(result.points[1, 4], X[2])
    assert result.distances[0, 2] == 0.0
    assert result.distances[1, 3] == 0.0
    np.testing.assert_allclose(result.distances[0, 0], np.hypot(0.5, 0.3))
    np.testing.assert_allclose(result.distances[1, 4], np.hypot(1.0, 0.4))


def test_no_obstacles_gives_empty_columns():
    X = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    result = critical_points(X, np.zeros((0, 3)))
    assert result.alpha.shape == (2, 0)
    assert result.points.shape == (2, 0, 3)
    assert result.distances.shape == (2, 0)
    np.testing.assert_allclose(result.lengths, [1.0, 1.0])


def test_accepts_lists_and_does_not_modify_inputs():
    X = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    X_o = np.array([[0.0, 0.5, 2.0]])
    X_before, X_o_before = X.copy(), X_o.copy()
    from_arrays = critical_points(X, X_o)
    from_lists = critical_points(X.tolist(), [[0, 0.5, 2]])
    np.testing.assert_array_equal(X, X_before)
    np.testing.assert_array_equal(X_o, X_o_before)
    np.testing.assert_array_equal(from_arrays.points, from_lists.points)
    np.testing.assert_allclose(from_arrays.distances, [[np.hypot(0.5, 1.0)]])


GOOD_X = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
GOOD_XO = np.array([[0.2, 0.1, 0.5]])


def _with(array, index, value):
    array = array.copy()
    array[index] = value
    return array


@pytest.mark.parametrize(
    ("X", "X_o", "name"),
    [
        (np.zeros(3), GOOD_XO, "X (chain points)"),
        (np.zeros((4, 2)), GOOD_XO, "X (chain points)"),
        (np.zeros((4, 3, 1)), GOOD_XO, "X (chain points)"),
        (np.zeros((1, 3)), GOOD_XO, "X (chain points)"),
        (np.zeros((0, 3)), GOOD_XO, "X (chain points)"),
        (_with(GOOD_X, (1, 2), np.nan), GOOD_XO, "X (chain points)"),
        (_with(GOOD_X, (2, 0), np.inf), GOOD_XO, "X (chain points)"),
        (_with(GOOD_X, (0, 1), -np.inf), GOOD_XO, "X (chain points)"),
        ([[0, 0, "a"], [0, 0, 1]], GOOD_XO, "X (chain points)"),
        (GOOD_X, np.zeros(3), "X_o (obstacle centres)"),
        (GOOD_X, np.zeros((2, 4)), "X_o (obstacle centres)"),
        (GOOD_X, np.zeros((2, 3, 1)), "X_o (obstacle centres)"),
        (GOOD_X, _with(GOOD_XO, (0, 0), np.nan), "X_o (obstacle centres)"),
        (GOOD_X, _with(GOOD_XO, (0, 2), np.inf), "X_o (obstacle centres)"),
        (GOOD_X, [[0, "b", 0]], "X_o (obstacle centres)"),
    ],
)
def test_bad_input_raises_naming_the_argument(X, X_o, name):
    with pytest.raises(InvalidInputError) as info:
        critical_points(X, X_o)
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert name in message
    other = "X_o (obstacle centres)" if name.startswith("X (") else "X (chain points)"
    assert other not in message


def test_too_few_chain_points_message_says_two_rows():
    with pytest.raises(InvalidInputError, match=r"at least 2"):
        critical_points(np.zeros((1, 3)), GOOD_XO)
