"""The direct OSQP path gives what the public wrapper gives."""

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from oac_drake.errors import InvalidInputError
from oac_drake.systems.osqp_problem import OsqpProblem


def _problem():
    rng = np.random.default_rng(2)
    A = sp.csc_matrix(rng.normal(size=(5, 3)))
    P = sp.csc_matrix(np.diag([2.0, 1.0, 3.0]))
    lower = np.array([-1.0, -np.inf, -2.0, -0.5, -np.inf])
    upper = np.array([1.0, 0.5, np.inf, 0.5, np.inf])
    settings = dict(verbose=False, polishing=False, eps_abs=1e-9, eps_rel=1e-9)
    return P, rng.normal(size=3), A, lower, upper, settings, rng


def test_direct_and_wrapper_paths_agree_over_updates():
    P, q, A, lower, upper, settings, rng = _problem()
    direct = OsqpProblem(P, q, A, lower, upper, **settings)
    wrapped = OsqpProblem(P, q, A, lower, upper, **settings)
    assert direct.extension is not None  # the osqp pinned in pyproject has it
    wrapped.extension = None
    for _ in range(5):
        q = rng.normal(size=3)
        values = A.data + 0.1 * rng.normal(size=A.data.size)
        for problem in (direct, wrapped):
            problem.update(q=q, lower=lower, upper=upper, Ax=values)
        a, b = direct.solve(), wrapped.solve()
        assert a[0] == b[0] == osqp.SolverStatus.OSQP_SOLVED
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])


@pytest.mark.parametrize("direct", [True, False])
def test_refused_update_raises_instead_of_solving_the_old_problem(direct):
    P, q, A, lower, upper, settings, _ = _problem()
    problem = OsqpProblem(P, q, A, lower, upper, **settings)
    if not direct:
        problem.extension = None
    with pytest.raises(InvalidInputError, match="l > u"):
        problem.update(lower=np.full(5, 10.0), upper=np.full(5, -10.0))


def test_contradicting_bounds_are_reported_as_infeasible():
    P, q, A, lower, upper, settings, _ = _problem()
    rows = sp.csc_matrix(np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    lower, upper = np.array([1.0, -np.inf]), np.array([np.inf, -1.0])
    problem = OsqpProblem(P, q, rows, lower, upper, **settings)
    status, _, x, _ = problem.solve()
    assert status == osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE
    assert x.shape == (3,)


@pytest.mark.parametrize("direct", [True, False])
def test_a_solution_is_the_callers_and_outlives_the_next_solve(direct):
    """Writing a returned solution changes neither the solver's warm start nor the next one."""
    P, q, A, lower, upper, settings, rng = _problem()
    problems = [OsqpProblem(P, q, A, lower, upper, **settings) for _ in range(2)]
    if not direct:
        for problem in problems:
            problem.extension = None
    solutions = [problem.solve() for problem in problems]
    x, y = solutions[0][2], solutions[0][3]
    assert x.dtype == y.dtype == np.float64
    kept_y = y.copy()
    x[:] = 1e3  # the caller's to write
    q_next = rng.normal(size=3)
    following = []
    for problem in problems:
        problem.update(q=q_next)
        following.append(problem.solve())
    # The written one warm-starts as the untouched twin does.
    np.testing.assert_array_equal(following[0][2], following[1][2])
    assert following[0][1] == following[1][1]
    assert not np.shares_memory(x, following[0][2]) and not np.shares_memory(y, following[0][3])
    np.testing.assert_array_equal(y, kept_y)
