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
    """The solver keeps its warm start and a returned solution after the next solve."""
    P, q, A, lower, upper, settings, rng = _problem()
    problem = OsqpProblem(P, q, A, lower, upper, **settings)
    if not direct:
        problem.extension = None
    _, _, x, y = problem.solve()
    assert x.dtype == y.dtype == np.float64
    kept_x, kept_y = x.copy(), y.copy()
    x[:] = 1e3  # the caller's to write: the solver's iterate is not touched
    problem.update(q=rng.normal(size=3))
    _, _, x_next, y_next = problem.solve()
    assert not np.shares_memory(x, x_next) and not np.shares_memory(y, y_next)
    np.testing.assert_array_equal(y, kept_y)
    again = OsqpProblem(P, q, A, lower, upper, **settings)
    np.testing.assert_array_equal(again.solve()[2], kept_x)
