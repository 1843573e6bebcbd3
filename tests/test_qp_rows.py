"""Each block of the obstacle QP alone: no Drake, no OSQP."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from oac_drake.core.barrier_drift import barrier_offsets, finite_difference_drift
from oac_drake.core.qp_rows import (
    MIN_ROW_NORM,
    barrier_rows,
    joint_limit_bounds,
    posture_cost,
    task_cost_hessian,
    task_rows,
    torque_limit_rows,
    torque_model,
)
from oac_drake.core.throttled_log import ThrottledWarnings


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_task_cost_hessian_weights_qdd_and_slack():
    diagonal = task_cost_hessian(4, 3, slack_weight=1e6, posture_weight=1e-4, regularization=1e-8)
    assert diagonal.shape == (7,)
    assert diagonal[:4] == pytest.approx(2.0 * (1e-4 + 1e-8))
    assert diagonal[4:] == pytest.approx(2.0e6)


def test_posture_cost_is_the_gradient_of_the_posture_term_at_zero(rng):
    n, weight = 5, 1e-3
    q, v, q0 = rng.normal(size=(3, n))
    kp, kd = rng.uniform(1, 30, size=(2, n))
    a_posture = kp * (q0 - q) - kd * v

    def cost(qdd):
        return weight * np.sum((qdd - a_posture) ** 2)

    linear = posture_cost(q, v, q0, kp, kd, weight)
    assert linear.shape == (n,)
    h = 1e-6
    numeric = [(cost(h * e) - cost(-h * e)) / (2 * h) for e in np.eye(n)]
    np.testing.assert_allclose(linear, numeric, rtol=1e-6, atol=1e-9)


def test_task_rows_give_the_commanded_point_acceleration(rng):
    n, m, kp, kd = 7, 3, 900.0, 60.0
    J = rng.normal(size=(m, n))
    Jdv, X, v = rng.normal(size=m), rng.normal(size=m), rng.normal(size=n)
    reference = rng.normal(size=3 * m)
    rows, rhs = task_rows(J, Jdv, X, v, reference, kp, kd)
    assert rows.shape == (m, n) and rhs.shape == (m,)
    qdd = np.linalg.lstsq(rows, rhs, rcond=None)[0]  # s = 0
    X_d, dX_d, ddX_d = reference[:m], reference[m : 2 * m], reference[2 * m :]
    expected = ddX_d + kd * (dX_d - J @ v) + kp * (X_d - X)
    np.testing.assert_allclose(J @ qdd + Jdv, expected, rtol=1e-10, atol=1e-9)


def test_barrier_row_bound_is_the_barrier_inequality(rng):
    """On random data: the scaled row holds exactly when gdd + k1 gdot + k0 g >= 0."""
    k, n, k0, k1 = 6, 7, 900.0, 60.0
    J = rng.normal(size=(k, n))
    g, g_dot, drift = rng.uniform(0, 0.08, k), rng.normal(size=k), rng.normal(size=k)
    rows = barrier_rows(J, g, g_dot, drift, k0, k1)
    assert rows.rows.shape == (k, n) and rows.lower.shape == rows.bound.shape == (k,)
    np.testing.assert_allclose(np.linalg.norm(rows.rows, axis=1), 1.0)
    for _ in range(200):
        qdd = 3.0 * rng.normal(size=n)
        g_ddot = J @ qdd + drift
        defining = g_ddot + k1 * g_dot + k0 * g
        held = rows.rows @ qdd - rows.lower
        clear = np.abs(defining) > 1e-9  # away from the boundary, where rounding decides
        assert np.array_equal((held >= 0)[clear], (defining >= 0)[clear])
        # The scaled margin is the barrier's, divided by the row norm.
        np.testing.assert_allclose(held, defining / np.linalg.norm(J, axis=1), atol=1e-9)


@pytest.mark.filterwarnings("ignore:invalid value")  # -inf * 0 for the infinite g
def test_unusable_barrier_rows_are_left_free():
    J = np.array([[1.0, 0.0], [0.0, 0.1 * MIN_ROW_NORM], [0.0, 2.0]])
    g = np.array([0.01, 0.01, np.inf])
    rows = barrier_rows(J, g, np.zeros(3), np.zeros(3), 900.0, 60.0)
    assert rows.lower[0] == pytest.approx(-9.0)
    assert np.all(rows.rows[1:] == 0.0) and np.all(rows.lower[1:] == -np.inf)


def test_no_barrier_rows():
    rows = barrier_rows(np.zeros((0, 7)), np.zeros(0), np.zeros(0), np.zeros(0), 900.0, 60.0)
    assert rows.rows.shape == (0, 7) and rows.lower.shape == (0,)


def _joint_limits(q_min, q_max, v_max):
    return np.array([[q_min], [q_max]]), np.array([[-v_max], [v_max]])


@pytest.mark.parametrize("push", [1.0, -1.0])
def test_joint_limit_bounds_hold_a_joint_off_its_limits(push):
    """1-DOF double integrator pushed at a limit as hard as the bounds allow.

    The limits passed are the joint's (+-1) tightened by a margin of 0.02, as
    the controller does. Arriving at full speed, the arm overshoots the
    tightened limit by ~0.013 (the position bound is a constant-acceleration
    horizon, not a stopping distance), within the margin, and settles on it.
    """
    q_limits, v_limits = _joint_limits(-0.98, 0.98, 2.0)
    dt, Tp, Tv = 1e-3, 0.1, 0.02
    q, v = np.array([0.0]), np.array([1.5 * push])
    for _ in range(3000):
        lower, upper = joint_limit_bounds(q, v, q_limits, v_limits, Tp, Tv)
        assert lower <= upper
        qdd = upper if push > 0 else lower  # the most the bounds allow towards the limit
        v = v + qdd * dt
        q = q + v * dt
        assert abs(q[0]) < 0.995
        assert abs(v[0]) <= 2.0 + 1e-9
    assert abs(q[0]) == pytest.approx(0.98, abs=1e-6)


def test_contradicting_joint_bounds_keep_the_position_bound():
    """Past a limit and moving on: the velocity bound allows less braking than needed."""
    q_limits, v_limits = _joint_limits(-1.0, 1.0, 2.0)
    q, v, Tp, Tv = np.array([2.0]), np.array([1.9]), 0.1, 0.02
    lower, upper = joint_limit_bounds(q, v, q_limits, v_limits, Tp, Tv)
    position = (q_limits[:, 0] - q - v * Tp) * 2.0 / Tp**2
    velocity = (v_limits[:, 0] - v) / Tv
    assert max(position[0], velocity[0]) > min(position[1], velocity[1])  # they contradict
    assert (lower[0], upper[0]) == pytest.approx(tuple(position))


def test_torque_rows_bound_the_torque_within_the_limits(rng):
    n = 6
    B = rng.normal(size=(n, n))
    M, bias, v = B @ B.T + n * np.eye(n), rng.normal(size=n), rng.normal(size=n)
    damping = rng.uniform(0, 2, n)
    A_tau, h = torque_model(M, bias, v, damping, 1e-3 * np.diag(damping))
    np.testing.assert_allclose(A_tau, M + 1e-3 * np.diag(damping))
    np.testing.assert_allclose(h, bias + damping * v)
    effort = rng.uniform(5, 50, n)
    rows, lower, upper = torque_limit_rows(A_tau, h, np.stack([-effort, effort]))
    assert rows.shape == (n, n) and lower.shape == upper.shape == (n,)
    np.testing.assert_allclose(np.linalg.norm(rows, axis=1), 1.0)
    for _ in range(200):
        qdd = 20.0 * rng.normal(size=n)
        tau = A_tau @ qdd + h
        within_rows = (rows @ qdd >= lower) & (rows @ qdd <= upper)
        clear = np.abs(np.abs(tau) - effort) > 1e-9
        assert np.array_equal(within_rows[clear], (np.abs(tau) <= effort)[clear])


def test_finite_difference_drift_matches_the_derivative(rng):
    """The drift dJ/dt v - db/dt is first-order accurate in dt, exact for linear J and b."""
    k, n = 3, 7
    J0, J1 = rng.normal(size=(2, k, n))
    b0, b1, b2 = rng.normal(size=(3, k))
    v = rng.normal(size=n)
    keys = np.array([5.0, 9.0, 12.0])

    def J(t):
        return J0 + t * J1

    def b(t):
        return b0 + t * b1 + t**2 * b2

    t = 0.3
    exact = J1 @ v - (b1 + 2 * t * b2)
    errors = []
    for dt in (1e-3, 5e-4):
        previous = t - dt
        # The memory holds the pairs in another order, and one slot unused.
        order = [2, 0, 1]
        memory_keys = np.concatenate([keys[order], [0.0]])
        memory_J = np.concatenate([J(previous)[order], np.zeros((1, n))])
        memory_b = np.concatenate([b(previous)[order], [0.0]])
        drift = finite_difference_drift(
            keys, J(t), b(t), v, memory_keys, memory_J, memory_b, dt, max_gap=2e-3
        )
        errors.append(np.max(np.abs(drift - exact)))
        np.testing.assert_allclose(drift, exact - b2 * (-dt), atol=1e-8)  # b2's dt term
    assert errors[1] == pytest.approx(errors[0] / 2, rel=1e-3)


def test_drift_is_zero_for_new_pairs_and_after_a_gap(rng):
    J, v = rng.normal(size=(2, 4)), rng.normal(size=4)
    b = barrier_offsets(J, v, rng.normal(size=2))
    assert b.shape == (2,)
    memory = (np.array([3.0, 0.0]), J + 1.0, b + 1.0)
    drift = finite_difference_drift(np.array([3.0, 4.0]), J, b, v, *memory, 1e-3, 2e-3)
    assert drift[0] != 0.0 and drift[1] == 0.0  # key 4 is new
    for dt in (0.0, 3e-3, -1e-3):
        drift = finite_difference_drift(np.array([3.0, 4.0]), J, b, v, *memory, dt, 2e-3)
        assert np.all(drift == 0.0)


def test_throttled_warnings_count_the_quiet_steps(caplog):
    warnings = ThrottledWarnings(logging.getLogger("test_throttle"), interval=1.0)
    with caplog.at_level("WARNING"):
        for t in np.arange(0.0, 2.5, 0.25):
            warnings.warn("kind", float(t), "failed at %s", "here")
        warnings.warn("other", 0.1, "another kind")
    messages = [r.getMessage() for r in caplog.records]
    assert messages[0] == "failed at here"
    assert messages[1] == "failed at here (3 more such steps since the last message)"
    assert messages[2] == "failed at here (3 more such steps since the last message)"
    assert messages[3] == "another kind" and len(messages) == 4
    warnings.reset()
    with caplog.at_level("WARNING"):
        warnings.warn("kind", 2.5, "again")
    assert caplog.records[-1].getMessage() == "again"


def test_throttled_warnings_start_over_when_time_goes_back(caplog):
    """A second run of the same diagram (its time from 0 again) is not kept quiet by the first."""
    warnings = ThrottledWarnings(logging.getLogger("test_throttle"), interval=1.0)
    with caplog.at_level("WARNING"):
        warnings.warn("kind", 0.6, "first run")
        warnings.warn("kind", 0.8, "kept quiet")
        warnings.warn("kind", 0.1, "second run")
    assert [r.getMessage() for r in caplog.records] == [
        "first run",
        "second run",
    ]
