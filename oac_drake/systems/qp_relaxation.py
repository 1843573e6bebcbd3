"""The least barrier violation the joint and torque limits allow: step (1) of the QP's fallback."""

from __future__ import annotations

import logging

import numpy as np
import osqp
import scipy.sparse as sp

from oac_drake.systems.osqp_problem import OsqpProblem
from oac_drake.systems.qp_config import QpControllerConfig, osqp_settings

_log = logging.getLogger(__name__)

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


class LeastViolationQp:
    """min sum_i w_i t_i^2 (+ a tiny ||qdd||^2) s.t. the barrier rows with +t_i, the other rows.

    z = [qdd (n), t (K)]. The weights w_i = exp(-g_i / L), clipped to
    e^-7..e^7 (L: ``config.barrier_relax_length``): a pair deeper in its SOI,
    nearer contact, gives way least. The problem is feasible whenever the
    joint-limit and torque rows are, and t* is the least relaxation of the
    barriers they allow. OSQP is set up at the first solve, then updated.

    Args:
        n: number of joints.
        K: number of barrier rows.
        pattern: (K + 2n, n) bool, the nonzero pattern of the rows in qdd:
            K barrier rows first, then the joint-limit and torque rows.
        config: the relaxation length and OSQP settings.
    """

    def __init__(self, n: int, K: int, pattern: np.ndarray, config: QpControllerConfig):
        self._n, self._K, self._config = n, K, config
        mask = np.zeros((K + 2 * n, n + K), dtype=bool)
        mask[:, :n] = pattern
        mask[:K, n:] = np.eye(K, dtype=bool)
        cols, rows = np.nonzero(mask.T)  # column-major (CSC) order of the entries
        self._rows, self._cols = rows, cols
        self._R = np.zeros(mask.shape)
        self._R[:K, n:] = np.eye(K)
        self._P = sp.diags(np.concatenate([np.full(n, 2.0e-8), np.full(K, 2.0)]), format="csc")
        self._Px = self._P.data.copy()
        self._osqp: OsqpProblem | None = None

    def reset(self) -> None:
        """Forgets the OSQP problem and its warm start (a new run)."""
        self._osqp = None

    def solve(
        self, rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, g: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The least-violation accelerations and relaxations.

        Never raises: an exception of OSQP is logged and counts as a failure.

        Args:
            rows: (K + 2n, n) the rows in qdd (barriers scaled to unit norm).
            lower: (K + 2n,) their lower bounds.
            upper: (K + 2n,) their upper bounds.
            g: (k,) constraint values of the first k barrier rows (k <= K);
                the other barrier rows weigh 1.

        Returns:
            (qdd (n,), t (K,) >= 0), or None if OSQP did not solve it.
        """
        n, K, R = self._n, self._K, self._R
        R[:, :n] = rows
        values = R[self._rows, self._cols]
        try:
            if self._osqp is None:
                self._osqp = OsqpProblem(
                    self._P,
                    np.zeros(n + K),
                    sp.csc_matrix((values, (self._rows, self._cols)), shape=R.shape),
                    lower.copy(),
                    upper.copy(),
                    **osqp_settings(self._config, relaxation=True),
                )
            else:
                self._osqp.update(lower=lower, upper=upper, Ax=values)
            # Deeper pairs are nearer contact: they give way least.
            depth = np.clip(-g / self._config.barrier_relax_length, -7.0, 7.0)
            self._Px[n:] = 2.0
            self._Px[n : n + g.size] = 2.0 * np.exp(depth)
            self._osqp.update(Px=self._Px)
            status, _, z, _ = self._osqp.solve()
            ok = status == _SOLVED and np.isfinite(z).all()
        except Exception as error:  # a step must never raise
            _log.warning("OSQP raised %r in the barrier relaxation", error)
            self._osqp, ok = None, False
        if not ok:
            if self._osqp is not None:  # do not warm-start from diverged iterates
                self._osqp.warm_start(x=np.zeros(n + K), y=np.zeros(R.shape[0]))
            return None
        return z[:n], np.maximum(z[n:], 0.0)
