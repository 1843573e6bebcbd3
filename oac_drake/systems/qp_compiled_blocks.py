"""The QP controller's per-step blocks through the numba kernels, written into the solver."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from oac_drake.core.compiled import qp_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.obstacles import MAX_LINKS

if TYPE_CHECKING:
    from oac_drake.systems.qp_controller import QpController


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
        self._n, self._K, self._slices = controller._n, controller._K, controller._slices
        self._solver = controller._qp
        self._A, self._l, self._u, self._q_cost = controller._qp.data()
        self._task, self._barriers = controller._qp.task, controller._qp.barriers
        self._joints, self._torques = controller._qp.joints, controller._qp.torques
        self._config = c
        self._post_kp, self._post_kd = controller._post_kp, controller._post_kd
        self._q_limits, self._v_limits = controller._q_limits, controller._v_limits
        self._damping, self._dt_damping = controller._damping, controller._dt_damping
        self._effort_limits = controller._effort_limits
        self._max_gap = controller._max_gap
        n = self._n
        self._A_tau, self._h = np.empty((n, n)), np.empty(n)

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
        s, c, K, n = self._slices, self._config, self._K, self._n
        qp_kernels.posture_block(
            q, v, x[s["posture_ref"]], self._post_kp, self._post_kd, c.posture_weight,
            self._q_cost,
        )  # fmt: skip
        task = self._task
        qp_kernels.task_block(
            J_e, Jdv_e, X, v, reference, c.task_kp, c.task_kd, self._A, self._l[task], self._u[task]
        )
        J_c = np.array(active.jacobian[:k], float)
        g = np.array(active.g[:k], float)
        g_dot = -np.array(active.error_rate[:k], float)
        keys = active.obstacle_ids[:k] * float(MAX_LINKS) + (active.links[:k] + 1.0)
        drift, bound = np.empty(k), np.empty(k)
        memory_time = x[s["memory_time"]]
        qp_kernels.barrier_drift(
            keys, J_c, g_dot, v, x[s["memory_keys"]], x[s["memory_jacobian"]].reshape(K, n),
            x[s["memory_b"]], t - memory_time[0], self._max_gap, drift,
        )  # fmt: skip
        if not t - memory_time[0] == 0.0:
            memory_time[0] = t
        barriers = self._barriers
        qp_kernels.barrier_block(
            J_c, g, g_dot, drift, c.barrier_k0, c.barrier_k1, self._A, self._l[barriers],
            self._u[barriers], barriers.start, bound,
        )  # fmt: skip
        self._solver.set_barrier_weights(g)
        joints = self._joints
        qp_kernels.joint_bounds(
            q, v, self._q_limits, self._v_limits, c.position_horizon, c.velocity_horizon,
            self._l[joints], self._u[joints],
        )  # fmt: skip
        torques = self._torques
        A_tau, h = self._A_tau, self._h  # used within the step only
        qp_kernels.torque_block(
            M, self._dt_damping, bias, self._damping, v, self._effort_limits, self._A,
            self._l[torques], self._u[torques], torques.start, A_tau, h,
        )  # fmt: skip
        return QpBlocks(A_tau, h, J_c, bound, drift, g, g_dot)
