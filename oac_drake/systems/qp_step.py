"""What one step of the QP obstacle controller computed, for diagnostics and tests."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.systems.controller_status import ControllerStatus

_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


class QpStep(NamedTuple):
    """What one control step computed (diagnostics, chain order).

    Attributes:
        time: context time of the step [s].
        status: the ControllerStatus code of the step's own outcome. The
            status port may say OVERSPEED in place of its OK: the base's
            speed report comes after the step.
        osqp_status: OSQP's status value (0 if OSQP did not run).
        iterations: OSQP iterations.
        qdd: (n,) joint accelerations of the solution (zeros on failure).
        slack: (3,) task slack s [m/s^2].
        torque: (n,) torque output (after clipping) [N m].
        barrier_jacobian: (c, n) J_c of the barrier rows used.
        barrier_lower: (c,) lower bounds of J_c qdd.
        barrier_drift: (c,) estimate of d(J_c)/dt v - d(u^T dX_o)/dt.
        g: (c,) constraint values of the rows.
        g_dot: (c,) their rates.
    """

    time: float
    status: int
    osqp_status: int
    iterations: int
    qdd: np.ndarray
    slack: np.ndarray
    torque: np.ndarray
    barrier_jacobian: np.ndarray
    barrier_lower: np.ndarray
    barrier_drift: np.ndarray
    g: np.ndarray
    g_dot: np.ndarray

    @classmethod
    def held(cls, t: float, torque: np.ndarray, no_rows: np.ndarray) -> QpStep:
        """The record of a FAULT step: the damped stop ``torque``, no QP solved.

        Args:
            t: context time [s].
            torque: (n,) the damped stop's torques [N m].
            no_rows: a (0, n) array for the barrier Jacobian.

        Returns:
            The record, status FAULT, zero qdd and slack, no barrier rows.
        """
        n = torque.shape[0]
        empty = _EMPTY
        return cls(
            float(t), int(ControllerStatus.FAULT), 0, 0, np.zeros(n), np.zeros(3), torque,
            no_rows, empty, empty, empty, empty,
        )  # fmt: skip
