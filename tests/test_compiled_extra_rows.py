"""Extra rows merged into the compiled obstacle selection, against the numpy reference (1e-12)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_compiled_constraints import TOLERANCE, _random_chain, _random_obstacles

from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.evaluation import CompiledEvaluator
from oac_drake.core.compiled.segment_evaluation import CompiledSegmentEvaluator
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.extra_rows import ROW_JOINT_LIMIT, ChainState
from oac_drake.core.extra_selection import with_extra_candidates
from oac_drake.core.joint_limit_rows import JointLimitRows
from oac_drake.core.link_segments import LinkSegments, world_segments
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.self_collision_rows import SelfCollisionRows


def _assert_same_rows(reference, merged) -> None:
    # Each path's rows carry their own evaluation object.
    for field in (f for f in reference._fields if f != "evaluation"):
        expected, got = getattr(reference, field), getattr(merged, field)
        if isinstance(expected, np.ndarray):
            assert got is not None and got.shape == expected.shape, field
            np.testing.assert_allclose(got, expected, rtol=0, atol=TOLERANCE, err_msg=field)
        else:
            assert got == expected, field


def _capsules(rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    """One capsule per link: (n, 2, 3) ends in the link frames and (n,) radii."""
    ends = np.zeros((n, 2, 3))
    ends[:, 1] = rng.normal(scale=0.15, size=(n, 3))
    return ends, rng.uniform(0.02, 0.06, size=n)


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([3, 6, 7, 8]),
    k=st.integers(0, 40),
    max_rows=st.integers(0, 6),
    policy=st.sampled_from(["abort", "closest"]),
    influence=st.sampled_from([0.0, 0.05, -0.02]),
    prune=st.sampled_from([None, 0.1]),
    grouped=st.booleans(),
    volumes=st.booleans(),
    with_self=st.booleans(),
)
def test_merged_rows_match_the_numpy_selection(
    seed, n, k, max_rows, policy, influence, prune, grouped, volumes, with_self
):
    rng = np.random.default_rng(seed)
    chain = _random_chain(rng, n)
    q, v = rng.uniform(-np.pi, np.pi, size=n), rng.normal(size=n)
    # Limits close to q on some joints, so that some limit rows are active.
    limits = JointLimitRows(
        q - rng.uniform(0.0, 0.15, size=n), q + rng.uniform(0.1, 0.3, size=n), 0.05
    )
    sources: list = [limits]
    ends, radii = _capsules(rng, n)
    if with_self:
        pairs = np.array([(a, b) for a in range(n) for b in range(a + 2, n)]).reshape(-1, 2)
        sources.append(SelfCollisionRows(n, np.arange(n), ends, radii, pairs, margin=0.2))
    prismatic = np.asarray(rng.random(n) < 0.3) if seed % 2 else None
    poses = CompiledChain(chain).poses(q)
    points, axes = poses[:, :3, 3], poses[:-1, :3, 2]
    state = ChainState(q, v, poses, points, axes, prismatic)
    obstacles = _random_obstacles(rng, k, moving=bool(seed % 3), grouped=grouped)
    margin = None if prune is None else max(influence, 0.0) + prune
    segments = None
    if volumes:
        segments = LinkSegments(np.arange(n), ends[:, 0], ends[:, 1], radii, ends[:, 0], ends[:, 1])
    reference = evaluate_constraints(
        points, axes, v, obstacles, max_rows, policy, prismatic, influence, margin,
        extra_rows=sources, chain_state=state,
        segments=None if segments is None else world_segments(segments, poses),
    )  # fmt: skip
    if segments is None:
        evaluator = CompiledEvaluator(n, max_rows, policy, prismatic, influence, margin)
        pairs_only = evaluator.evaluate(points, axes, v, obstacles)
    else:
        on_volumes = CompiledSegmentEvaluator(
            segments, n, max_rows, policy, prismatic, influence, margin
        )
        pairs_only = on_volumes.evaluate(poses, v, obstacles)
    abort, on_links = policy == "abort", segments is not None
    merged = with_extra_candidates(
        pairs_only.active, sources, state, max_rows, abort, influence, on_links
    )
    _assert_same_rows(reference.active, merged)


def test_a_limit_row_and_a_pair_at_one_g_keep_the_numpy_order():
    # Ties are broken by the candidate matrix's order: on the chain, a link's
    # obstacle pairs before its extra rows, links in order.
    rng = np.random.default_rng(0)
    n = 6
    chain = _random_chain(rng, n)
    q, v = np.zeros(n), np.zeros(n)
    poses = CompiledChain(chain).poses(q)
    points, axes = poses[:, :3, 3], poses[:-1, :3, 2]
    state = ChainState(q, v, poses, points, axes)
    # An obstacle whose pair with link 2 has g = -0.01 and a limit row of
    # joint 1 at exactly that value, then one of joint 3.
    middle = 0.5 * (points[2] + points[3])
    direction = np.cross(points[3] - points[2], [0.3, 0.5, 0.8])
    direction /= np.linalg.norm(direction)
    obstacles = ObstacleSet((middle + 0.1 * direction)[None, :], soi_radii=0.11)
    pair_g = CompiledEvaluator(n, 3, "closest").evaluate(points, axes, v, obstacles).active.g[0]
    lower = np.full(n, -1.0)
    lower[[1, 3]] = -pair_g  # g = theta - lower, exactly the pair's
    limits = JointLimitRows(lower, np.full(n, 1.0), 0.0)
    reference = evaluate_constraints(
        points, axes, v, obstacles, 2, "closest", extra_rows=[limits], chain_state=state
    )
    pairs_only = CompiledEvaluator(n, 2, "closest").evaluate(points, axes, v, obstacles)
    merged = with_extra_candidates(pairs_only.active, [limits], state, 2, False, 0.0, False)
    _assert_same_rows(reference.active, merged)
    assert merged.g[0] == merged.g[1] == pair_g  # a tie, broken as the numpy path breaks it
    assert ROW_JOINT_LIMIT in merged.kinds and 0 in merged.kinds
    assert merged.overloaded


def test_the_constraint_system_with_limit_rows_gives_the_numpy_rows(arm):
    from pydrake.common.value import Value

    from oac_drake.core.compiled.switch import use_numba
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

    n = arm.num_joints
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    q = 0.5 * (lower + upper)
    q[[1, 3]] = upper[[1, 3]] - 0.03  # two joints inside their margin
    limits = JointLimitRows(lower, upper, 0.05)
    points, axes = arm.forward.chain_points(q)
    obstacles = ObstacleSet((0.5 * (points[2] + points[3]) + 0.04)[None, :], soi_radii=0.1)
    system = ObstacleConstraintSystem(
        arm, max_rows=3, overload_policy="closest", influence_distance=0.02, extra_rows=[limits]
    )
    assert (system._compiled is not None) == use_numba()
    context = system.CreateDefaultContext()
    system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
    state = np.zeros(2 * n)
    state[arm.position_indices] = q
    state[n + arm.velocity_indices] = np.linspace(-0.5, 0.5, n)
    system.get_state_input_port().FixValue(context, state)
    active = system.get_active_constraints_output_port().Eval(context)
    v = state[n + arm.velocity_indices]
    poses = arm.forward.poses(q)
    chain_state = ChainState(q, v, poses, poses[:, :3, 3], poses[:-1, :3, 2])
    expected = evaluate_constraints(
        poses[:, :3, 3], poses[:-1, :3, 2], v, obstacles, 3, "closest",
        influence_distance=0.02, extra_rows=[limits], chain_state=chain_state,
    ).active  # fmt: skip
    assert ROW_JOINT_LIMIT in active.kinds and 0 in active.kinds  # both kinds kept
    _assert_same_rows(expected._replace(chain=active.chain, chain_key=active.chain_key), active)


def _numpy_selection(values, influence, pair_g, pair_links, max_rows, by_link):
    """The selection of the numpy path's candidate matrix, by np.lexsort (the reference)."""
    links, columns = np.nonzero(~(values >= influence))  # row-major
    g_extra = values[links, columns]
    violated = links.size if influence <= 0.0 else int(np.count_nonzero(~(g_extra >= 0.0)))
    if not links.size:
        return 0, 0, []
    pairs = pair_g.size
    g = np.concatenate((pair_g, g_extra))
    is_extra = np.arange(g.size) >= pairs
    rank = np.concatenate((np.arange(pairs), np.arange(links.size)))
    keys = (rank, is_extra, np.concatenate((pair_links, links)), g) if by_link else (
        rank, is_extra, g)  # fmt: skip
    kept = np.lexsort(keys)[:max_rows]
    return links.size, violated, [(bool(i >= pairs), int(i - pairs if i >= pairs else i))
                                  for i in kept]  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    pairs=st.integers(0, 5),
    width=st.integers(1, 6),
    max_rows=st.integers(0, 6),
    influence=st.sampled_from([0.0, 1.0, -1.0, 2.0]),
    by_link=st.booleans(),
)
def test_the_selection_kernel_breaks_ties_as_the_candidate_matrix(
    seed, pairs, width, max_rows, influence, by_link
):
    # Small integer values, so that g ties between pairs and extra candidates
    # and across links, with NaN (unknown: active, last) and 0 (on the SOI).
    from oac_drake.core.compiled.selection_kernels import select_with_extras

    rng = np.random.default_rng(seed)
    n = 4
    values = rng.integers(-2, 4, size=(n, width)).astype(float)
    values[rng.random((n, width)) < 0.15] = np.nan
    values[rng.random((n, width)) < 0.2] = np.inf
    pair_g = np.sort(rng.integers(-2, 3, size=pairs).astype(float))
    pair_links = rng.integers(0, n, size=pairs)
    if pairs and by_link:  # the pairs come in their own selection order
        pair_links = pair_links[np.lexsort((pair_links, pair_g))]
    size, slots = values.size, max(max_rows, 1)
    out = (np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size),
           np.empty(slots, np.bool_), np.empty(slots, np.int64))  # fmt: skip
    active, violated, kept = select_with_extras(
        values, influence, pair_g, pair_links, max_rows, by_link, *out
    )
    expected = _numpy_selection(values, influence, pair_g, pair_links, max_rows, by_link)
    assert (active, violated) == expected[:2]
    assert [(bool(e), int(i)) for e, i in zip(out[3][:kept], out[4][:kept])] == expected[2]
