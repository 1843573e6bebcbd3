"""The numba evaluation on link volumes (capsules) against the numpy reference, to 1e-12."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_compiled_constraints import (
    TOLERANCE,
    _assert_same_active,
    _random_chain,
    _random_obstacles,
    _random_rotation,
)

from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.segment_evaluation import CompiledSegmentEvaluator
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.link_segments import LinkSegments, make_link_segments, world_segments
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOT_DATA = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOT_DATA = False


def _random_layout(rng: np.random.Generator, n: int, s: int) -> LinkSegments:
    """Capsules (s) on random links (some links without any), radii including 0."""
    link = rng.integers(0, n, size=s)
    starts = rng.normal(scale=0.08, size=(s, 3))
    ends = starts + rng.normal(scale=0.12, size=(s, 3))
    spheres = rng.random(s) < 0.15  # zero-length segments: spheres
    ends[spheres] = starts[spheres]
    radius = np.where(rng.random(s) < 0.25, 0.0, rng.uniform(0.0, 0.09, size=s))
    if s >= 2 and rng.random() < 0.3:  # a capsule twice: its link's g ties
        link[1], starts[1], ends[1], radius[1] = link[0], starts[0], ends[0], radius[0]
    frame_from_body = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        frame_from_body[i, :3, :3] = _random_rotation(rng)
        frame_from_body[i, :3, 3] = rng.normal(scale=0.05, size=3)
    return make_link_segments(link, starts, ends, radius, frame_from_body)


def _compare(layout, poses, theta_dot, obstacles, max_rows, policy, prismatic, influence, margin):
    """Asserts the compiled evaluation equals the numpy one on ``layout`` at ``poses``."""
    n = poses.shape[0] - 1
    points, axes = poses[:, :3, 3], poses[:-1, :3, 2]
    reference = evaluate_constraints(
        points,
        axes,
        theta_dot,
        obstacles,
        max_rows,
        policy,
        prismatic,
        influence,
        margin,
        segments=world_segments(layout, poses),
    )
    evaluator = CompiledSegmentEvaluator(layout, n, max_rows, policy, prismatic, influence, margin)
    compiled = evaluator.evaluate(poses, theta_dot, obstacles)
    _assert_same_active(reference.active, compiled.active)
    g = compiled.full_g()
    assert g.shape == reference.g.shape
    np.testing.assert_array_equal(np.isinf(g), np.isinf(reference.g))
    finite = np.isfinite(reference.g)
    np.testing.assert_allclose(g[finite], reference.g[finite], rtol=0, atol=TOLERANCE)
    kept = reference.g if reference.kept is None else reference.g[:, reference.kept]
    finite_kept = kept[np.isfinite(kept)]
    if finite_kept.size:
        assert abs(compiled.min_clearance - finite_kept.min()) <= TOLERANCE
    else:
        assert compiled.min_clearance == np.inf
    assert compiled.pruned == (reference.kept is not None)
    return reference


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([2, 3, 6, 7, 8]),
    s=st.integers(0, 14),
    k=st.integers(0, 150),
    max_rows=st.integers(0, 6),
    policy=st.sampled_from(["abort", "closest"]),
    influence=st.sampled_from([0.0, 0.05, -0.02]),
    prune=st.sampled_from([None, 0.0, 0.1]),
    moving=st.booleans(),
    grouped=st.booleans(),
)
def test_segment_evaluator_matches_evaluate_constraints(
    seed, n, s, k, max_rows, policy, influence, prune, moving, grouped
):
    rng = np.random.default_rng(seed)
    chain = _random_chain(rng, n)
    layout = _random_layout(rng, n, s)
    poses = chain.poses(rng.uniform(-np.pi, np.pi, size=n))
    prismatic = np.asarray(rng.random(n) < 0.3) if seed % 2 else None
    theta_dot = rng.normal(size=n)
    obstacles = _random_obstacles(rng, k, moving, grouped)
    margin = None if prune is None else max(influence, 0.0) + prune
    _compare(layout, poses, theta_dot, obstacles, max_rows, policy, prismatic, influence, margin)


@pytest.mark.skipif(not HAVE_ROBOT_DATA, reason="example-robot-data is not installed")
@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "z1"])
def test_segment_evaluator_matches_on_the_registry_arms(name):
    from oac_drake.model import nominal_arm

    arm = nominal_arm(name, "ee", 0.001)
    layout, n = arm.link_segments, arm.num_joints
    assert layout is not None and layout.count
    rng = np.random.default_rng(len(name))
    lower = np.maximum(arm.lower_position_limits(), -np.pi)
    upper = np.minimum(arm.upper_position_limits(), np.pi)
    compiled_chain = CompiledChain(arm.forward)
    rows = 0
    for trial in range(12):
        q = rng.uniform(lower, upper)
        poses = arm.forward.poses(q)
        np.testing.assert_allclose(compiled_chain.poses(q), poses, rtol=0, atol=TOLERANCE)
        placed = world_segments(layout, poses)
        # Spheres just off random segments (rows active), and far ones (pruned).
        picks = rng.integers(0, layout.count, 40)
        along = rng.uniform(0.0, 1.0, 40)[:, None]
        near = placed.starts[picks] + along * (placed.ends[picks] - placed.starts[picks])
        offset = rng.normal(size=(40, 3))
        offset *= (placed.radius[picks] + rng.uniform(0.0, 0.15, 40))[:, None] / np.linalg.norm(
            offset, axis=1, keepdims=True
        )
        far = rng.uniform(-3.0, 3.0, size=(60, 3))
        obstacles = ObstacleSet(
            np.vstack((near + offset, far)),
            rng.normal(scale=0.2, size=(100, 3)),
            np.full(100, 0.12),
            None,
            np.arange(100) + 7,
            np.repeat(np.arange(50), 2) if trial % 2 else None,
        )
        policy = "abort" if trial % 3 == 0 else "closest"
        influence = 0.05 if trial % 4 == 1 else 0.0
        reference = _compare(
            layout, poses, rng.normal(size=n), obstacles, n - 3, policy, None, influence, 0.1
        )
        rows += reference.active.links.size
    assert rows >= 12  # the arms' rows were compared, not only empty sets


def test_the_segment_evaluator_refuses_a_segment_beyond_the_joints():
    layout = _random_layout(np.random.default_rng(0), 6, 4)
    with pytest.raises(InvalidInputError, match="segment links must be in"):
        CompiledSegmentEvaluator(layout, 3, 2, "closest")


def test_the_segment_evaluator_reuses_its_buffers_but_not_the_rows_it_hands_out():
    rng = np.random.default_rng(5)
    chain = _random_chain(rng, 7)
    layout = _random_layout(rng, 7, 9)
    poses = chain.poses(np.zeros(7))
    evaluator = CompiledSegmentEvaluator(layout, 7, 4, "closest", None, 0.0, 0.1)
    placed = world_segments(layout, poses)
    near = ObstacleSet(placed.starts[:2] + 0.01, soi_radii=0.3)
    first = evaluator.evaluate(poses, np.zeros(7), near).active
    assert first.count
    kept = first.jacobian.copy()
    many = _random_obstacles(rng, 500, moving=True, grouped=True)  # grows the scratch
    evaluator.evaluate(poses, np.ones(7), many)
    np.testing.assert_array_equal(first.jacobian, kept)
