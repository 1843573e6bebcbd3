"""Joint-limit rows: values, rows against finite differences, one active set with obstacles."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.extra_rows import ROW_JOINT_LIMIT, ROW_OBSTACLE, ChainState
from oac_drake.core.joint_limit_rows import (
    LOWER_LIMIT_ID,
    UPPER_LIMIT_ID,
    JointLimitRows,
    default_joint_limit_margins,
)
from oac_drake.core.obstacles import ObstacleSet, pair_keys
from oac_drake.errors import InvalidInputError

LOWER = np.array([-2.96, -2.09, -2.96, -2.09, -2.96, -2.09, -3.05])
UPPER = -LOWER
RNG = np.random.default_rng(20)


def _state(theta, theta_dot=None, points=None, axes=None) -> ChainState:
    """A ChainState with what the joint-limit rows read (poses are not)."""
    n = theta.size
    theta_dot = np.zeros(n) if theta_dot is None else theta_dot
    points = np.zeros((n + 1, 3)) if points is None else points
    axes = np.zeros((n, 3)) if axes is None else axes
    return ChainState(theta, theta_dot, np.zeros((n + 1, 4, 4)), points, axes)


def _g_of(limits: JointLimitRows, theta: np.ndarray) -> np.ndarray:
    """The g of the definition: distances to the limits less the margins."""
    lower = theta - limits.lower - limits.margin
    upper = limits.upper - theta - limits.margin
    return np.stack([lower, upper], 1) * limits.scale[:, None]


def test_default_margins_follow_the_range_not_the_joint_count():
    margins = default_joint_limit_margins(LOWER, UPPER)
    np.testing.assert_allclose(margins, 0.03 * (UPPER - LOWER))
    # The same joint in a longer chain keeps its margin.
    longer = default_joint_limit_margins(np.tile(LOWER, 2), np.tile(UPPER, 2))
    np.testing.assert_allclose(longer, np.tile(margins, 2))
    bounded = default_joint_limit_margins(np.array([-0.1, -np.inf, -50.0]), [0.1, np.inf, 50.0])
    np.testing.assert_allclose(bounded, [0.01, 0.2, 0.2])
    # A joint of 0.02 rad: a quarter of it each side, its middle half free.
    short = default_joint_limit_margins(np.array([0.0]), np.array([0.02]))
    np.testing.assert_allclose(short, [0.005])


@pytest.mark.parametrize("scale", [None, np.linspace(0.02, 0.9, 7)])
def test_values_and_rows_match_the_definition_and_finite_differences(scale):
    limits = JointLimitRows(LOWER, UPPER, 0.1, scale)
    h = 1e-6
    for _ in range(20):
        theta = RNG.uniform(LOWER, UPPER)
        theta_dot = RNG.normal(size=7)
        np.testing.assert_allclose(limits.values(_state(theta)), _g_of(limits, theta), atol=1e-15)
        joints = np.repeat(np.arange(7), 2)
        sides = np.tile([0, 1], 7)
        rows = limits.rows(joints, sides, _state(theta, theta_dot))
        np.testing.assert_allclose(rows.g, _g_of(limits, theta)[joints, sides], atol=1e-15)
        fd = np.empty((14, 7))
        for j in range(7):
            step = np.zeros(7)
            step[j] = h
            plus = _g_of(limits, theta + step)[joints, sides]
            minus = _g_of(limits, theta - step)[joints, sides]
            fd[:, j] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(rows.jacobian, fd, atol=1e-6)
        # dE/dt = -dg/dt along the motion.
        np.testing.assert_allclose(rows.error_rate, -(fd @ theta_dot), atol=1e-6)
        assert set(rows.ids[sides == 0]) == {LOWER_LIMIT_ID}
        assert set(rows.ids[sides == 1]) == {UPPER_LIMIT_ID}


def test_infinite_limits_never_activate():
    limits = JointLimitRows([-np.inf, -1.0], [np.inf, 1.0], 0.1)
    g = limits.values(_state(np.array([1e6, 0.0])))
    assert np.isinf(g[0]).all() and np.all(g[0] > 0)
    np.testing.assert_allclose(g[1], [0.9, 0.9])


@pytest.mark.parametrize(
    "lower, upper, margin",
    [
        ([0.0, 0.0], [1.0], None),
        ([1.0], [0.0], None),
        ([np.nan], [1.0], None),
        ([-1.0], [1.0], -0.1),
        ([-1.0], [1.0], np.inf),
        ([-1.0], [1.0], 1.5),
    ],
)
def test_bad_settings_are_refused(lower, upper, margin):
    with pytest.raises(InvalidInputError):
        JointLimitRows(lower, upper, margin)
    with pytest.raises(InvalidInputError):
        JointLimitRows([-1.0], [1.0], 0.1, scale=0.0)


def _straight_chain(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A vertical chain of n 0.3 m links with alternating z/y axes."""
    points = np.zeros((n + 1, 3))
    points[:, 2] = 0.3 * np.arange(n + 1)
    axes = np.tile([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]], (n // 2 + 1, 1))[:n]
    return points, axes


def test_limit_rows_join_the_obstacle_pairs_in_one_active_set():
    points, axes = _straight_chain(7)
    obstacles = ObstacleSet(centers=[[0.2, 0.0, 0.9]], soi_radii=[0.25])  # g = -0.05 on links 2-3
    limits = JointLimitRows(LOWER, UPPER, 0.1)
    theta = np.zeros(7)
    theta[1] = UPPER[1] - 0.08  # g = -0.02: inside the margin
    theta[4] = LOWER[4] + 0.1 + 0.005  # g = 0.005: within a 0.01 influence distance
    theta_dot = RNG.normal(size=7)
    without = evaluate_constraints(points, axes, theta_dot, obstacles, 4, "closest", None, 0.01)
    both = evaluate_constraints(
        points,
        axes,
        theta_dot,
        obstacles,
        4,
        "closest",
        None,
        0.01,
        None,
        [limits],
        _state(theta, theta_dot, points, axes),
    )
    active = both.active
    # Closest first over both kinds; the obstacle rows are unchanged.
    assert np.all(np.diff(active.g) >= 0)
    assert active.count == without.active.count + 2
    obstacle = active.kinds == ROW_OBSTACLE
    np.testing.assert_array_equal(active.g[obstacle], without.active.g)
    np.testing.assert_array_equal(active.jacobian[obstacle], without.active.jacobian)
    limit = active.kinds == ROW_JOINT_LIMIT
    assert sorted(zip(active.links[limit], active.obstacle_ids[limit])) == [
        (1, UPPER_LIMIT_ID),
        (4, LOWER_LIMIT_ID),
    ]
    np.testing.assert_allclose(sorted(active.g[limit]), [-0.02, 0.005], atol=1e-12)
    # Keys stay unique and never 0 (0 marks a free slot in the controllers).
    keys = pair_keys(active.links, active.obstacle_ids)
    assert len(set(keys.tolist())) == keys.size and np.all(keys != 0)
    # The cap r and the overload flags count both kinds.
    capped = evaluate_constraints(
        points,
        axes,
        theta_dot,
        obstacles,
        1,
        "closest",
        None,
        0.01,
        None,
        [limits],
        _state(theta, theta_dot, points, axes),
    )
    assert capped.active.g.shape == (1,) and capped.active.overloaded
    assert capped.active.count == active.count
    aborted = evaluate_constraints(
        points,
        axes,
        theta_dot,
        obstacles,
        1,
        "abort",
        None,
        0.01,
        None,
        [limits],
        _state(theta, theta_dot, points, axes),
    )
    assert aborted.active.aborted  # two rows inside (obstacle and joint 1): more than r = 1
    # The obstacles' g matrix is the obstacles' only.
    assert both.g.shape == without.g.shape


def test_limit_rows_alone_without_obstacles():
    points, axes = _straight_chain(7)
    limits = JointLimitRows(LOWER, UPPER, 0.1)
    theta = np.zeros(7)
    theta[6] = UPPER[6] - 0.05
    theta_dot = np.zeros(7)
    theta_dot[6] = 0.3
    evaluation = evaluate_constraints(
        points,
        axes,
        theta_dot,
        ObstacleSet.empty(),
        4,
        "abort",
        None,
        0.0,
        None,
        [limits],
        _state(theta, theta_dot, points, axes),
    )
    active = evaluation.active
    assert active.count == 1 and active.links.tolist() == [6]
    np.testing.assert_allclose(active.error, [0.05], atol=1e-12)
    np.testing.assert_allclose(active.error_rate, [0.3], atol=1e-12)  # approaching: E grows
    np.testing.assert_array_equal(active.jacobian[0], -np.eye(7)[6])
    np.testing.assert_array_equal(active.points[0], points[6])
    assert active.kinds.tolist() == [ROW_JOINT_LIMIT]


@pytest.mark.parametrize("sources", [1, 2])
def test_merged_extra_rows_are_their_sources_rows_in_selection_order(sources):
    # Without obstacle rows, from one source (its block as it is) or from two
    # (written row by row at their places): each merged row is its source's.
    from oac_drake.core.active_set import ActiveSet
    from oac_drake.core.evaluation import ActiveConstraints
    from oac_drake.core.extra_rows import merge_extra_rows

    theta, theta_dot = RNG.uniform(-1.0, 1.0, 7), RNG.normal(size=7)
    state = _state(theta, theta_dot, RNG.normal(size=(8, 3)))
    first = JointLimitRows(LOWER, UPPER, 0.1)
    second = JointLimitRows(LOWER + 0.5, UPPER - 0.5, 0.2)
    pool = [first, second][:sources]
    widths = [2] * sources
    # Selection order: link, then column over the sources' stacked columns.
    links = np.array([5, 1, 3, 1])
    columns = np.array([1, 0, 3, 2]) % (2 * sources)
    selected = ActiveSet(links, 1 + columns, 4, False, False)
    merged = merge_extra_rows(ActiveConstraints.none(7), selected, 1, pool, widths, state)
    for i, (link, column) in enumerate(zip(links, columns)):
        source = pool[column // 2]
        row = source.rows(np.array([link]), np.array([column % 2]), state)
        assert merged.g[i] == row.g[0] and merged.error[i] == -row.g[0]
        assert merged.error_rate[i] == row.error_rate[0]
        np.testing.assert_array_equal(merged.jacobian[i], row.jacobian[0])
        np.testing.assert_array_equal(merged.points[i], row.points[0])
        assert merged.links[i] == link and merged.obstacle_ids[i] == row.ids[0]
    assert merged.kinds.tolist() == [ROW_JOINT_LIMIT] * 4
    assert merged.jacobian.flags.c_contiguous and merged.obstacle_ids.dtype == np.int64


def _approach(limits: JointLimitRows, speed: float, step: float = 1e-3):
    """Joint 1 turning at ``speed`` toward its upper limit: times and its upper row's g."""
    start = -1.9  # half a second from the limit at 8 rad/s
    theta = np.zeros(7)
    times = np.arange(0.0, (UPPER[1] - start) / speed, step)
    g = np.empty(times.size)
    for i, t in enumerate(times):
        theta[1] = start + speed * t
        theta_dot = np.zeros(7)
        theta_dot[1] = speed
        g[i] = limits.values(_state(theta, theta_dot))[1, 1]
    return times, g


def _ramp_time(times: np.ndarray, g: np.ndarray, zone: float) -> float:
    """How long g takes from the zone's outer edge to 0 (weight 0 to 1)."""
    return times[np.argmax(g <= 0.0)] - times[np.argmax(g < zone)]


@pytest.mark.parametrize("speed", [2.0, 4.0, 8.0])
def test_braking_weighs_a_fast_joint_in_over_time_not_distance(speed):
    zone, start, full, scale = 0.03, 0.3, 0.1, 0.6
    braked = JointLimitRows(LOWER, UPPER, 0.1, scale, braking=(zone, start, full))
    plain = JointLimitRows(LOWER, UPPER, 0.1, scale)
    times, g = _approach(braked, speed)
    _, g_plain = _approach(plain, speed)
    # By distance the zone passes in zone / (scale speed): 6 to 25 ms here.
    assert _ramp_time(times, g_plain, zone) == pytest.approx(zone / (scale * speed), abs=2e-3)
    # By time: start - full, whatever the speed, to a step.
    assert _ramp_time(times, g, zone) == pytest.approx(start - full, abs=2e-3)
    # It begins `start` before the joint would reach the limit itself.
    reach = (UPPER[1] + 1.9) / speed
    assert times[np.argmax(g < zone)] == pytest.approx(reach - start, abs=2e-3)
    # The time brings the row in; its error stays the position one.
    assert np.all(g <= g_plain + 1e-15)
    assert np.all(g >= np.minimum(g_plain, 0.0) - 1e-15)


def test_braking_leaves_a_still_or_receding_joint_to_its_distance():
    limits = JointLimitRows(LOWER, UPPER, 0.1, 0.5, braking=(0.03, 0.3, 0.1))
    plain = JointLimitRows(LOWER, UPPER, 0.1, 0.5)
    for _ in range(20):
        theta = RNG.uniform(LOWER, UPPER)
        theta_dot = RNG.normal(size=7)
        g, g_plain = limits.values(_state(theta, theta_dot)), plain.values(_state(theta))
        receding = np.stack([theta_dot >= 0.0, theta_dot <= 0.0], axis=1)  # lower, upper
        np.testing.assert_array_equal(g[receding], g_plain[receding])
        np.testing.assert_array_equal(limits.values(_state(theta)), g_plain)


def test_braked_values_are_continuous_in_the_rate_and_match_the_rows():
    limits = JointLimitRows(LOWER, UPPER, 0.1, np.linspace(0.05, 0.7, 7), (0.03, 0.3, 0.1))
    joints, sides = np.repeat(np.arange(7), 2), np.tile([0, 1], 7)
    h = 1e-7
    for _ in range(50):
        theta = RNG.uniform(LOWER, UPPER)
        theta_dot = RNG.normal(scale=3.0, size=7)
        g = limits.values(_state(theta, theta_dot))
        # Lipschitz in the rate away from u = 0: zone l / ((start - full) u^2) at most.
        nudged = limits.values(_state(theta, theta_dot + h))
        assert np.all(np.abs(nudged - g) <= 1e3 * h)
        rows = limits.rows(joints, sides, _state(theta, theta_dot))
        np.testing.assert_allclose(rows.g, g[joints, sides], rtol=0, atol=1e-15)
        # Jacobian and rate are the position constraint's.
        slope = np.where(sides == 0, 1.0, -1.0) * limits.scale[joints]
        np.testing.assert_array_equal(rows.jacobian[np.arange(14), joints], slope)
        np.testing.assert_allclose(rows.error_rate, -slope * theta_dot[joints], atol=1e-15)


def test_braking_a_joint_without_limits_stays_finite_and_silent():
    import warnings

    limits = JointLimitRows([-np.inf, -1.0], [np.inf, 1.0], 0.1, braking=(0.03, 0.3, 0.1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for rate in (0.0, 2.0, -2.0):
            g = limits.values(_state(np.zeros(2), np.full(2, rate)))
            assert np.all(g[0] == np.inf) and np.all(np.isfinite(g[1]))


@pytest.mark.parametrize(
    "braking", [(0.03, 0.1, 0.3), (0.0, 0.3, 0.1), (0.03, 0.3, 0.0), (0.03, 0.3), "fast", None]
)
def test_bad_braking_settings_are_refused(braking):
    if braking is None:
        assert JointLimitRows(LOWER, UPPER, 0.1).braking is None
        return
    with pytest.raises(InvalidInputError, match="braking"):
        JointLimitRows(LOWER, UPPER, 0.1, braking=braking)


def test_the_braked_values_kernel_matches_the_numpy_path():
    import copy

    from oac_drake.core.compiled.switch import use_numba

    lower = np.array([-2.0, -np.inf, -1.0, -0.5, -3.0])
    upper = np.array([2.0, np.inf, 1.5, 0.5, 3.0])
    compiled = JointLimitRows(lower, upper, 0.1, np.linspace(0.05, 0.7, 5), (0.03, 0.2, 0.05))
    assert (compiled._kernel_braking is not None) == use_numba()
    reference = copy.copy(compiled)
    reference._kernel_braking = None  # the numpy path
    joints, sides = np.repeat(np.arange(5), 2), np.tile([0, 1], 5)
    for _ in range(300):
        theta = RNG.uniform(lower.clip(-3, 3), upper.clip(-3, 3))
        theta_dot = RNG.normal(scale=RNG.choice([0.01, 1.0, 10.0]), size=5)
        theta_dot[RNG.random(5) < 0.2] = 0.0
        state = _state(theta, theta_dot, points=np.zeros((6, 3)))
        np.testing.assert_allclose(
            compiled.values(state), reference.values(state), rtol=1e-12, atol=1e-12
        )
        got, expected = compiled.rows(joints, sides, state), reference.rows(joints, sides, state)
        np.testing.assert_allclose(got.g, expected.g, rtol=1e-12, atol=1e-12)
