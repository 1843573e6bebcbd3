"""numba kernel of the potential-field baseline's step (core.potential, the numpy reference).

One call takes the chain points and the constraint rows of a step to the
joint velocity command: the tip Jacobian, the joint velocity bounds and
:func:`~oac_drake.core.potential.potential_velocity` with its joint clamping.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Order of the float settings of :func:`potential_step`.
SETTINGS = (
    "influence_distance",
    "full_gain_distance",
    "repulsion_speed",
    "repulsion_exponent",
    "max_repulsion_speed",
    "task_epsilon",
    "task_damping",
    "obstacle_epsilon",
    "obstacle_damping",
    "limit_gain",
    "position_margin",
    "obstacle_feedforward",
)


def step_settings(
    params,
    task_epsilon: float,
    task_damping: float,
    obstacle_epsilon: float,
    obstacle_damping: float,
    limit_gain: float,
    position_margin: float,
    obstacle_feedforward: bool,
) -> np.ndarray:
    """The float settings of :func:`potential_step`, in :data:`SETTINGS` order.

    ``params`` is the repulsion's shape (a
    :class:`~oac_drake.core.potential.RepulsionParameters`); the others are
    the PotentialControllerConfig fields of those names.
    """
    values = {
        "influence_distance": params.influence_distance,
        "full_gain_distance": params.full_gain_distance,
        "repulsion_speed": params.speed,
        "repulsion_exponent": params.exponent,
        "max_repulsion_speed": params.max_speed,
        "task_epsilon": task_epsilon,
        "task_damping": task_damping,
        "obstacle_epsilon": obstacle_epsilon,
        "obstacle_damping": obstacle_damping,
        "limit_gain": limit_gain,
        "position_margin": position_margin,
        "obstacle_feedforward": float(obstacle_feedforward),
    }
    return np.array([values[name] for name in SETTINGS], dtype=float)


#: Rows of the ``parts`` output of :func:`potential_step`.
PARTS = ("unclipped", "task_term", "centering_term", "obstacle_term", "lower", "upper")


@njit(cache=True)
def damped_pinv(A, epsilon, damping):
    """:func:`~oac_drake.core.potential.damped_pinv`: (n, rows) inverse and the singular values."""
    rows, n = A.shape
    if rows == 0:
        return np.zeros((n, 0)), np.zeros(0)
    U, s, Vt = np.linalg.svd(np.ascontiguousarray(A), full_matrices=False)
    k = s.shape[0]
    inverse = np.zeros(k)
    for i in range(k):
        lam2 = 0.0
        if epsilon > 0:
            lam2 = damping * damping * max(1.0 - (s[i] / epsilon) ** 2, 0.0)
        denominator = s[i] * s[i] + lam2
        if denominator > 0:
            inverse[i] = s[i] / denominator
    out = np.zeros((n, rows))
    for a in range(n):
        for b in range(rows):
            total = 0.0
            for i in range(k):
                total += Vt[i, a] * inverse[i] * U[b, i]
            out[a, b] = total
    return out, s


@njit(cache=True)
def _matvec(A, x, out):
    for i in range(A.shape[0]):
        total = 0.0
        for j in range(A.shape[1]):
            total += A[i, j] * x[j]
        out[i] = total


@njit(cache=True)
def potential_step(
    points, axes, prismatic, q, v, reference, J_o, g, error_rate,
    settings, max_clamped, task_gain, centering_gain, q_center, q_min, q_max, v_max,
    velocity, parts, task_velocity, singular_values, clamped, gains,
):  # fmt: skip
    """One step of the potential controller, into the outputs.

    Args:
        points: (n+1, 3) chain points, the tip last.
        axes: (n, 3) world joint axes.
        prismatic: (n,) bool, True for prismatic joints.
        q: (n,) joint positions, chain order.
        v: (n,) joint velocities, chain order.
        reference: [X_d; dX_d; ...] (at least 2m).
        J_o: (c, n) the constraint rows' Jacobian.
        g: (c,) their values.
        error_rate: (c,) their dE_c/dt.
        settings: the floats named by :data:`SETTINGS`.
        max_clamped: at most this many joints fixed by clamping.
        task_gain: (m,) K_p.
        centering_gain: (n,) K_c.
        q_center: (n,) q_0.
        q_min: (n,) lower position limits.
        q_max: (n,) upper position limits.
        v_max: (n,) velocity limits (scaled).
        velocity: (n,) out: the command.
        parts: (6, n) out: the rows named by :data:`PARTS`.
        task_velocity: (m,) out: xdot_e.
        singular_values: (m,) out: those of J_e (free columns).
        clamped: (n,) bool out: the joints fixed by clamping.
        gains: (3, >= c) out: alpha_h, alpha_o and the target normal speeds.
    """
    n, m, c = q.shape[0], task_velocity.shape[0], g.shape[0]
    d, g_full, speed, exponent, max_speed = (
        settings[0], settings[1], settings[2], settings[3], settings[4]
    )  # fmt: skip
    task_eps, task_damp, obs_eps, obs_damp = settings[5], settings[6], settings[7], settings[8]
    limit_gain, margin, feedforward = settings[9], settings[10], settings[11] != 0.0
    lower, upper = parts[4], parts[5]
    for j in range(n):
        hi = min(max(limit_gain * (q_max[j] - margin - q[j]), -v_max[j]), v_max[j])
        lo = min(max(limit_gain * (q_min[j] + margin - q[j]), -v_max[j]), v_max[j])
        lower[j], upper[j] = min(lo, hi), max(lo, hi)
    tip = points[n]
    J_e = np.empty((m, n))
    for j in range(n):
        a = axes[j]
        if prismatic[j]:
            J_e[0, j], J_e[1, j], J_e[2, j] = a[0], a[1], a[2]
        else:
            r0, r1, r2 = tip[0] - points[j, 0], tip[1] - points[j, 1], tip[2] - points[j, 2]
            J_e[0, j] = a[1] * r2 - a[2] * r1
            J_e[1, j] = a[2] * r0 - a[0] * r2
            J_e[2, j] = a[0] * r1 - a[1] * r0
    for i in range(m):
        task_velocity[i] = reference[m + i] + task_gain[i] * (reference[i] - tip[i])
    target = np.empty(c)
    weights = np.empty(c)
    for p in range(c):
        depth = max(d - g[p], 0.0)
        s = min(depth / (d - g_full), 1.0)
        weights[p] = s * s * (3.0 - 2.0 * s)
        gains[0, p] = weights[p]
        gains[1, p] = min(speed * (depth / d) ** exponent, max_speed)
        normal_speed = 0.0
        if feedforward:
            # u^T dX_o = J_c v + dE_c/dt (eq. 22).
            total = error_rate[p]
            for j in range(n):
                total += J_o[p, j] * v[j]
            normal_speed = max(total, 0.0)
        target[p] = gains[1, p] + normal_speed
        gains[2, p] = target[p]
    centering = np.empty(n)
    for j in range(n):
        centering[j] = centering_gain[j] * (q_center[j] - q[j])
        clamped[j] = False
    fixed = np.zeros(n)
    J_free = np.empty((m, n))
    N = np.empty((n, n))
    residual = np.empty(m)
    qdot_1 = np.empty(n)
    qdot = parts[0]
    weighted = np.empty((c, n))
    demand = np.empty(c)
    for clamps in range(max_clamped + 1):
        for i in range(m):
            for j in range(n):
                J_free[i, j] = 0.0 if clamped[j] else J_e[i, j]
        J_pinv, s_e = damped_pinv(J_free, task_eps, task_damp)
        for i in range(s_e.shape[0]):
            singular_values[i] = s_e[i]
        for a in range(n):
            for b in range(n):
                total = 0.0
                for i in range(m):
                    total += J_pinv[a, i] * J_free[i, b]
                N[a, b] = (0.0 if clamped[a] or a != b else 1.0) - total
        _matvec(J_e, fixed, residual)
        for i in range(m):
            residual[i] = task_velocity[i] - residual[i]
        _matvec(J_pinv, residual, parts[1])
        _matvec(N, centering, parts[2])
        for j in range(n):
            parts[1, j] += fixed[j]
            qdot_1[j] = parts[1, j] + parts[2, j]
        if c:
            for p in range(c):
                for b in range(n):
                    total = 0.0
                    for a in range(n):
                        total += J_o[p, a] * N[a, b]
                    weighted[p, b] = weights[p] * total
            inverse, _ = damped_pinv(weighted, obs_eps, obs_damp)
            for p in range(c):
                total = 0.0
                for j in range(n):
                    total += J_o[p, j] * qdot_1[j]
                demand[p] = weights[p] * weights[p] * (target[p] - total)
            _matvec(inverse, demand, parts[3])
        else:
            parts[3, :] = 0.0
        worst, worst_excess = 0, -np.inf
        for j in range(n):
            qdot[j] = qdot_1[j] + parts[3, j]
            excess = 0.0 if clamped[j] else max(qdot[j] - upper[j], lower[j] - qdot[j])
            if excess > worst_excess:
                worst, worst_excess = j, excess
        if worst_excess <= 1e-12 or clamps == max_clamped:
            break
        fixed[worst] = upper[worst] if qdot[worst] > upper[worst] else lower[worst]
        clamped[worst] = True
    for j in range(n):
        velocity[j] = min(max(qdot[j], lower[j]), upper[j])
