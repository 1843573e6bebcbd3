"""The obstacle QP's solver on hand-made blocks, without a plant."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.qp_config import QpControllerConfig
from oac_drake.systems.qp_relaxation import LeastViolationQp
from oac_drake.systems.qp_solver import BarrierQpSolver

N, M = 3, 3


def solver_with_blocks(config=None, barriers=None, lower=None, g=None, target=None):
    """A solver tracking qdd = target (J_e = I), wide joint and torque limits."""
    solver = BarrierQpSolver(N, M, config or QpControllerConfig(max_obstacle_rows=4))
    solver.set_task(np.eye(M, N), np.zeros(M) if target is None else target)
    solver.set_posture_cost(np.zeros(N))
    rows = np.zeros((0, N)) if barriers is None else barriers
    solver.set_barriers(
        rows, np.zeros(0) if lower is None else lower, np.zeros(0) if g is None else g
    )
    solver.set_joint_bounds(np.full(N, -100.0), np.full(N, 100.0))
    solver.set_torque_rows(np.eye(N), np.full(N, -100.0), np.full(N, 100.0))
    return solver


def test_feasible_problem_tracks_the_task():
    target = np.array([1.0, -2.0, 0.5])
    solver = solver_with_blocks(target=target)
    solution = solver.solve(0.0)
    assert solution.status == ControllerStatus.OK
    np.testing.assert_allclose(solution.qdd, target, atol=1e-4)
    assert np.linalg.norm(solution.slack) < 1e-4
    assert solver.solve_times_us().shape == (1,)


def test_a_binding_barrier_relaxes_the_task():
    solver = solver_with_blocks(
        barriers=np.array([[1.0, 0.0, 0.0]]), lower=np.array([2.0]), g=np.array([0.01])
    )
    solution = solver.solve(0.0)
    assert solution.status == ControllerStatus.OK
    assert solution.qdd[0] == pytest.approx(2.0, abs=1e-3)
    assert solution.slack[0] == pytest.approx(2.0, abs=1e-3)  # tracking gives way


def opposed_barriers(g_first, g_second, config=None):
    """qdd_0 >= 5 and qdd_0 <= -5: no acceleration keeps both."""
    rows = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    g = np.array([g_first, g_second])
    return solver_with_blocks(config, barriers=rows, lower=np.array([5.0, 5.0]), g=g)


@pytest.mark.parametrize("deeper", [0, 1])
def test_infeasible_barriers_are_relaxed_the_deeper_pair_least(deeper, caplog):
    g = [0.06, 0.06]
    g[deeper] = 0.001
    solver = opposed_barriers(*g)
    with caplog.at_level("WARNING"):
        solution = solver.solve(0.0)
    assert solution.status == ControllerStatus.BARRIERS_RELAXED
    assert any("BARRIERS_RELAXED" in r.getMessage() for r in caplog.records)
    # min w_0 t_0^2 + w_1 t_1^2 with t_0 + t_1 = 10, w_i = exp(-g_i / L).
    w = np.exp(-np.array(g) / QpControllerConfig().barrier_relax_length)
    t = 10.0 * w[::-1] / w.sum()
    assert t[deeper] < t[1 - deeper]
    expected = 5.0 - t[0]  # qdd_0 = 5 - t_0 = -(5 - t_1)
    assert solution.qdd[0] == pytest.approx(expected, abs=0.05)
    assert np.all(np.isfinite(solution.slack))


def test_infeasible_barriers_with_the_damped_stop_fallback(caplog):
    config = QpControllerConfig(max_obstacle_rows=4, infeasible_fallback="damped_stop")
    solver = opposed_barriers(0.01, 0.01, config)
    with caplog.at_level("WARNING"):
        solution = solver.solve(0.0)
    assert solution.status == ControllerStatus.SOLVER_FAILED
    assert np.all(solution.qdd == 0.0) and np.all(solution.slack == 0.0)
    assert any("OSQP failed" in r.getMessage() for r in caplog.records)


def test_warm_start_is_used_and_reset_forgets_it():
    rng = np.random.default_rng(3)
    solver = solver_with_blocks(
        barriers=rng.normal(size=(4, N)) / 2.0, lower=rng.normal(size=4), g=np.full(4, 0.02)
    )
    solver.set_task(rng.normal(size=(M, N)), rng.normal(size=M))
    cold = solver.solve(0.0)
    warm = solver.solve(0.001)
    assert cold.status == warm.status == ControllerStatus.OK
    assert warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.qdd, cold.qdd, atol=1e-3)
    solver.reset()
    assert solver.solve(0.002).iterations == cold.iterations  # set up anew, no warm start
    assert solver.solve_times_us().shape == (3,)
    solver.clear_solve_times()
    assert solver.solve_times_us().shape == (0,)


def test_least_violation_qp_alone():
    """Step (1) of the fallback: one barrier against a joint bound."""
    K = 2
    pattern = np.ones((K + 2 * N, N), dtype=bool)
    relaxation = LeastViolationQp(N, K, pattern, QpControllerConfig())
    rows = np.vstack([[[1.0, 0.0, 0.0]], np.zeros((1, N)), np.eye(N), np.eye(N)])
    lower = np.concatenate([[5.0, -np.inf], np.full(N, -1.0), np.full(N, -100.0)])
    upper = np.concatenate([[np.inf, np.inf], np.full(N, 1.0), np.full(N, 100.0)])
    qdd, t = relaxation.solve(rows, lower, upper, np.array([0.01]))
    assert qdd[0] == pytest.approx(1.0, abs=1e-3)  # as far as the joint bound allows
    assert t[0] == pytest.approx(4.0, abs=1e-3) and t[1] == pytest.approx(0.0, abs=1e-3)
