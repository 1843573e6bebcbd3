"""The adaptive controller's regular step through the numba kernels, its buffers owned once."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from oac_drake.core.compiled import adaptive_kernels
from oac_drake.core.compiled.packed import PackedArrays
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.systems.adaptive_orientation import tip_rotation
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.kernel_inputs import KernelInputs, rows_need_copy

if TYPE_CHECKING:
    from oac_drake.systems.adaptive_controller import AdaptiveController

_OVERSPEED = float(ControllerStatus.OVERSPEED)
#: ``settings[14]`` of the kernel: whose verdict aborts the task.
_POLICY_CODES = {None: 0.0, "abort": 1.0, "closest": 2.0}
_controller_step = adaptive_kernels.controller_step


class CompiledAdaptiveStep:
    """:func:`~oac_drake.core.compiled.adaptive_kernels.controller_step` with its arrays made once.

    Holds the controller's constant arrays (gains, limits, the posture rows'
    Jacobian) and the scratch of one step; not for concurrent steps from
    several threads.
    """

    @classmethod
    def of(
        cls, controller: AdaptiveController, jacobian_template: np.ndarray
    ) -> CompiledAdaptiveStep | None:
        """The compiled step of ``controller``, or None on the numpy path."""
        if not use_numba():
            return None
        step = cls(controller, jacobian_template)
        step.warm_up(controller._state_size)
        return step

    def __init__(self, controller: AdaptiveController, jacobian_template: np.ndarray):
        """Takes the settled settings of ``controller`` (m = 3 or 6).

        Args:
            controller: the controller, at the end of its constructor.
            jacobian_template: (rows, n) the Jacobian rows that never change
                (the posture rows), zeros elsewhere.
        """
        gains = controller._gains
        rows = jacobian_template.shape[0]
        config = controller._config
        self._prismatic = np.array(controller._arm.prismatic, dtype=bool)
        posture = np.array(controller._posture, dtype=np.int64)
        settings = np.array(
            [
                controller._dt,
                controller._zone,
                float(config.resume_posture_in_place),
                float(gains.h is not None),
                0.0,
                0.0,
                0.0,
                controller._damping_bound,
                controller._lead[0],
                controller._lead[1],
                1.0,  # the rate scale, set per step
                float(controller._governor is not None),
                _OVERSPEED,  # the speed check (the base logs it)
                float(config.damping_step_rows == "all"),
                _POLICY_CODES[config.overload_policy],
                controller._ramp,
                controller._transfer_time,
                0.0,  # whether a transfer starts, set per step
                0.0,  # what is left of it, set per step
            ]
        )
        table = np.ascontiguousarray(controller._table, dtype=float)
        limits = np.array([controller._limits, controller._effort], dtype=float)
        layout = np.array(
            [controller._slices[name].start for name in adaptive_kernels.LAYOUT], dtype=np.int64
        )
        n = self._prismatic.size
        # The model the kernel computes the mass matrix at q from, for the
        # dampers' bound (read only when the bound is set).
        terms, inertias, reflected = controller._mass_at.model_arrays()
        arrays = {
            "settings": settings,
            "table": table,
            "limits": limits,
            "jacobian": jacobian_template,
            "signals": np.zeros((rows, 6)),
            "work": np.zeros((6, rows)),
            "law_work": np.zeros((2, rows, 6)),
            "rotation_work": np.zeros((3, 3, 3)),
            "terms": terms,
            "inertias": inertias,
            "reflected": reflected,
            "poses": np.zeros((n + 1, 4, 4)),
            "links": np.zeros((n, 13)),
            "mass": np.zeros((n, n)),
            "damping_work": np.zeros((n + 3 * rows + 1, max(n, rows))),  # rows >= the posture rows
            "governor_limits": controller._governor_limits,
            "governor_settings": controller._governor_settings,
            "governor_work": np.zeros((n + 3, n)),
            "posture": posture,
            "posture_state": controller._posture_state,
            "layout": layout,
            "slot_rows": np.zeros(max(rows, 1), dtype=np.int64),
            "spans": controller._output_spans,
            "selectors": np.array([controller._q_index, controller._v_index], dtype=np.int64),
            "joints": np.zeros((2, n)),
        }
        # One buffer of each type for the constant and scratch arrays: two
        # arguments for the kernel to unbox, not twenty.
        packed = PackedArrays(
            [arrays[name] for name in adaptive_kernels.PACKED_FLOATS],
            [arrays[name] for name in adaptive_kernels.PACKED_INTS],
        )
        self._packed = (packed.floats, packed.ints, packed.layout)
        self._m = controller._m
        # The full pose reads the tip's rotation from the plant, as the numpy path does.
        self._arm, self._context = controller._arm, controller._context
        self._no_rotation = np.eye(3)  # a position task reads none
        self._no_kinds = np.zeros(0, dtype=np.int64)  # every row an obstacle row
        self._inputs = KernelInputs(self._prismatic.size)

    def warm_up(self, state_size: int) -> None:
        """Runs the kernel once, on scratch arrays: numba loads (or compiles) it here.

        Not in a control step. A step hands the kernel one argument type
        whatever it was given (:class:`~oac_drake.systems.kernel_inputs.KernelInputs`),
        so one call covers them all.
        """
        n = self._prismatic.size
        chain = (np.zeros((n + 1, 3)), np.zeros((n, 3)))
        rows = ActiveConstraints.none(n)
        self.step(np.zeros(state_size), 0.0, np.zeros(2 * n), np.zeros(3 * self._m), rows, chain)

    def step(
        self,
        x: np.ndarray,
        t: float,
        state: np.ndarray,
        reference: np.ndarray,
        active: ActiveConstraints,
        chain: tuple[np.ndarray, np.ndarray],
    ) -> int:
        """One step into the packed state ``x``: its decisions, slots, torque, reports, integrals.

        Returns ``finite_kernels``' STEPPED, NONFINITE_INPUT (the state, the
        reference or a row is not finite) or NONFINITE_OUTPUT (an output span
        of ``x`` is not), the base controller's FAULT checks; or
        ``adaptive_kernels``' LATCHED (the task was aborted before) or ABORTS
        (these rows abort it), for the controller's hold to take over.
        Nothing is written for NONFINITE_INPUT, LATCHED and ABORTS.

        Args:
            x: the packed state, written in place.
            t: the step's time [s].
            state: the arm's [q; v], plant order.
            reference: [X_d; dX_d; ddX_d].
            active: the active constraints.
            chain: (chain points, joint axes) of the state.
        """
        # One argument type whatever the step is given (see warm_up).
        if rows_need_copy(active):
            active = KernelInputs.rows(active)
        kinds = self._no_kinds if active.kinds is None else active.kinds
        points, axes = chain
        if points.flags.c_contiguous or axes.flags.c_contiguous:
            points, axes = self._inputs.chain(chain)
        floats, ints, places = self._packed
        return _controller_step(
            points,
            axes,
            self._prismatic,
            reference,
            tip_rotation(self._arm, self._context, state) if self._m == 6 else self._no_rotation,
            state,
            active.links,
            active.obstacle_ids,
            active.g,  # the kernels read the first c rows
            active.error,
            active.error_rate,
            active.jacobian,
            active.points,
            kinds,
            active.count,
            active.violated,
            active.aborted,
            active.overloaded,
            active.chain_ends,
            t,
            x,
            floats,
            ints,
            places,
        )
