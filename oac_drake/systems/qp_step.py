"""What one step of the QP obstacle controller computed, for diagnostics and tests."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class QpStep(NamedTuple):
    """What one control step computed (diagnostics, chain order).

    Attributes:
        time: context time of the step [s].
        status: the ControllerStatus code reported.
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
