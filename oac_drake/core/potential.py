"""Null-space repulsive velocities (Maciejewski and Klein, 1985): the classic baseline.

A kinematic (velocity-level) redundancy resolution. With the end-effector
position task x = f(theta) (m = 3), its Jacobian J_e (m x n), and the pairs
reported by the obstacle constraint system (the same critical points and
J_c = u^T J_x,c as the method, eqs. 17-24 in docs/method.md), the joint velocity command is

    xdot_e = dX_d + K_p (X_d - X)                               task velocity
    qdot_1 = J_e^+ xdot_e + N_e K_c (q_0 - q)                   task + centering
    qdot   = qdot_1 + (W A)^+ W^2 (xdot_o - J_o qdot_1)         obstacle term
    A      = J_o N_e,      N_e = I - J_e^+ J_e

(Maciejewski and Klein, "Obstacle avoidance for kinematically redundant
manipulators in dynamically varying environments", IJRR 4(3), 1985:
qdot = J_e^+ xdot_e + alpha_h [J_o N_e]^+ (alpha_o xdot_o - J_o J_e^+ xdot_e)),
where, for each of the c pairs (row i of J_o = J_c, the critical point's
velocity along the normal u_i per unit joint rate):

- ``alpha_h,i`` in [0, 1] (W = diag(alpha_h)) is the homogeneous-term gain: 0
  at the influence distance g = d_i, 1 from g = g_full on (a C^1 smoothstep);
- ``xdot_o,i = alpha_o(g_i) + max(0, u_i^T dX_o,i)`` is the requested speed of
  the critical point along u_i: the repulsion speed
  alpha_o(g) = v_0 ((d_i - g) / d_i)^p (zero for g >= d_i, capped at v_max),
  plus the obstacle's approach speed so that a moving obstacle is outrun
  (gdot = alpha_o) rather than only a static one;
- the rows are stacked. For one pair the term reduces to the paper's
  alpha_h [J_o N_e]^+ (xdot_o - J_o qdot_1): the critical point's normal speed
  becomes (1 - alpha_h) J_o qdot_1 + alpha_h xdot_o, exactly xdot_o once
  alpha_h = 1. For several pairs, row i asks for that blend and is weighted
  by alpha_h,i in the least-squares solve: while the rows are compatible each
  gets its blend, when they conflict (more pairs than the r = n - m spare
  degrees of freedom can serve) the closest dominate, and a pair fades in
  continuously as it crosses the influence distance.

Priorities: the task first; the obstacle term acts in the task's null space
(A's row space lies in the range of N_e), so it does not disturb the task; the
joint-centering term toward the initial posture q_0 comes last (it is part of
qdot_1, whose normal components the obstacle term overrides where alpha_h = 1).

Damped pseudo-inverses. Both inverses use damping per singular value (in
the spirit of the numerical filtering of Maciejewski and Klein, 1988): with
A = U S V^T,

    A^+ = V diag(s / (s^2 + lambda(s)^2)) U^T,
    lambda(s)^2 = lambda^2 (1 - (s / eps)^2) for s < eps, 0 otherwise,

so A^+ is the exact pseudo-inverse away from singularities (s >= eps) and
bounded near them; with lambda = eps (the defaults) s / (s^2 + lambda(s)^2)
is s / eps^2 below eps, and ||A^+ y|| <= ||y|| / eps. N_e is built from the
same damped J_e^+, so J_e N_e = 0 wherever J_e's singular values exceed eps.

Joint limits (joint clamping, in the spirit of the saturation-in-the-null-
space scheme). Each joint has velocity bounds lo <= qdot <= hi: its velocity
limit, tightened near a position limit to k_l (q_max - margin - q) (and the
mirror bound below), so that a joint slows down as it approaches its limit
(a velocity-level controller that ignores position limits winds its
integrated command up against the stop). If the command violates a bound, the
most violating free joint is fixed at that bound, its column is removed from
J_e and from the null-space projector (its fixed rate enters the task and
obstacle right-hand sides), and the command is solved again with the
remaining joints; at most ``max_clamped`` joints are fixed this way, so the
task and obstacle terms are kept when the other joints can still realize them.
A final clip to [lo, hi] guarantees the bounds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.errors import InvalidInputError


class RepulsionParameters(NamedTuple):
    """Shape of the repulsion: alpha_h(g) and alpha_o(g).

    Attributes:
        influence_distance: d_i [m]; pairs with g >= d_i feel nothing.
        full_gain_distance: g_full [m] (< d_i) from which alpha_h = 1.
        speed: v_0 [m/s], the repulsion speed alpha_o at g = 0 (the SOI).
        exponent: p of alpha_o = v_0 ((d_i - g) / d_i)^p.
        max_speed: cap v_max of alpha_o [m/s].
    """

    influence_distance: float = 0.08
    full_gain_distance: float = 0.0
    speed: float = 0.15
    exponent: float = 2.0
    max_speed: float = 0.5


class PotentialCommand(NamedTuple):
    """One evaluation of the velocity command (chain order).

    Attributes:
        velocity: (n,) the command qdot, within the bounds.
        unclipped: (n,) qdot of the last solve, before the final clip.
        task_velocity: (m,) xdot_e = dX_d + K_p (X_d - X).
        task_term: (n,) J_e^+ xdot_e (with clamped joints: their fixed rates plus
            J_e,free^+ (xdot_e - J_e qdot_fixed)).
        centering_term: (n,) N_e K_c (q_0 - q).
        obstacle_term: (n,) (W A)^+ W^2 (xdot_o - J_o qdot_1).
        alpha_h: (c,) homogeneous-term gains.
        alpha_o: (c,) repulsion speeds [m/s].
        target: (c,) requested normal speeds xdot_o of the critical points.
        clamped: (n,) bool, joints fixed at a bound by joint clamping.
        task_singular_values: (m,) singular values of J_e (free columns).
    """

    velocity: np.ndarray
    unclipped: np.ndarray
    task_velocity: np.ndarray
    task_term: np.ndarray
    centering_term: np.ndarray
    obstacle_term: np.ndarray
    alpha_h: np.ndarray
    alpha_o: np.ndarray
    target: np.ndarray
    clamped: np.ndarray
    task_singular_values: np.ndarray


def check_repulsion(params: RepulsionParameters) -> RepulsionParameters:
    """Returns ``params`` if its values are usable, else raises InvalidInputError."""
    d, g_full = params.influence_distance, params.full_gain_distance
    values = np.array(params, dtype=float)
    if not np.isfinite(values).all():
        raise InvalidInputError(f"repulsion parameters must be finite; got {params}")
    if not d > 0:
        raise InvalidInputError(f"influence_distance must be > 0; got {d}")
    if not g_full < d:
        raise InvalidInputError(
            f"full_gain_distance must be below influence_distance ({d}); got {g_full}"
        )
    if params.speed < 0 or params.max_speed < 0 or params.exponent <= 0:
        raise InvalidInputError(f"speed and max_speed must be >= 0 and exponent > 0; got {params}")
    return params


def repulsion_gains(g: np.ndarray, params: RepulsionParameters) -> tuple[np.ndarray, np.ndarray]:
    """alpha_h(g) and alpha_o(g) of each pair.

    alpha_h = s^2 (3 - 2 s), s = clip((d_i - g) / (d_i - g_full), 0, 1);
    alpha_o = min(v_0 max(0, (d_i - g) / d_i)^p, v_max).
    Both are zero for g >= d_i and non-increasing in g.
    """
    g = np.asarray(g, dtype=float)
    d = params.influence_distance
    depth = np.maximum(d - g, 0.0)
    s = np.minimum(depth / (d - params.full_gain_distance), 1.0)
    alpha_h = s * s * (3.0 - 2.0 * s)
    alpha_o = np.minimum(params.speed * (depth / d) ** params.exponent, params.max_speed)
    return alpha_h, alpha_o


def damped_pinv(A: np.ndarray, epsilon: float, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """Damped pseudo-inverse of A (rows x n), damping per singular value.

    A^+ = V diag(s / (s^2 + lambda(s)^2)) U^T with
    lambda(s)^2 = damping^2 (1 - (s / epsilon)^2) for s < epsilon, else 0.

    Returns:
        (n, rows) the damped inverse, and the singular values s.
    """
    rows, n = A.shape
    if rows == 0:
        return np.zeros((n, 0)), np.zeros(0)
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    lam2 = damping * damping * np.maximum(1.0 - (s / epsilon) ** 2, 0.0) if epsilon > 0 else 0.0
    denominator = s * s + lam2
    inverse = np.divide(s, denominator, out=np.zeros_like(s), where=denominator > 0)
    return (Vt.T * inverse) @ U.T, s


def joint_velocity_bounds(
    q: np.ndarray,
    lower_limits: np.ndarray,
    upper_limits: np.ndarray,
    velocity_limits: np.ndarray,
    limit_gain: float = 5.0,
    margin: float = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint velocity bounds (lo, hi) from velocity and position limits.

    hi = k_l (q_max - margin - q), lo = k_l (q_min + margin - q), each clipped
    to [-v_max, v_max]; hi >= lo is kept (a joint past its margin gets a bound
    that returns it, at most at its velocity limit).

    Raises:
        InvalidInputError: ``limit_gain`` is not > 0 (with an infinite limit,
            0 would make a 0 * inf bound).
    """
    if not limit_gain > 0.0:
        raise InvalidInputError(f"limit_gain must be > 0; got {limit_gain}")
    hi = np.clip(limit_gain * (upper_limits - margin - q), -velocity_limits, velocity_limits)
    lo = np.clip(limit_gain * (lower_limits + margin - q), -velocity_limits, velocity_limits)
    return np.minimum(lo, hi), np.maximum(lo, hi)


def potential_velocity(
    J_e: np.ndarray,
    position_error: np.ndarray,
    reference_velocity: np.ndarray,
    J_o: np.ndarray,
    g: np.ndarray,
    obstacle_normal_speed: np.ndarray,
    q: np.ndarray,
    q_center: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: RepulsionParameters,
    task_gain: float | np.ndarray = 20.0,
    centering_gain: float | np.ndarray = 1.0,
    task_epsilon: float = 0.05,
    task_damping: float = 0.05,
    obstacle_epsilon: float = 0.05,
    obstacle_damping: float = 0.05,
    max_clamped: int = 4,
) -> PotentialCommand:
    """The joint velocity command of the module docstring (all arrays chain order).

    Args:
        J_e: (m, n) end-effector Jacobian.
        position_error: (m,) X_d - X.
        reference_velocity: (m,) dX_d.
        J_o: (c, n) J_c = u^T J_x,c of each pair (normal velocity per joint rate).
        g: (c,) constraint values d_c - r_o of the pairs.
        obstacle_normal_speed: (c,) u^T dX_o of each pair's obstacle (positive:
            the obstacle moves toward the critical point).
        q: (n,) joint positions.
        q_center: (n,) centering target q_0.
        lower: (n,) joint velocity lower bounds (see
            :func:`joint_velocity_bounds`; -inf for none).
        upper: (n,) joint velocity upper bounds (inf for none).
        params: the repulsion shape.
        task_gain: K_p [1/s] (scalar or (m,)).
        centering_gain: K_c [1/s] (scalar or (n,)).
        task_epsilon: eps of J_e^+ [m/rad].
        task_damping: lambda of J_e^+ [m/rad].
        obstacle_epsilon: eps of (W A)^+ [m/rad].
        obstacle_damping: lambda of (W A)^+ [m/rad].
        max_clamped: at most this many joints are fixed by joint clamping.
    """
    n = J_e.shape[1]
    xdot_e = reference_velocity + task_gain * position_error
    alpha_h, alpha_o = repulsion_gains(g, params)
    target = alpha_o + np.maximum(obstacle_normal_speed, 0.0)
    weights = alpha_h[:, None]
    weights_sq = alpha_h * alpha_h
    centering = centering_gain * (q_center - q)
    free = np.ones(n, dtype=bool)
    fixed = np.zeros(n)
    for clamps in range(max_clamped + 1):
        # The hierarchy with the clamped columns removed.
        J_free = J_e * free
        J_pinv, s_e = damped_pinv(J_free, task_epsilon, task_damping)
        N = np.diag(free.astype(float)) - J_pinv @ J_free
        task_term = fixed + J_pinv @ (xdot_e - J_e @ fixed)
        centering_term = N @ centering
        qdot_1 = task_term + centering_term
        if g.size:
            inverse, _ = damped_pinv(weights * (J_o @ N), obstacle_epsilon, obstacle_damping)
            obstacle_term = inverse @ (weights_sq * (target - J_o @ qdot_1))
        else:
            obstacle_term = np.zeros(n)
        qdot = qdot_1 + obstacle_term
        excess = np.where(free, np.maximum(qdot - upper, lower - qdot), 0.0)
        worst = int(np.argmax(excess))
        if excess[worst] <= 1e-12 or clamps == max_clamped:
            break
        fixed[worst] = upper[worst] if qdot[worst] > upper[worst] else lower[worst]
        free[worst] = False
    return PotentialCommand(
        np.minimum(np.maximum(qdot, lower), upper),
        qdot,
        xdot_e,
        task_term,
        centering_term,
        obstacle_term,
        alpha_h,
        alpha_o,
        target,
        ~free,
        s_e,
    )
