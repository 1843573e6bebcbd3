"""numba kernel of the Khatib controller's step (core.operational_space, the numpy reference).

One call takes the plant's dynamic terms of a step (M, the bias, the tip's
Jacobian, Jdot v and position) and the constraint rows to the joint torques:
the operational-space task, the posture in the null space, the FIRST
repulsion of the rows and of the joint limits, and the effort clip.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Order of the float settings of :func:`khatib_step`.
SETTINGS = (
    "task_kp",
    "task_kd",
    "inertia_conditioning",
    "max_row_inertia",
    "project_repulsion",
    "influence_distance",
    "gain",
    "min_distance",
    "approach_damping",
    "limit_repulsion",
    "limit_influence_distance",
    "limit_gain",
    "limit_min_distance",
    "limit_approach_damping",
)


def step_settings(
    task_kp: float,
    task_kd: float,
    inertia_conditioning: float,
    max_row_inertia: float,
    project_repulsion: bool,
    repulsion,
    limit_repulsion,
) -> np.ndarray:
    """The float settings of :func:`khatib_step`, in :data:`SETTINGS` order.

    ``repulsion`` and ``limit_repulsion`` are
    :class:`~oac_drake.core.operational_space.FirstParameters` (the rows' and
    the joint limits' shapes); ``limit_repulsion`` None turns the limits' off.
    """
    values = {
        "task_kp": task_kp,
        "task_kd": task_kd,
        "inertia_conditioning": inertia_conditioning,
        "max_row_inertia": max_row_inertia,
        "project_repulsion": float(project_repulsion),
        "limit_repulsion": float(limit_repulsion is not None),
    }
    fields = ("influence_distance", "gain", "min_distance", "approach_damping")
    unused = (1.0, 0.0, 0.5, 0.0)  # finite values the kernel never reads
    for name, value, limit in zip(fields, repulsion, limit_repulsion or unused):
        values[name], values[f"limit_{name}"] = value, limit
    return np.array([values[name] for name in SETTINGS], dtype=float)


@njit(cache=True)
def first_force(rho, rho_dot, rho_0, eta, rho_min, k_d):
    """:func:`~oac_drake.core.operational_space.first_repulsion` of one row."""
    clipped = min(max(rho, rho_min), rho_0)
    inverse = 1.0 / clipped
    excess = inverse - 1.0 / rho_0
    force = eta * excess * inverse * inverse
    depth = max(rho_min - rho, 0.0)
    slope = eta * (3.0 / rho_min**4 - 2.0 / (rho_0 * rho_min**3))
    force = force + slope * depth
    if k_d > 0.0:
        fade = min(max(1.0 - rho / rho_0, 0.0), 1.0)
        force = force + k_d * max(-rho_dot, 0.0) * fade
    return force


@njit(cache=True)
def khatib_step(
    M, bias, J, jdot_v, X, q, v, reference, q_ref, posture_kp, posture_kd,
    settings, rows, g, error_rate, k, limits, effort, torque, repulsion, forces, inertias,
):  # fmt: skip
    """One step of the Khatib controller, into ``torque`` and the diagnostics.

    Args:
        M: (n, n) the mass matrix.
        bias: (n,) h = C qdot - tau_g (+ joint damping).
        J: (m, n) the tip's translational Jacobian.
        jdot_v: (m,) Jdot qdot.
        X: (m,) the tip's position.
        q: (n,) joint positions.
        v: (n,) joint velocities.
        reference: [X_d; dX_d; ddX_d] (3m).
        q_ref: (n,) the posture reference.
        posture_kp: (n,) the posture's stiffness [1/s^2].
        posture_kd: (n,) its damping [1/s].
        settings: the floats named by :data:`SETTINGS`.
        rows: (c, n) the constraint rows j_i.
        g: (c,) their values (rho).
        error_rate: (c,) their dE_c/dt (-rho_dot).
        k: the first k rows are repelled.
        limits: (2, n) lower and upper position limits.
        effort: (n,) the effort limits.
        torque: (n,) out: the clipped torque.
        repulsion: (n,) out: the repulsion's torque (rows and limits).
        forces: (>= k,) out: the rows' FIRST accelerations.
        inertias: (>= k,) out: the rows' inertias along their normals.
    """
    n, m = q.shape[0], J.shape[0]
    task_kp, task_kd, conditioning, max_inertia = settings[0], settings[1], settings[2], settings[3]
    project = settings[4] != 0.0
    M_inv = np.linalg.inv(M)
    JM = J @ M_inv
    mobility = JM @ J.T
    values, vectors = np.linalg.eigh(0.5 * (mobility + mobility.T))
    floor = conditioning * values[m - 1]
    inertia = np.zeros((m, m))
    for a in range(m):
        for b in range(m):
            total = 0.0
            for i in range(m):
                total += vectors[a, i] / max(values[i], floor) * vectors[b, i]
            inertia[a, b] = total
    projector = -(J.T @ (inertia @ JM))  # N^T = I - J^T J_bar^T, J_bar^T = Lambda J M^-1
    for j in range(n):
        projector[j, j] += 1.0
    Jv = J @ v
    goal = np.empty(m)
    for i in range(m):
        goal[i] = (
            reference[2 * m + i]
            + task_kd * (reference[m + i] - Jv[i])
            + task_kp * (reference[i] - X[i])
        ) - jdot_v[i]
    posture = np.empty(n)
    for j in range(n):
        posture[j] = posture_kp[j] * (q_ref[j] - q[j]) - posture_kd[j] * v[j]
    out = J.T @ (inertia @ goal) + projector @ (M @ posture) + bias
    rep = np.zeros(n)
    for p in range(k):
        forces[p] = first_force(
            g[p], -error_rate[p], settings[5], settings[6], settings[7], settings[8]
        )
        mobility_p = 0.0
        for a in range(n):
            row_a = 0.0
            for b in range(n):
                row_a += M_inv[a, b] * rows[p, b]
            mobility_p += rows[p, a] * row_a
        inertias[p] = 1.0 / max(mobility_p, 1.0 / max_inertia)
        for j in range(n):
            rep[j] += inertias[p] * forces[p] * rows[p, j]
    if project:
        rep = projector @ rep
    if settings[9] != 0.0:
        rho_0, eta, rho_min, k_d = settings[10], settings[11], settings[12], settings[13]
        for j in range(n):
            lower = first_force(q[j] - limits[0, j], v[j], rho_0, eta, rho_min, k_d)
            upper = first_force(limits[1, j] - q[j], -v[j], rho_0, eta, rho_min, k_d)
            rep[j] += (lower - upper) / M_inv[j, j]
    for j in range(n):
        repulsion[j] = rep[j]
        torque[j] = min(max(out[j] + rep[j], -effort[j]), effort[j])
