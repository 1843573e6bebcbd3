"""The QP controller's numba blocks against the numpy reference (to 1e-12)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.common.value import Value

from oac_drake.core.barrier_drift import barrier_offsets, finite_difference_drift
from oac_drake.core.compiled import qp_kernels as kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.qp_rows import (
    barrier_rows,
    joint_limit_bounds,
    posture_cost,
    task_rows,
    torque_limit_rows,
    torque_model,
)
from oac_drake.systems.qp_controller import QpController, QpControllerConfig

TOLERANCE = 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([6, 7, 8]), k=st.integers(0, 6))
def test_row_kernels_match_qp_rows(seed, n, k):
    rng = np.random.default_rng(seed)
    K, m = 6, 3
    q, v, q_ref = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    kp, kd = rng.uniform(1, 50, size=n), rng.uniform(1, 10, size=n)
    linear = np.empty(n)
    kernels.posture_block(q, v, q_ref, kp, kd, 0.3, linear)
    np.testing.assert_allclose(linear, posture_cost(q, v, q_ref, kp, kd, 0.3), atol=TOLERANCE)

    A = rng.normal(size=(m + K + 2 * n, n + m))
    J_e, Jdv, X, ref = (
        rng.normal(size=(m, n)),
        rng.normal(size=m),
        rng.normal(size=m),
        rng.normal(size=9),
    )
    low, up = np.empty(m), np.empty(m)
    kernels.task_block(J_e, Jdv, X, v, ref, 40.0, 12.0, A, low, up)
    _, rhs = task_rows(J_e, Jdv, X, v, ref, 40.0, 12.0)
    np.testing.assert_array_equal(A[:m, :n], J_e)
    np.testing.assert_allclose(low, rhs, atol=TOLERANCE)
    np.testing.assert_array_equal(low, up)

    J_c, g, g_dot = rng.normal(size=(k, n)), rng.normal(size=k), rng.normal(size=k)
    if k:
        J_c[0] = 0.0  # an unusable row
    drift = rng.normal(size=k)
    low, up, bound = np.empty(K), np.empty(K), np.empty(k)
    kernels.barrier_block(J_c, g, g_dot, drift, 30.0, 11.0, A, low, up, m, bound)
    expected = barrier_rows(J_c, g, g_dot, drift, 30.0, 11.0)
    np.testing.assert_allclose(A[m : m + k, :n], expected.rows, atol=TOLERANCE)
    np.testing.assert_array_equal(A[m + k : m + K, :n], 0.0)
    np.testing.assert_allclose(low[:k], expected.lower, atol=TOLERANCE)
    np.testing.assert_allclose(bound, expected.bound, atol=TOLERANCE)
    assert np.all(low[k:] == -np.inf) and np.all(up == np.inf)

    q_limits = np.sort(rng.normal(scale=2, size=(2, n)), axis=0)
    v_limits = np.stack([-np.ones(n), np.ones(n)]) * rng.uniform(0.5, 2, size=n)
    low, up = np.empty(n), np.empty(n)
    kernels.joint_bounds(q, v, q_limits, v_limits, 0.2, 0.05, low, up)
    expected_low, expected_up = joint_limit_bounds(q, v, q_limits, v_limits, 0.2, 0.05)
    np.testing.assert_allclose(low, expected_low, atol=TOLERANCE)
    np.testing.assert_allclose(up, expected_up, atol=TOLERANCE)

    root = rng.normal(size=(n, n))
    M = root @ root.T + n * np.eye(n)
    bias, damping = rng.normal(size=n), rng.uniform(0, 1, size=n)
    period_damping = 1e-3 * np.diag(damping)
    effort = np.stack([-np.full(n, 50.0), np.full(n, 50.0)])
    low, up, A_tau, h = np.empty(n), np.empty(n), np.empty((n, n)), np.empty(n)
    first = m + K + n
    kernels.torque_block(M, period_damping, bias, damping, v, effort, A, low, up, first, A_tau, h)
    expected_A, expected_h = torque_model(M, bias, v, damping, period_damping)
    rows, expected_low, expected_up = torque_limit_rows(expected_A, expected_h, effort)
    np.testing.assert_allclose(A_tau, expected_A, atol=TOLERANCE)
    np.testing.assert_allclose(h, expected_h, atol=TOLERANCE)
    np.testing.assert_allclose(A[first : first + n, :n], rows, atol=TOLERANCE)
    np.testing.assert_allclose(low, expected_low, atol=TOLERANCE)
    np.testing.assert_allclose(up, expected_up, atol=TOLERANCE)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 5), dt=st.sampled_from([0.0, 1e-3, 5e-3]))
def test_barrier_drift_matches_finite_difference_drift(seed, k, dt):
    rng = np.random.default_rng(seed)
    n, K = 7, 5
    keys = rng.permutation(10)[:k].astype(float) + 1.0
    J_c, g_dot, v = rng.normal(size=(k, n)), rng.normal(size=k), rng.normal(size=n)
    memory_keys = np.concatenate([rng.permutation(10)[:3].astype(float) + 1.0, np.zeros(K - 3)])
    memory_J, memory_b = rng.normal(size=(K, n)), rng.normal(size=K)
    expected = finite_difference_drift(
        keys, J_c, barrier_offsets(J_c, v, g_dot), v, memory_keys, memory_J, memory_b, dt, 2e-3
    )
    drift = np.empty(k)
    kernels.barrier_drift(keys, J_c, g_dot, v, memory_keys, memory_J, memory_b, dt, 2e-3, drift)
    np.testing.assert_allclose(drift, expected, atol=1e-9)  # a difference over dt = 1e-3
    if dt != 0.0:  # the memory now holds this step's pairs
        np.testing.assert_array_equal(memory_keys[:k], keys)
        np.testing.assert_allclose(memory_b[:k], barrier_offsets(J_c, v, g_dot), atol=TOLERANCE)
        assert np.all(memory_keys[k:] == 0.0) and np.all(memory_J[k:] == 0.0)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled blocks")
@pytest.mark.parametrize("rows_carry_chain", [False, True])
def test_compiled_blocks_write_the_numpy_blocks(arm, rows_carry_chain):
    """Steps with barriers coming and going: the solver's data agree to 1e-12 every step.

    Rows with the chain of their state take the one-call path (the model,
    the tip's motion and the blocks); rows without it the plant's tip motion.
    """
    rng = np.random.default_rng(5)
    harnesses = []
    for compiled in (True, False):
        controller = QpController(arm, QpControllerConfig())
        if not compiled:
            controller._blocks = None
        harnesses.append((controller, controller.CreateDefaultContext()))
    blocks = harnesses[0][0]._blocks
    assert blocks is not None
    calls = {"write": 0, "write_from_chain": 0}
    for name in calls:
        method = getattr(blocks, name)

        def counted(*args, _method=method, _name=name):
            calls[_name] += 1
            return _method(*args)

        setattr(blocks, name, counted)
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    influence = QpControllerConfig().influence_distance
    counts = []
    for step in range(60):
        q = q + 0.01 * rng.normal(size=7)
        v = rng.normal(scale=0.3, size=7)
        points, axes = arm.chain_points_at(q)
        centers = points[[3, 5]] + 0.3 * np.sin(0.15 * step + np.array([[0.0], [1.0]]))
        obstacles = ObstacleSet(centers, rng.normal(size=(2, 3)), 0.1)
        active = evaluate_constraints(
            points, axes, v, obstacles, 16, "closest", influence_distance=influence
        ).active
        counts.append(active.count)
        if rows_carry_chain:
            key = np.concatenate([q, v]).tobytes()
            active = active._replace(chain=(points, axes), chain_key=key)
        reference = np.concatenate([points[-1] + 0.02, rng.normal(size=6)])
        data = []
        for controller, context in harnesses:
            context.SetTime(step * 1e-3)
            controller.get_state_input_port().FixValue(context, np.concatenate([q, v]))
            controller.get_ee_reference_input_port().FixValue(context, reference)
            controller.get_active_constraints_input_port().FixValue(context, Value[object](active))
            if step == 0:
                controller.ExecuteInitializationEvents(context)
            else:
                values = controller.EvalUniquePeriodicDiscreteUpdate(context)
                context.SetDiscreteState(values)
            data.append([array.copy() for array in controller._qp.data()])
            last = controller.last_step
            data[-1] += [last.barrier_lower, last.barrier_drift, last.g, last.g_dot]
        for compiled, numpy in zip(*data):
            np.testing.assert_allclose(compiled, numpy, rtol=1e-12, atol=TOLERANCE)
    assert 0 in counts and max(counts) >= 2  # barriers came and went
    # Every step, the initialization's included, took the path asked for.
    taken = calls["write_from_chain" if rows_carry_chain else "write"]
    assert taken == 60 and sum(calls.values()) == 60


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 9))
def test_the_solved_torque_is_the_numpy_expression_to_the_bit(seed, n):
    """Clipped where |A qdd + h| passes the effort limit, and the slack's norm."""
    rng = np.random.default_rng(seed)
    A_tau, qdd, h = rng.normal(size=(n, n)) * 50, rng.normal(size=n), rng.normal(size=n) * 20
    effort, slack = rng.uniform(1.0, 60.0, size=n), rng.normal(size=3) * 1e-3
    torque = np.empty(n)
    residual = kernels.solved_torque(A_tau @ qdd, h, effort, slack, torque)
    np.testing.assert_array_equal(torque, np.minimum(np.maximum(A_tau @ qdd + h, -effort), effort))
    assert residual == pytest.approx(np.sqrt(slack @ slack), rel=1e-15)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled blocks")
def test_every_kind_of_input_takes_the_warm_ups_signatures(arm):
    """A contiguous or strided chain, fresh or read-only rows: no kernel compiles in a step.

    A step with the chain takes the one-call kernel; one without it, the
    blocks with the plant's tip motion.
    """
    from oac_drake.core.evaluation import ActiveConstraints, _no_active

    controller = QpController(arm, QpControllerConfig())
    blocks = controller._blocks
    n = arm.num_joints
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    points, axes = arm.chain_points_at(q)
    poses = np.zeros((n + 1, 4, 4))
    poses[:, :3, 3], poses[:-1, :3, 2] = points, axes
    chains = ((poses[:, :3, 3], poses[:-1, :3, 2]), (points.copy(), axes.copy()))
    reference = np.concatenate([points[-1], np.zeros(6)])
    M, bias = controller._dynamics.mass_and_bias(q, q)
    x = np.zeros(controller._state_size)
    kernels_of_a_step = (kernels.qp_step_blocks, kernels.qp_blocks)
    before = [set(kernel.signatures) for kernel in kernels_of_a_step]
    motion = controller._tip_motion.from_plant(controller._context)
    for active in (ActiveConstraints.none(n), _no_active(n)):
        for chain in chains:
            blocks.write_from_chain(x, 0.0, q, q, reference, chain, active, 0)
        blocks.write(x, 0.0, q, q, reference, M, bias, *motion, active, 0)
    assert [set(kernel.signatures) for kernel in kernels_of_a_step] == before
