"""The QP controller's per-step blocks through the numba kernels, written into the solver."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from oac_drake.core.compiled import qp_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import ActiveConstraints

if TYPE_CHECKING:
    from oac_drake.systems.qp_controller import QpController

_qp_blocks = qp_kernels.qp_blocks
#: The packed state's slices that :func:`~oac_drake.core.compiled.qp_kernels.qp_blocks` reads
#: and writes, in the order of its ``layout``.
_LAYOUT = ("posture_ref", "memory_time", "memory_keys", "memory_jacobian", "memory_b")


class QpBlocks(NamedTuple):
    """What the step needs after the blocks are written (the torque map, the barrier record).

    Attributes:
        A_tau: (n, n) torque map M + dt D.
        h: (n,) torque offset.
        J_c: (k, n) the barrier rows' Jacobians.
        bound: (k,) the unscaled bounds of J_c qdd.
        drift: (k,) the drift estimates.
        g: (k,) the rows' g.
        g_dot: (k,) their rates.
    """

    A_tau: np.ndarray
    h: np.ndarray
    J_c: np.ndarray
    bound: np.ndarray
    drift: np.ndarray
    g: np.ndarray
    g_dot: np.ndarray


class CompiledQpBlocks:
    """Writes the posture cost, task, barrier, joint and torque blocks with the numba kernels.

    The same data as the numpy functions of core.qp_rows and
    core.barrier_drift through ``BarrierQpSolver.set_*``; the per-step
    arrays that outlive the step (the record's) are new, the rest is owned
    scratch.
    """

    @classmethod
    def of(cls, controller: QpController) -> CompiledQpBlocks | None:
        """The compiled blocks of ``controller``, or None on the numpy path."""
        return cls(controller) if use_numba() else None

    def __init__(self, controller: QpController):
        """Takes the controller's settled limits, gains and the solver's data views.

        Args:
            controller: the controller, at the end of its constructor.
        """
        c = controller._config
        n, K, slices = controller._n, controller._K, controller._slices
        self._n, self._K = n, K
        self._solver = solver = controller._qp
        A, lower, upper, linear = solver.data()
        pattern, values, infinity = solver.osqp_data()
        self._layout = np.array([slices[name].start for name in _LAYOUT], dtype=np.int64)
        self._settings = np.array(
            [
                c.posture_weight,
                c.task_kp,
                c.task_kd,
                c.barrier_k0,
                c.barrier_k1,
                c.position_horizon,
                c.velocity_horizon,
                controller._max_gap,
                infinity,
            ],
            dtype=float,
        )
        gains = np.array([controller._post_kp, controller._post_kd], dtype=float)
        limits = np.vstack(
            [controller._q_limits, controller._v_limits, controller._damping,
             controller._effort_limits]
        ).astype(float)  # fmt: skip
        sections = np.array(
            [solver.barriers.start, solver.joints.start, solver.torques.start], dtype=np.int64
        )
        period_damping = np.ascontiguousarray(controller._dt_damping, dtype=float)
        self._A_tau, self._h = np.empty((n, n)), np.empty(n)  # used within the step only
        # The arguments that stay the same, for one attribute read per step.
        self._fixed = (
            self._layout, self._settings, gains, limits, period_damping, A, lower, upper,
            linear, sections, pattern, values, self._A_tau, self._h,
        )  # fmt: skip

    def write(self, x, t, q, v, reference, M, bias, J_e, Jdv_e, X, active: ActiveConstraints, k):
        """Writes every block of the step's QP into the solver; returns the :class:`QpBlocks`.

        Args:
            x: the controller's packed state (posture reference, drift memory).
            t: the step's time [s].
            q: joint values, chain order.
            v: joint rates, chain order.
            reference: [X_d; dX_d; ddX_d].
            M: (n, n) mass matrix, chain order.
            bias: (n,) C v - tau_g, chain order.
            J_e: (3, n) the tip's translational Jacobian.
            Jdv_e: (3,) its bias acceleration.
            X: (3,) the tip's position.
            active: the active constraints.
            k: the barrier rows used, <= K.
        """
        (
            layout, settings, gains, limits, period_damping, A, lower, upper, linear, sections,
            pattern, values, A_tau, h,
        ) = self._fixed  # fmt: skip
        # New each step: the step's record keeps them.
        J_c, record = np.empty((k, self._n)), np.empty((4, k))
        _qp_blocks(
            t, q, v, reference, M, bias, J_e, Jdv_e, X, active.jacobian, active.g,
            active.error_rate, active.links, active.obstacle_ids, x, layout, settings, gains,
            limits, period_damping, A, lower, upper, linear, sections, pattern, values, A_tau,
            h, J_c, record,
        )  # fmt: skip
        g = record[0]  # indexed, not unpacked: unpacking an array costs more
        self._solver.set_barrier_weights(g)
        self._solver.data_written()
        return QpBlocks(A_tau, h, J_c, record[3], record[2], g, record[1])
