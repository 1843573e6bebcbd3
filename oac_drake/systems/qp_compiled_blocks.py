"""The QP controller's per-step blocks through the numba kernels, written into the solver."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from oac_drake.core.compiled import qp_kernels
from oac_drake.core.compiled.packed import PackedArrays
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.systems.kernel_inputs import KernelInputs, rows_need_copy

if TYPE_CHECKING:
    from oac_drake.systems.qp_controller import QpController

_qp_blocks = qp_kernels.qp_blocks
_qp_step_blocks = qp_kernels.qp_step_blocks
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
        """The compiled blocks of ``controller``, kernels loaded, or None on the numpy path."""
        if not use_numba():
            return None
        blocks = cls(controller)
        blocks.warm_up(controller)
        return blocks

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
        # The step's constant and scratch arrays in one float and one integer
        # buffer (qp_step_blocks' packed arguments); both paths use the views.
        dynamics = controller._dynamics
        terms, inertias, reflected = dynamics.model_arrays()
        arrays = {
            "terms": terms,
            "inertias": inertias,
            "reflected": reflected,
            "gravity": dynamics.gravity,
            "poses": np.zeros((n + 1, 4, 4)),
            "links": np.zeros((n, 13)),
            "wrenches": np.zeros((n, 6)),
            "mass": np.zeros((n, n)),
            "bias": np.zeros(n),
            "J_e": np.zeros((3, n)),
            "Jdv_e": np.zeros(3),
            "settings": self._settings,
            "gains": gains,
            "limits": limits,
            "period_damping": period_damping,
            "A_tau": np.zeros((n, n)),  # used within the step only
            "h": np.zeros(n),
            "layout": self._layout,
            "sections": sections,
            "pattern": pattern,
        }
        packed = PackedArrays(
            [arrays[name] for name in qp_kernels.STEP_FLOATS],
            [arrays[name] for name in qp_kernels.STEP_INTS],
        )
        views = dict(zip(qp_kernels.STEP_FLOATS + qp_kernels.STEP_INTS, packed.views))
        self._A_tau, self._h = views["A_tau"], views["h"]
        self._prismatic = np.array(controller._arm.prismatic, dtype=bool)
        self._inputs = KernelInputs(self._prismatic.size)
        self._solver_data = (A, lower, upper, linear, values)
        self._packed = (packed.floats, packed.ints, packed.layout)
        # The arguments that stay the same, for one attribute read per step.
        self._fixed = (
            views["layout"], views["settings"], views["gains"], views["limits"],
            views["period_damping"], A, lower, upper, linear, views["sections"],
            views["pattern"], values, self._A_tau, self._h,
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
        if rows_need_copy(active):  # one argument type (see warm_up)
            active = KernelInputs.rows(active)
        # New each step: the step's record keeps them.
        J_c, record = np.empty((k, self._n)), np.empty((4, k))
        _qp_blocks(
            t, q, v, reference, M, bias, J_e, Jdv_e, X, active.jacobian, active.g,
            active.error_rate, active.links, active.obstacle_ids, x, layout, settings, gains,
            limits, period_damping, A, lower, upper, linear, sections, pattern, values, A_tau,
            h, J_c, record,
        )  # fmt: skip
        return self._written(A_tau, h, J_c, record)

    def write_from_chain(self, x, t, q, v, reference, chain, active: ActiveConstraints, k):
        """:meth:`write`, with M, C v - tau_g and the tip's motion computed in the same call.

        What the step does when it has the chain kinematics of its state
        (m = 3): ``ChainDynamics.mass_and_bias``, ``TipMotion.from_chain`` and
        :meth:`write` as one kernel call.

        Args:
            x: the controller's packed state (posture reference, drift memory).
            t: the step's time [s].
            q: joint values, chain order.
            v: joint rates, chain order.
            reference: [X_d; dX_d; ddX_d].
            chain: (chain points (n+1, 3), joint axes (n, 3)) at q.
            active: the active constraints.
            k: the barrier rows used, <= K.
        """
        A, lower, upper, linear, values = self._solver_data
        floats, ints, places = self._packed
        if rows_need_copy(active):  # one argument type (see warm_up)
            active = KernelInputs.rows(active)
        points, axes = chain
        if points.flags.c_contiguous or axes.flags.c_contiguous:
            points, axes = self._inputs.chain(chain)
        J_c, record = np.empty((k, self._n)), np.empty((4, k))  # the step's record keeps them
        _qp_step_blocks(
            t, q, v, reference, points, axes, self._prismatic, active.jacobian, active.g,
            active.error_rate, active.links, active.obstacle_ids, x, A, lower, upper, linear,
            values, floats, ints, places, J_c, record,
        )  # fmt: skip
        return self._written(self._A_tau, self._h, J_c, record)

    def _written(self, A_tau, h, J_c, record) -> QpBlocks:
        """Tells the solver its data are written; the step's :class:`QpBlocks`."""
        g = record[0]  # indexed, not unpacked: unpacking an array costs more
        self._solver.set_barrier_weights(g)
        self._solver.data_written()
        return QpBlocks(A_tau, h, J_c, record[3], record[2], g, record[1])

    def warm_up(self, controller: QpController) -> None:
        """Runs the kernels once per argument type a step gives them, on scratch arrays.

        So numba loads (or compiles) them at construction, not in a control
        step. The step hands them its chain and rows in one type whatever it
        was given (:class:`~oac_drake.systems.kernel_inputs.KernelInputs`);
        a step without the chain (:meth:`write`) takes the tip's motion from
        the plant. The solver is reset afterwards: the first step writes its
        own data.
        """
        n = self._n
        q, reference = np.zeros(n), np.zeros(9)
        chain = (np.zeros((n + 1, 3)), np.zeros((n, 3)))
        active = ActiveConstraints.none(n)
        x = np.zeros(controller._state_size)
        M, bias = controller._dynamics.mass_and_bias(q, q)
        self.write_from_chain(x, 0.0, q, q, reference, chain, active, 0)
        motion = controller._tip_motion.from_plant(controller._context)
        self.write(x, 0.0, q, q, reference, M, bias, *motion, active, 0)
        self._solver.reset()
