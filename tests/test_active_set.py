"""select_active (eqs. 16, 20): ordering, cap, overload flags, shared joints."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oac_drake.core.active_set import (
    FAR_END_TOLERANCE,
    OVERLOAD_POLICIES,
    check_policy,
    select_active,
)
from oac_drake.errors import InvalidInputError

SETTINGS = settings(
    derandomize=True,
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@st.composite
def active_set_cases(draw):
    """Distinct g values, link lengths and alphas at the start, inside or at the far end."""
    n = draw(st.integers(1, 7))
    k = draw(st.integers(0, 5))
    values = draw(
        st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=n * k, max_size=n * k, unique=True)
    )
    g = np.array(values, dtype=float).reshape(n, k)
    lengths = np.array(draw(st.lists(st.floats(0.05, 0.5), min_size=n, max_size=n)))
    where = np.array(
        draw(st.lists(st.sampled_from(["start", "inside", "end"]), min_size=n * k, max_size=n * k))
    ).reshape(n, k)
    alpha = np.where(
        where == "start", 0.0, np.where(where == "end", lengths[:, None], 0.5 * lengths[:, None])
    )
    max_rows = draw(st.integers(0, 8))
    policy = draw(st.sampled_from(OVERLOAD_POLICIES))
    influence = draw(st.sampled_from([0.0, 0.0, 0.1, 0.35, -0.2]))
    return g, alpha, lengths, max_rows, policy, influence


def reference(g, alpha, lengths, max_rows, influence):
    """Eligible pairs as (g, link, obstacle), sorted by g."""
    n, k = g.shape
    eligible = [
        (g[i, j], i, j)
        for i in range(n)
        for j in range(k)
        if g[i, j] < influence and (i == n - 1 or alpha[i, j] < lengths[i] - FAR_END_TOLERANCE)
    ]
    eligible.sort()
    return eligible, eligible[:max_rows]


@SETTINGS
@given(active_set_cases())
def test_matches_reference_selection(case):
    g, alpha, lengths, max_rows, policy, influence = case
    result = select_active(g, alpha, lengths, max_rows, policy, influence)
    eligible, kept = reference(g, alpha, lengths, max_rows, influence)
    assert result.count == len(eligible)
    assert result.overloaded == (len(eligible) > max_rows)
    # Only pairs inside their SOI abort the task; with an influence distance
    # <= 0 every eligible pair is inside.
    inside = len(eligible) if influence <= 0.0 else sum(value < 0.0 for value, _, _ in eligible)
    assert result.violated == inside
    assert result.aborted == (inside > max_rows and policy == "abort")
    assert len(result.links) == len(result.obstacles) == min(len(eligible), max_rows)
    assert [int(i) for i in result.links] == [i for _, i, _ in kept]
    assert [int(j) for j in result.obstacles] == [j for _, _, j in kept]
    kept_g = g[result.links, result.obstacles]
    assert np.all(np.diff(kept_g) >= 0.0)
    assert np.all(kept_g < influence)


def test_closest_first_and_cap_keeps_most_violated():
    g = np.array([[-0.05, 0.3, -0.4], [-0.2, -0.01, 0.2], [-0.3, 0.1, -0.15]])
    alpha = np.full((3, 3), 0.1)
    lengths = np.full(3, 0.5)
    full = select_active(g, alpha, lengths, max_rows=10, policy="abort")
    assert list(zip(full.links.tolist(), full.obstacles.tolist())) == [
        (0, 2),
        (2, 0),
        (1, 0),
        (2, 2),
        (0, 0),
        (1, 1),
    ]
    assert (full.count, full.overloaded, full.aborted) == (6, False, False)
    for policy in OVERLOAD_POLICIES:
        capped = select_active(g, alpha, lengths, max_rows=4, policy=policy)
        assert list(zip(capped.links.tolist(), capped.obstacles.tolist())) == [
            (0, 2),
            (2, 0),
            (1, 0),
            (2, 2),
        ]
        assert capped.count == 6
        assert capped.overloaded
        assert capped.aborted == (policy == "abort")


def test_exactly_r_active_is_not_an_overload():
    g = np.array([[-0.1, -0.2], [0.5, -0.3]])
    result = select_active(g, np.zeros((2, 2)), np.ones(2), max_rows=3, policy="abort")
    assert result.count == 3
    assert not result.overloaded and not result.aborted


def test_zero_rows_available():
    g = np.array([[-0.1], [-0.2]])
    result = select_active(g, np.zeros((2, 1)), np.ones(2), max_rows=0, policy="abort")
    assert result.links.size == 0 and result.obstacles.size == 0
    assert result.count == 2 and result.overloaded and result.aborted


def test_boundary_of_the_soi_is_not_active():
    # eq. 20: active when d_c < r_o, so g == 0 is not active
    g = np.array([[0.0, -1e-12, 1e-12]])
    result = select_active(g, np.zeros((1, 3)), np.ones(1), max_rows=5)
    assert result.obstacles.tolist() == [1]
    assert result.count == 1


def test_pair_at_far_end_of_non_last_link_is_not_counted():
    lengths = np.array([0.4, 0.3, 0.2])
    # obstacle 0 is clipped to the joint shared by links 0 and 1; link 1 is closer
    g = np.array([[-0.1, -0.05], [-0.12, 0.3], [0.4, -0.2]])
    alpha = np.array([[0.4, 0.1], [0.0, 0.1], [0.0, 0.2]])
    result = select_active(g, alpha, lengths, max_rows=5, policy="closest")
    pairs = list(zip(result.links.tolist(), result.obstacles.tolist()))
    assert pairs == [(2, 1), (1, 0), (0, 1)]
    assert result.count == 3
    # the last link has no successor: its far-end pair counts
    assert (2, 1) in pairs and alpha[2, 1] == lengths[2]


def test_far_end_rule_applies_to_zero_length_links():
    lengths = np.array([0.0, 0.3])
    g = np.array([[-0.1], [-0.1]])
    alpha = np.array([[0.0], [0.0]])
    result = select_active(g, alpha, lengths, max_rows=4)
    assert result.links.tolist() == [1]
    assert result.count == 1


def test_single_link_far_end_counts():
    result = select_active(np.array([[-0.1]]), np.array([[0.5]]), np.array([0.5]), 1)
    assert result.links.tolist() == [0] and result.count == 1


@pytest.mark.parametrize("influence", [0.05, 0.2])
def test_positive_influence_distance_selects_pairs_near_the_soi(influence):
    g = np.array([[-0.1, 0.04, 0.1], [0.15, 0.3, -0.02]])
    alpha = np.full((2, 3), 0.1)
    lengths = np.ones(2)
    result = select_active(g, alpha, lengths, 10, "closest", influence_distance=influence)
    kept = g[result.links, result.obstacles]
    assert np.all(np.diff(kept) >= 0)
    np.testing.assert_array_equal(np.sort(kept), np.sort(g[g < influence]))
    assert result.count == int((g < influence).sum())
    strict = select_active(g, alpha, lengths, 10, "closest")
    assert strict.count == int((g < 0).sum()) < result.count


def test_no_obstacles():
    result = select_active(np.zeros((7, 0)), np.zeros((7, 0)), np.ones(7), 4)
    assert result.links.size == 0 and result.count == 0
    assert not result.overloaded and not result.aborted


def test_check_policy():
    for policy in OVERLOAD_POLICIES:
        assert check_policy(policy) == policy
    assert set(OVERLOAD_POLICIES) == {"abort", "closest"}
    with pytest.raises(InvalidInputError) as info:
        check_policy("bogus")
    message = str(info.value)
    assert "bogus" in message
    assert "abort" in message and "closest" in message
    assert isinstance(info.value, ValueError)


def test_a_misspelt_policy_is_refused_not_taken_for_closest():
    g = np.array([[-0.1, -0.2]])
    with pytest.raises(InvalidInputError, match="'Abort'"):
        select_active(g, np.zeros((1, 2)), np.ones(1), 1, "Abort")


def test_pairs_only_near_their_soi_do_not_abort():
    # Five pairs within 1 cm of their SOIs, two of them inside: with r = 4 the
    # set is overloaded (more pairs than rows) but not aborted.
    g = np.array([[0.004], [-0.002], [0.008], [-0.001], [0.006]])
    alpha = np.zeros((5, 1))
    lengths = np.ones(5)
    near = select_active(g, alpha, lengths, 4, "abort", influence_distance=0.01)
    assert (near.count, near.violated, near.overloaded, near.aborted) == (5, 2, True, False)
    # Five inside: aborted, as the patent's rule asks.
    inside = select_active(g - 0.01, alpha, lengths, 4, "abort", influence_distance=0.01)
    assert (inside.violated, inside.aborted) == (5, True)
    # With no influence distance every selected pair is inside.
    plain = select_active(g - 0.01, alpha, lengths, 4, "abort")
    assert plain.violated == plain.count == 5 and plain.aborted
