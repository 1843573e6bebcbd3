"""The blocks of the obstacle QP, each computed alone from numpy data.

The QP of :class:`~oac_drake.systems.qp_controller.QpController` is in
z = [qdd (n); s (m)]. Each function here returns one block of its cost or of
its rows; the solver stacks them. Arrays are in the arm's chain order, and
two-sided limits are (2, n) arrays: row 0 the lower, row 1 the upper limit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Barrier rows whose Jacobian norm is below this cannot be influenced by the
#: joints at this instant; they are left out of the QP for the step.
MIN_ROW_NORM = 1e-9


class BarrierRows(NamedTuple):
    """The barrier rows of one step: rows qdd >= lower, one per pair.

    Attributes:
        rows: (k, n) J_c scaled to unit row norm; zero where a row is unusable.
        lower: (k,) the scaled bounds; -inf where a row is unusable.
        bound: (k,) the unscaled bound of J_c qdd, -k1 gdot - k0 g - drift.
    """

    rows: np.ndarray
    lower: np.ndarray
    bound: np.ndarray


def task_cost_hessian(
    n: int, m: int, slack_weight: float, posture_weight: float, regularization: float
) -> np.ndarray:
    """The diagonal of P for w_s ||s||^2 + w_p ||qdd - a_p||^2 + w_r ||qdd||^2.

    Args:
        n: number of joints.
        m: task dimension.
        slack_weight: w_s.
        posture_weight: w_p.
        regularization: w_r.

    Returns:
        (n + m,) the Hessian's diagonal (OSQP's cost is z^T P z / 2 + q^T z).
    """
    return np.concatenate(
        [np.full(n, 2.0 * (posture_weight + regularization)), np.full(m, 2.0 * slack_weight)]
    )


def posture_cost(
    q: np.ndarray,
    v: np.ndarray,
    posture_reference: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    weight: float,
) -> np.ndarray:
    """The qdd part of the linear cost term of w_p ||qdd - a_p||^2.

    a_p = kp (q_0 - q) - kd v pulls the redundant motion towards q_0.

    Args:
        q: (n,) joint positions.
        v: (n,) joint velocities.
        posture_reference: (n,) q_0.
        kp: (n,) posture stiffness [1/s^2].
        kd: (n,) posture damping [1/s].
        weight: w_p.

    Returns:
        (n,) -2 w_p a_p.
    """
    a_posture = kp * (posture_reference - q) - kd * v
    return -2.0 * weight * a_posture


def task_rows(
    jacobian: np.ndarray,
    bias_acceleration: np.ndarray,
    position: np.ndarray,
    v: np.ndarray,
    reference: np.ndarray,
    kp: float,
    kd: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The task equality J_e qdd - s = a_task - Jdot_e v.

    a_task = ddX_d + kd (dX_d - J_e v) + kp (X_d - X).

    Args:
        jacobian: (m, n) J_e of the tracked point.
        bias_acceleration: (m,) Jdot_e v.
        position: (m,) X.
        v: (n,) joint velocities.
        reference: (3m,) [X_d; dX_d; ddX_d].
        kp: task stiffness [1/s^2].
        kd: task damping [1/s].

    Returns:
        (J_e, right-hand side (m,)); the slack's columns are -I.
    """
    m = jacobian.shape[0]
    X_d, dX_d, ddX_d = reference[:m], reference[m : 2 * m], reference[2 * m :]
    a_task = ddX_d + kd * (dX_d - jacobian @ v) + kp * (X_d - position)
    return jacobian, a_task - bias_acceleration


def barrier_rows(
    jacobian: np.ndarray,
    g: np.ndarray,
    g_dot: np.ndarray,
    drift: np.ndarray,
    k0: float,
    k1: float,
) -> BarrierRows:
    """Rows keeping gdd + k1 gdot + k0 g >= 0 for each pair.

    With gdd = J_c qdd + drift, the barrier is J_c qdd >= -k1 gdot - k0 g -
    drift. Rows are scaled to unit norm; a row with a non-finite bound or a
    Jacobian norm below :data:`MIN_ROW_NORM` is left out (zero, bound -inf).

    Args:
        jacobian: (k, n) J_c, the rows of gdot = J_c v - u^T dX_o.
        g: (k,) constraint values [m].
        g_dot: (k,) their rates [m/s].
        drift: (k,) gdd - J_c qdd [m/s^2].
        k0: barrier stiffness [1/s^2].
        k1: barrier damping [1/s].

    Returns:
        The scaled rows, their bounds and the unscaled bounds.
    """
    bound = -k1 * g_dot - k0 * g - drift
    if not bound.shape[0]:
        return BarrierRows(jacobian, bound, bound)
    norms = np.sqrt(np.add.reduce(jacobian * jacobian, axis=1))
    usable = np.isfinite(bound) & (norms > MIN_ROW_NORM)
    scale = np.where(usable, 1.0 / np.where(usable, norms, 1.0), 0.0)
    lower = np.where(usable, bound * scale, -np.inf)
    return BarrierRows(jacobian * scale[:, None], lower, bound)


def joint_limit_bounds(
    q: np.ndarray,
    v: np.ndarray,
    position_limits: np.ndarray,
    velocity_limits: np.ndarray,
    position_horizon: float,
    velocity_horizon: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on qdd keeping the joints within their limits over short horizons.

    qdd keeps q + v T_p + qdd T_p^2 / 2 within the position limits and
    v + qdd T_v within the velocity limits; where the two contradict, the
    position bound alone is kept (it is the harder limit).

    Args:
        q: (n,) joint positions.
        v: (n,) joint velocities.
        position_limits: (2, n) lower and upper position limits [rad].
        velocity_limits: (2, n) lower and upper velocity limits [rad/s].
        position_horizon: T_p [s].
        velocity_horizon: T_v [s].

    Returns:
        (lower, upper), each (n,): the bounds of qdd (rows: the identity).
    """
    position = (position_limits - q - v * position_horizon) * (2.0 / position_horizon**2)
    velocity = (velocity_limits - v) * (1.0 / velocity_horizon)
    upper = np.minimum(position[1], velocity[1])
    lower = np.maximum(position[0], velocity[0])
    contradict = lower > upper
    return np.where(contradict, position[0], lower), np.where(contradict, position[1], upper)


def torque_model(
    mass_matrix: np.ndarray,
    bias: np.ndarray,
    v: np.ndarray,
    damping: np.ndarray,
    period_damping: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Torque map tau = A_tau qdd + h, with the joints' damping implicit as in the discrete plant.

    Args:
        mass_matrix: (n, n) M(q).
        bias: (n,) C(q, v) v - tau_g(q).
        v: (n,) joint velocities.
        damping: (n,) viscous damping D of the joints [N m s/rad].
        period_damping: (n, n) dt diag(D).

    Returns:
        (A_tau = M + dt D (n, n), h = bias + D v (n,)).
    """
    return mass_matrix + period_damping, bias + damping * v


def torque_limit_rows(
    torque_matrix: np.ndarray, torque_offset: np.ndarray, effort_limits: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows keeping tau = A_tau qdd + h within the effort limits, scaled to unit norm.

    Args:
        torque_matrix: (n, n) A_tau.
        torque_offset: (n,) h.
        effort_limits: (2, n) lower and upper torque limits [N m].

    Returns:
        (rows (n, n), lower (n,), upper (n,)).
    """
    scale = 1.0 / np.sqrt(np.add.reduce(torque_matrix * torque_matrix, axis=1))
    lower, upper = (effort_limits - torque_offset) * scale
    return torque_matrix * scale[:, None], lower, upper
