"""The numba constraint kernels against the numpy reference (property tests, to 1e-12)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled.chain_kernels import CompiledChain, chain_poses_along
from oac_drake.core.compiled.evaluation import CompiledEvaluator
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.forward_kinematics import SerialChainKinematics
from oac_drake.core.obstacles import ObstacleSet

TOLERANCE = 1e-12


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def _random_chain(rng: np.random.Generator, n: int) -> SerialChainKinematics:
    fixed = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        fixed[i, :3, :3] = _random_rotation(rng)
        fixed[i, :3, 3] = rng.normal(scale=0.15, size=3)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return SerialChainKinematics(fixed, axes, rng.random(n) < 0.3, rng.normal(scale=0.1, size=3))


def _random_obstacles(rng: np.random.Generator, k: int, moving: bool, grouped: bool):
    centers = rng.normal(scale=0.35, size=(k, 3))
    velocities = rng.normal(size=(k, 3)) if moving else None
    shapes = None
    if grouped and k:  # runs of 1-4 spheres per shape
        shapes = np.repeat(np.arange(k), rng.integers(1, 5, size=k))[:k]
    ids = np.arange(k) + 100
    return ObstacleSet(centers, velocities, rng.uniform(0.03, 0.4, size=k), None, ids, shapes)


def _assert_same_active(reference, compiled) -> None:
    # The kinematics and the evaluation the system's rows carry are not
    # evaluate_constraints' to give.
    for field in (f for f in reference._fields if f not in ("chain", "chain_key", "evaluation")):
        expected, got = getattr(reference, field), getattr(compiled, field)
        if isinstance(expected, np.ndarray):
            assert got.shape == expected.shape, field
            assert np.issubdtype(got.dtype, expected.dtype) or got.dtype.kind == expected.dtype.kind
            np.testing.assert_allclose(got, expected, rtol=0, atol=TOLERANCE, err_msg=field)
        else:
            assert got == expected, field


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([2, 3, 6, 7, 8]),
    k=st.integers(0, 150),
    max_rows=st.integers(0, 6),
    policy=st.sampled_from(["abort", "closest"]),
    influence=st.sampled_from([0.0, 0.05, -0.02]),
    prune=st.sampled_from([None, 0.0, 0.1]),
    moving=st.booleans(),
    grouped=st.booleans(),
)
def test_evaluator_matches_evaluate_constraints(
    seed, n, k, max_rows, policy, influence, prune, moving, grouped
):
    rng = np.random.default_rng(seed)
    chain = _random_chain(rng, n)
    q = rng.uniform(-np.pi, np.pi, size=n)
    points, axes = chain.chain_points(q)
    prismatic = np.asarray(rng.random(n) < 0.3) if seed % 2 else None
    theta_dot = rng.normal(size=n)
    obstacles = _random_obstacles(rng, k, moving, grouped)
    margin = None if prune is None else max(influence, 0.0) + prune
    reference = evaluate_constraints(
        points, axes, theta_dot, obstacles, max_rows, policy, prismatic, influence, margin
    )
    evaluator = CompiledEvaluator(n, max_rows, policy, prismatic, influence, margin)
    compiled = evaluator.evaluate(points, axes, theta_dot, obstacles)
    _assert_same_active(reference.active, compiled.active)
    g = compiled.full_g()
    assert g.shape == reference.g.shape
    np.testing.assert_array_equal(np.isinf(g), np.isinf(reference.g))
    finite = np.isfinite(reference.g)
    np.testing.assert_allclose(g[finite], reference.g[finite], rtol=0, atol=TOLERANCE)
    kept = reference.g if reference.kept is None else reference.g[:, reference.kept]
    if kept.size:
        assert abs(compiled.min_clearance - kept.min()) <= TOLERANCE
    else:
        assert compiled.min_clearance == np.inf


def test_evaluator_reuses_its_buffers_but_not_the_rows_it_hands_out():
    rng = np.random.default_rng(3)
    chain = _random_chain(rng, 7)
    points, axes = chain.chain_points(np.zeros(7))
    evaluator = CompiledEvaluator(7, 4, "closest", None, 0.0, 0.1)
    near = ObstacleSet(points[2:3] + 0.01, soi_radii=0.2)
    first = evaluator.evaluate(points, axes, np.zeros(7), near).active
    kept = first.jacobian.copy()
    many = _random_obstacles(rng, 500, moving=True, grouped=False)  # grows the scratch
    evaluator.evaluate(points, axes, np.ones(7), many)
    np.testing.assert_array_equal(first.jacobian, kept)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([1, 2, 6, 7, 8, 12]))
def test_compiled_forward_kinematics_matches_numpy(seed, n):
    rng = np.random.default_rng(seed)
    chain = _random_chain(rng, n)
    q = rng.uniform(-3.0, 3.0, size=n)
    expected_points, expected_axes = chain.chain_points(q)
    points, axes = CompiledChain(chain).chain_points(q)
    np.testing.assert_allclose(points, expected_points, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(axes, expected_axes, rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("n", [1, 7, 9])
def test_the_poses_along_a_run_are_each_samples_poses(n):
    rng = np.random.default_rng(n)
    chain = _random_chain(rng, n)
    q_all = rng.uniform(-3.0, 3.0, size=(50, n))
    frames = np.empty((50, n + 1, 4, 4))
    chain_poses_along(chain.terms, q_all, frames)
    compiled = CompiledChain(chain)
    for q, got in zip(q_all, frames):
        np.testing.assert_array_equal(got, compiled.poses(q))  # the same kernel, sample by sample
        np.testing.assert_allclose(got, chain.poses(q), rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("n", [6, 8])
def test_a_users_arm_of_other_joint_counts_takes_the_compiled_path(tmp_path, n):
    from pydrake.common.value import Value
    from pydrake.multibody.plant import MultibodyPlant
    from serial_arm import write_serial_arm

    from oac_drake.core.compiled.switch import use_numba
    from oac_drake.core.link_segments import world_segments
    from oac_drake.model.arm import add_arm
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

    plant = MultibodyPlant(0.001)
    # As add_arm builds it by default: capsules fitted to its collision geometry.
    _, arm = add_arm(plant, write_serial_arm(tmp_path, n))
    assert arm.link_segments is not None and arm.link_segments.count
    system = ObstacleConstraintSystem(arm, max_rows=n - 3, overload_policy="closest")
    assert (system._compiled_segments is not None) == use_numba()
    context = system.CreateDefaultContext()
    q = np.linspace(0.1, 0.6, n)
    poses = arm.forward.poses(q)
    points, axes = poses[:, :3, 3], poses[:-1, :3, 2]
    segments = world_segments(arm.link_segments, poses)
    # Off the middle of every other segment: no two pairs tie in g.
    middles = 0.5 * (segments.starts[::2] + segments.ends[::2])
    obstacles = ObstacleSet(middles + segments.radius[::2, None] + 0.03, soi_radii=0.1)
    system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
    state = np.zeros(2 * n)
    state[arm.position_indices] = q
    system.get_state_input_port().FixValue(context, state)
    active = system.get_active_constraints_output_port().Eval(context)
    expected = evaluate_constraints(
        points, axes, np.zeros(n), obstacles, n - 3, "closest", segments=segments
    )
    assert active.count >= 2  # rows to compare
    _assert_same_active(expected.active, active)
    values = system.get_constraint_values_output_port().Eval(context)
    np.testing.assert_allclose(values, expected.g, rtol=0, atol=TOLERANCE)
    clearance = system.get_min_clearance_output_port().Eval(context)[0]
    assert abs(clearance - expected.g.min()) <= TOLERANCE
