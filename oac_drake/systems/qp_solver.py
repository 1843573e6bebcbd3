"""The obstacle QP's solver: a fixed sparsity pattern, OSQP warm-started, a two-stage fallback."""

from __future__ import annotations

import logging
import math
import time
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from oac_drake.core.compiled.finite_kernels import sum_finite
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.qp_rows import task_cost_hessian
from oac_drake.core.throttled_log import ThrottledWarnings
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.osqp_problem import OsqpProblem
from oac_drake.systems.qp_config import QpControllerConfig, osqp_settings
from oac_drake.systems.qp_relaxation import LeastViolationQp

_log = logging.getLogger(__name__)

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
# Step (2) of the fallback lowers each barrier bound by this fraction of its
# size on top of t*: OSQP's relative accuracy (eps_rel 1e-5) after scaling.
RELATIVE_RELAX_MARGIN = 1.0e-3


class QpSolution(NamedTuple):
    """What :meth:`BarrierQpSolver.solve` found.

    Attributes:
        status: OK, BARRIERS_RELAXED or SOLVER_FAILED (a ControllerStatus code).
        osqp_status: OSQP's status value of the task QP (0 if OSQP raised).
        iterations: OSQP iterations of the task QP.
        qdd: (n,) joint accelerations (zeros if SOLVER_FAILED).
        slack: (m,) task slack (zeros if SOLVER_FAILED).
    """

    status: int
    osqp_status: int
    iterations: int
    qdd: np.ndarray
    slack: np.ndarray


class BarrierQpSolver:
    """The QP in z = [qdd (n); s (m)] with rows: task (m), barriers (K), joints (n), torques (n).

    Each step the caller writes the blocks (:meth:`set_task` ... :meth:`set_torque_rows`)
    and calls :meth:`solve`. OSQP is set up at the first solve and then only
    updated (q, l, u and the values of A; P is constant) and warm-started.
    When the task QP fails and ``config.infeasible_fallback`` is
    "relax_barriers", the step is solved lexicographically: the least
    depth-weighted barrier violation the joint and torque limits allow, then
    the task QP within the barriers lowered by that much.

    Args:
        n: number of joints.
        m: task dimension.
        config: the QP's weights, fallback and OSQP settings.
    """

    def __init__(self, n: int, m: int, config: QpControllerConfig):
        K = int(config.max_obstacle_rows)
        self._n, self._m, self._K, self._config = n, m, K, config
        self._nx = n + m
        self.task = slice(0, m)
        self.barriers = slice(m, m + K)
        self.joints = slice(m + K, m + K + n)
        self.torques = slice(m + K + n, m + K + 2 * n)
        rows = m + K + 2 * n
        mask = np.zeros((rows, self._nx), dtype=bool)
        mask[self.task, :n] = True
        mask[self.task, n:] = np.eye(m, dtype=bool)
        mask[self.barriers, :n] = True
        mask[self.joints, :n] = np.eye(n, dtype=bool)
        mask[self.torques, :n] = True
        # Column-major (CSC) order of the pattern's entries.
        cols, rows_ = np.nonzero(mask.T)
        self._A_rows, self._A_cols = rows_, cols
        self._A = np.zeros(mask.shape)
        self._A[self.task, n:] = -np.eye(m)
        self._A[self.joints, :n] = np.eye(n)
        hessian = task_cost_hessian(
            n, m, config.slack_weight, config.posture_weight, config.regularization
        )
        self._P = sp.diags(hessian, format="csc")
        self._l = np.zeros(rows)
        self._u = np.zeros(rows)
        self._q_cost = np.zeros(self._nx)
        self._g = np.zeros(0)
        # OSQP's data of one step: A's values in CSC order, then l and u clipped.
        nnz = rows_.size
        self._osqp_data = np.zeros(nnz + 2 * rows)
        self._osqp_views = np.split(self._osqp_data, [nnz, nnz + rows])
        self._data_written = False

        self._relax_rows = slice(m, rows)
        self._relaxation = LeastViolationQp(n, K, mask[self._relax_rows, :n], config)

        self._warnings = ThrottledWarnings(_log)
        self._solve_ns: list[int] = []
        # The solution's finiteness in one compiled call (a numpy sum costs a
        # microsecond or two), loaded here rather than in the first step.
        self._finite = sum_finite if use_numba() else _sum_finite_numpy
        self._finite(np.zeros(self._nx))
        self.reset()

    def reset(self) -> None:
        """Forgets the OSQP problems, their warm start and the warnings (a new run)."""
        self._osqp: OsqpProblem | None = None
        self._relaxation.reset()
        # The last solution and its duals: the warm start after a failed solve.
        self._x_good: np.ndarray | None = None
        self._y_good: np.ndarray | None = None
        self._failing = 0
        self._data_written = False
        self._warnings.reset()

    def solve_times_us(self) -> np.ndarray:
        """Wall-clock duration of every task-QP ``solve()`` so far [us]."""
        return np.asarray(self._solve_ns, dtype=float) / 1e3

    def clear_solve_times(self) -> None:
        self._solve_ns.clear()

    # The blocks -----------------------------------------------------------
    def set_task(self, jacobian: np.ndarray, rhs: np.ndarray) -> None:
        """Task rows J_e qdd - s = rhs."""
        self._A[self.task, : self._n] = jacobian
        self._l[self.task] = self._u[self.task] = rhs

    def set_posture_cost(self, linear: np.ndarray) -> None:
        """The qdd part of the linear cost term."""
        self._q_cost[: self._n] = linear

    def set_barriers(self, rows: np.ndarray, lower: np.ndarray, g: np.ndarray) -> None:
        """Barrier rows qdd >= lower (k <= K of them; the others are left free).

        ``g`` (k,) weighs the rows in the fallback: the smaller g, the less a
        row gives way.
        """
        k = rows.shape[0]
        block, block_lower = self._A[self.barriers, : self._n], self._l[self.barriers]
        block[:k] = rows
        block_lower[:k] = lower
        block[k:] = 0.0
        block_lower[k:] = -np.inf
        self._u[self.barriers] = np.inf
        self._g = g

    def set_joint_bounds(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """Bounds lower <= qdd <= upper."""
        self._l[self.joints] = lower
        self._u[self.joints] = upper

    def set_torque_rows(self, rows: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """Rows lower <= rows qdd <= upper."""
        self._A[self.torques, : self._n] = rows
        self._l[self.torques], self._u[self.torques] = lower, upper

    def data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The dense A, l, u and linear cost q that the ``set_*`` methods write, as views.

        For a compiled step that writes the blocks in place; it then passes the
        barriers' g with :meth:`set_barrier_weights`.
        """
        return self._A, self._l, self._u, self._q_cost

    def set_barrier_weights(self, g: np.ndarray) -> None:
        """The barriers' g, which weighs them in the fallback (see :meth:`set_barriers`)."""
        self._g = g

    def osqp_data(self) -> tuple[np.ndarray, np.ndarray, float]:
        """A's pattern (2, nnz), the buffer of OSQP's data, and OSQP's infinity.

        For a compiled step that writes, after the blocks, A's values at the
        pattern, then l and u within OSQP's infinity, into the buffer, and
        then calls :meth:`data_written`: the next solve sends them as they are.
        """
        pattern = np.stack([self._A_rows, self._A_cols]).astype(np.int64)
        return pattern, self._osqp_data, float(osqp.constant("OSQP_INFTY"))

    def data_written(self) -> None:
        """The buffer of :meth:`osqp_data` holds this step's data (for the next solve only)."""
        self._data_written = True

    # Solving --------------------------------------------------------------
    def solve(self, t: float) -> QpSolution:
        """Solves the QP of the blocks set, with the fallback on failure.

        Never raises: an exception of OSQP is logged and counts as a failure.

        Args:
            t: simulated time, for the warnings' throttling [s].

        Returns:
            The status and the solution.
        """
        n = self._n
        status, osqp_status, iterations, sol = self._solve()
        qdd, slack = sol[:n], sol[n:]
        if status != ControllerStatus.OK and self._config.infeasible_fallback == "relax_barriers":
            fallback = self._fallback(t)
            if fallback is not None:
                status, qdd, slack = fallback
                if slack is None:  # the task residual of the least-violation qdd
                    slack = self._A[self.task, :n] @ qdd - self._l[self.task]
        if status == ControllerStatus.SOLVER_FAILED:
            name = _osqp_status_name(osqp_status)
            self._warnings.warn("failed", t, "OSQP failed (%s): damped stop", name)
            qdd, slack = np.zeros(n), np.zeros(self._m)
        return QpSolution(status, osqp_status, iterations, qdd, slack)

    def _solve(self, report=True):
        """Runs OSQP on the current data: (status, osqp status, iterations, x).

        ``report=False`` (the fallback's re-solve) neither logs a failure nor
        counts it.
        """
        written, self._data_written = self._data_written, False
        try:
            problem = self._osqp
            if problem is None:
                problem = self._setup()
            elif written:
                Ax, lower, upper = self._osqp_views
                problem.update(q=self._q_cost, lower=lower, upper=upper, Ax=Ax, clipped=True)
            else:
                problem.update(
                    q=self._q_cost,
                    lower=self._l,
                    upper=self._u,
                    Ax=self._A[self._A_rows, self._A_cols],
                )
            start = time.perf_counter_ns()
            osqp_status, iterations, sol, dual = problem.solve()
            if report:  # the fallback's re-solves are not the step's solve time
                self._solve_ns.append(time.perf_counter_ns() - start)
            ok = osqp_status == _SOLVED and self._finite(sol)
        except Exception as error:  # a step must never raise
            _log.warning("OSQP raised %r", error)
            self._osqp = None
            osqp_status, iterations, sol, ok = 0, 0, np.zeros(self._nx), False
        if ok:
            if self._failing and report:
                _log.info("task QP solved again after %d steps it failed", self._failing)
                self._failing = 0
            self._x_good = sol
            self._y_good = dual
            return ControllerStatus.OK, osqp_status, iterations, sol
        if report:
            self._failing += 1
        if self._osqp is not None and self._x_good is not None:
            self._osqp.warm_start(x=self._x_good, y=self._y_good)
        return ControllerStatus.SOLVER_FAILED, osqp_status, iterations, sol

    def _setup(self) -> OsqpProblem:
        A = self._A.copy()
        # Placeholder values in unused barrier rows so that OSQP's scaling
        # treats them like the normalized rows they will hold.
        unused = ~np.isfinite(self._l[self.barriers]) & ~np.isfinite(self._u[self.barriers])
        block = A[self.barriers]
        block[unused, : self._n] = 1.0 / np.sqrt(self._n)
        A[self.barriers] = block
        problem = OsqpProblem(
            self._P,
            self._q_cost.copy(),
            sp.csc_matrix(
                (A[self._A_rows, self._A_cols], (self._A_rows, self._A_cols)), shape=A.shape
            ),
            self._l.copy(),
            self._u.copy(),
            **osqp_settings(self._config),
        )
        # Setup used the placeholders; the real (zero) values go in now.
        problem.update(Ax=self._A[self._A_rows, self._A_cols])
        self._osqp = problem
        return problem

    def _fallback(self, now):
        """Steps (1) and (2) of the fallback at time ``now``: (status, qdd, slack) or None.

        slack is None when step (2) failed and qdd is that of step (1).
        """
        n = self._n
        rows = self._relax_rows
        relaxed = self._relaxation.solve(self._A[rows, :n], self._l[rows], self._u[rows], self._g)
        if relaxed is None:
            return None
        qdd_relax, t = relaxed
        tolerance = self._config.barrier_relax_tolerance
        relaxing = bool(np.max(t, initial=0.0) > tolerance)
        bounds = self._l[self.barriers]
        kept = bounds.copy()
        # t* is only as accurate as the solver, i.e. relative to the size of the
        # bound: lower each bound by that much more, or step (2) is left a
        # sliver OSQP cannot find.
        self._l[self.barriers] = bounds - t - (tolerance + RELATIVE_RELAX_MARGIN * np.abs(bounds))
        status, _, _, sol = self._solve(report=False)
        self._l[self.barriers] = kept
        if status == ControllerStatus.OK:
            qdd, slack = sol[:n], sol[n:]
        else:
            qdd, slack = qdd_relax, None
            self._warnings.warn(
                "resolve",
                now,
                "the task QP failed again within the relaxed barriers: using the "
                "least-violation acceleration, tracking given up for the step",
            )
        if relaxing:
            self._warnings.warn(
                "relaxed",
                now,
                "the obstacle barriers cannot all hold within the joint and torque "
                "limits: relaxed by up to %.3g m/s^2 (BARRIERS_RELAXED)",
                float(t.max()),
            )
            return ControllerStatus.BARRIERS_RELAXED, qdd, slack
        return ControllerStatus.OK, qdd, slack


def _sum_finite_numpy(values: np.ndarray) -> bool:
    """``finite_kernels.sum_finite``'s numpy reference."""
    return math.isfinite(values.sum())


def _osqp_status_name(value: int) -> str:
    known = osqp.SolverStatus._value2member_map_
    return osqp.SolverStatus(value).name if value in known else str(value)
