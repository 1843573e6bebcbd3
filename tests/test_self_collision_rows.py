"""Self-collision rows: g by its definition, rows against finite differences, the active set."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.extra_rows import ROW_SELF, ChainState
from oac_drake.core.forward_kinematics import SerialChainKinematics
from oac_drake.core.obstacles import ObstacleSet, pair_keys
from oac_drake.core.rotations import rotation_matrix
from oac_drake.core.self_collision_rows import BASE_LINK, FIRST_SELF_ID, SelfCollisionRows
from oac_drake.errors import InvalidInputError

N = 7


def _chain(seed: int, prismatic_joints=()):
    """A 7-joint chain with tilted axes and offset frames (some joints prismatic)."""
    rng = np.random.default_rng(seed)
    fixed = np.tile(np.eye(4), (N, 1, 1))
    for i in range(N):
        fixed[i, :3, :3] = rotation_matrix(rng.normal(scale=0.6, size=3))
        fixed[i, :3, 3] = rng.uniform(-0.1, 0.1, 3) + [0.0, 0.0, 0.25]
    axes = rng.normal(size=(N, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    prismatic = np.zeros(N, dtype=bool)
    prismatic[list(prismatic_joints)] = True
    return SerialChainKinematics(fixed, axes, prismatic, [0.0, 0.0, 0.1]), prismatic


def _rows(seed: int, margin: float = 0.02, scale=None) -> SelfCollisionRows:
    """A base capsule and one per link; every pair of links two or more apart."""
    rng = np.random.default_rng(seed + 100)
    links = np.arange(BASE_LINK, N)
    ends = rng.uniform(-0.05, 0.05, size=(links.size, 2, 3))
    ends[:, 1, 2] += 0.25  # along the link, roughly
    radii = rng.uniform(0.02, 0.06, links.size)
    pairs = [(i, j) for i in range(links.size) for j in range(i + 2, links.size)]
    return SelfCollisionRows(N, links, ends, radii, pairs, margin, scale=scale)


def _state(kinematics, prismatic, theta, theta_dot):
    poses = kinematics.poses(theta)
    return ChainState(
        theta,
        theta_dot,
        poses,
        poses[:, :3, 3],
        poses[:-1, :3, 2],
        prismatic if prismatic.any() else None,
    )


def _pair_g(rows: SelfCollisionRows, state: ChainState) -> np.ndarray:
    """The g of every pair, from the candidate matrix."""
    return rows.values(state).min(axis=0)


@pytest.mark.parametrize("seed, prismatic_joints", [(0, ()), (1, ()), (2, (1, 3)), (3, (6,))])
def test_rows_match_finite_differences(seed, prismatic_joints):
    kinematics, prismatic = _chain(seed, prismatic_joints)
    rows = _rows(seed)
    rng = np.random.default_rng(seed)
    h = 1e-6
    for _ in range(5):
        theta = rng.uniform(-1.5, 1.5, N)
        theta_dot = rng.normal(size=N)
        state = _state(kinematics, prismatic, theta, theta_dot)
        columns = np.arange(rows.num_pairs)
        links = rows._link_b[columns]
        block = rows.rows(links, columns, state)
        np.testing.assert_allclose(block.g, _pair_g(rows, state), atol=1e-15)
        fd = np.empty((rows.num_pairs, N))
        for j in range(N):
            step = np.zeros(N)
            step[j] = h
            plus = _pair_g(rows, _state(kinematics, prismatic, theta + step, theta_dot))
            minus = _pair_g(rows, _state(kinematics, prismatic, theta - step, theta_dot))
            fd[:, j] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(block.jacobian, fd, atol=1e-6)
        np.testing.assert_allclose(block.error_rate, -(fd @ theta_dot), atol=1e-5)
        assert block.kind == ROW_SELF
        np.testing.assert_array_equal(block.ids, FIRST_SELF_ID - columns)


def test_g_is_the_capsule_clearance_less_the_margin():
    kinematics, prismatic = _chain(4)
    rows = _rows(4, margin=0.03)
    state = _state(kinematics, prismatic, np.full(N, 0.4), np.zeros(N))
    segments = rows.segments(state.poses)
    g = _pair_g(rows, state)
    radii = rows.radii
    for p, (a, b) in enumerate(rows.pairs):
        s = np.linspace(0, 1, 801)
        pa = segments[a, 0] + s[:, None] * (segments[a, 1] - segments[a, 0])
        pb = segments[b, 0] + s[:, None] * (segments[b, 1] - segments[b, 0])
        d = np.linalg.norm(pa[:, None] - pb[None], axis=2).min()
        assert g[p] == pytest.approx(d - radii[a] - radii[b] - 0.03, abs=2e-3)
        assert g[p] <= d - radii[a] - radii[b] - 0.03 + 1e-12  # never above the sampled distance


def test_base_capsule_is_fixed_and_rows_join_the_active_set():
    kinematics, prismatic = _chain(5)
    links = [BASE_LINK, 4]
    ends = np.array([[[0.0, 0, 0], [0, 0, 0.1]], [[0.0, 0, 0], [0, 0, 0.1]]])
    rows = SelfCollisionRows(N, links, ends, [0.05, 0.05], [(1, 0)], margin=0.0)
    theta = np.zeros(N)
    state = _state(kinematics, prismatic, theta, np.ones(N))
    block = rows.rows(np.array([4]), np.array([0]), state)
    # The base segment stays where it is given, in the world.
    np.testing.assert_array_equal(rows.segments(state.poses)[0], ends[0])
    # A huge margin makes the pair active: it comes out of the one selection with kind ROW_SELF.
    wide = SelfCollisionRows(N, links, ends, [0.05, 0.05], [(0, 1)], margin=5.0)
    evaluation = evaluate_constraints(
        state.points, state.axes, state.theta_dot, ObstacleSet.empty(), 4, "closest",
        None, 0.0, None, [wide], state,
    )  # fmt: skip
    active = evaluation.active
    assert active.kinds.tolist() == [ROW_SELF] and active.links.tolist() == [4]
    np.testing.assert_allclose(active.jacobian[0], block.jacobian[0], atol=1e-15)
    assert np.all(pair_keys(active.links, active.obstacle_ids) != 0)


@pytest.mark.parametrize(
    "links, ends, radii, pairs, margin",
    [
        ([0, 1], np.zeros((2, 2, 3)), [0.1], [(0, 1)], 0.0),
        ([0, 9], np.zeros((2, 2, 3)), [0.1, 0.1], [(0, 1)], 0.0),
        ([2, 2], np.zeros((2, 2, 3)), [0.1, 0.1], [(0, 1)], 0.0),
        ([0, 3], np.zeros((2, 2, 3)), [0.1, -0.1], [(0, 1)], 0.0),
        ([0, 3], np.zeros((2, 2, 3)), [0.1, 0.1], [(0, 2)], 0.0),
        ([0, 3], np.zeros((2, 2, 3)), [0.1, 0.1], [(0, 1)], -0.01),
    ],
)
def test_bad_settings_are_refused(links, ends, radii, pairs, margin):
    with pytest.raises(InvalidInputError):
        SelfCollisionRows(N, links, ends, radii, pairs, margin)


def test_scaled_rows_are_the_rows_times_their_scale_and_match_finite_differences():
    kinematics, prismatic = _chain(6)
    plain = _rows(6)
    scale = np.random.default_rng(6).uniform(0.3, 1.0, plain.num_pairs)
    scaled = _rows(6, scale=scale)
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(3):
        theta, theta_dot = rng.uniform(-1.5, 1.5, N), rng.normal(size=N)
        state = _state(kinematics, prismatic, theta, theta_dot)
        columns = np.arange(plain.num_pairs)
        links = plain._link_b[columns]
        one, other = plain.rows(links, columns, state), scaled.rows(links, columns, state)
        np.testing.assert_allclose(other.g, scale * one.g, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(other.jacobian, scale[:, None] * one.jacobian, atol=1e-14)
        np.testing.assert_allclose(other.error_rate, scale * one.error_rate, atol=1e-14)
        np.testing.assert_allclose(_pair_g(scaled, state), other.g, atol=1e-15)
        fd = np.empty((plain.num_pairs, N))
        for j in range(N):
            step = np.zeros(N)
            step[j] = h
            plus = _pair_g(scaled, _state(kinematics, prismatic, theta + step, theta_dot))
            minus = _pair_g(scaled, _state(kinematics, prismatic, theta - step, theta_dot))
            fd[:, j] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(other.jacobian, fd, atol=1e-6)


@pytest.mark.parametrize("scale", [0.0, -0.5, 1.5, np.nan, [0.5, 0.5]])
def test_scales_outside_zero_to_one_are_refused(scale):
    with pytest.raises(InvalidInputError, match="scales"):
        _rows(0, scale=scale)


@pytest.mark.parametrize("prune_distance", [None, 0.05])
def test_compiled_values_and_rows_match_the_numpy_reference(prune_distance):
    from oac_drake.core.self_collision_rows import _SelfPairKernels

    kinematics, prismatic = _chain(8, (2,))
    plain = _rows(8)
    scale = np.random.default_rng(8).uniform(0.3, 1.0, plain.num_pairs)
    rows = SelfCollisionRows(
        N, np.arange(BASE_LINK, N), plain._ends[:, :3, :].transpose(0, 2, 1), plain.radii,
        plain.pairs, 0.02, prune_distance, scale,
    )  # fmt: skip
    compiled, reference = _SelfPairKernels(rows), None
    rng = np.random.default_rng(9)
    pruned = 0
    for _ in range(20):
        state = _state(kinematics, prismatic, rng.uniform(-2, 2, N), rng.normal(size=N))
        rows._kernels = reference
        expected = rows.values(state)
        columns = np.arange(rows.num_pairs)
        expected_rows = rows.rows(rows._link_b[columns], columns, state)
        rows._kernels = compiled
        got = rows.values(state)
        got_rows = rows.rows(rows._link_b[columns], columns, state)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(expected))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        for name in ("g", "error_rate", "jacobian", "points", "normals"):
            np.testing.assert_allclose(
                getattr(got_rows, name), getattr(expected_rows, name), rtol=0, atol=1e-12
            )
        pruned += int(np.isinf(expected.min(axis=0)).sum())
    assert (pruned > 0) == (prune_distance is not None)


@pytest.mark.parametrize(
    "b_direction", [(0.0, 1.0, 0.0), (1.0, 0.0, 0.0)], ids=["crossing", "collinear"]
)
def test_compiled_rows_of_touching_segments_take_a_normal_to_both(b_direction):
    # Where the segments meet (d = 0) there is no gap to normalise: the row
    # takes a unit normal to both segments (to the first, if they are parallel).
    from oac_drake.core.compiled.self_pair_kernels import self_pair_rows
    from oac_drake.core.constraint_rows import MIN_DIRECTION_NORM

    a = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 0.0], b_direction])
    b[0] -= 0.5 * np.asarray(b_direction)
    segments = np.stack([a, b])
    n = 3
    origins = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -0.5], [0.0, 0.0, -0.2]])
    axes = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    g, rate, jacobian = np.empty(1), np.empty(1), np.empty((1, n))
    points, normals = np.empty((1, 3)), np.empty((1, 3))
    self_pair_rows(
        segments, np.array([[0, 1]]), np.array([0]), np.array([0]), np.array([2]),
        np.array([0.1]), np.array([1.0]), origins, axes, np.zeros(n, dtype=bool),
        np.ones(n), MIN_DIRECTION_NORM, g, rate, jacobian, points, normals,
    )  # fmt: skip
    u = normals[0]
    assert np.linalg.norm(u) == pytest.approx(1.0)
    assert abs(u @ (a[1] - a[0])) < 1e-12
    assert abs(u @ (b[1] - b[0])) < 1e-12
    assert g[0] == pytest.approx(-0.1)
    assert np.isfinite(jacobian).all() and rate[0] == pytest.approx(-jacobian[0].sum())
