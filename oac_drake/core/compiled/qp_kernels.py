"""numba kernels of the QP controller's per-step blocks (core.qp_rows, core.barrier_drift).

Each kernel is the loop form of the numpy function named in its docstring;
:func:`qp_blocks` composes them and writes the QP's data (the dense A, l, u
and the linear cost) in place, as ``BarrierQpSolver``'s ``set_*`` methods
would. The property tests hold them to the numpy functions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from oac_drake.core.compiled.chain_kernels import tip_motion
from oac_drake.core.compiled.mass_kernels import chain_dynamics_into
from oac_drake.core.compiled.packed import view_1d, view_2d, view_3d

MIN_ROW_NORM = 1e-9  # core.qp_rows
MAX_LINKS = 1024.0  # core.obstacles: pair keys


@njit(cache=True)
def barrier_drift(keys, jacobian, g_dot, v, memory_keys, memory_jacobian, memory_b, dt, gap, drift):
    """:func:`~oac_drake.core.barrier_drift.finite_difference_drift`, and the memory's update.

    b = J_c v - gdot is differenced against the previous step's value of the
    same pair (matched by key). When dt != 0 the memory then takes this
    step's keys, J_c and b (zeros in the unused slots).
    """
    k, n = jacobian.shape
    b = np.empty(k)
    for row in range(k):
        total = 0.0
        for j in range(n):
            total += jacobian[row, j] * v[j]
        b[row] = total - g_dot[row]
    differenced = k > 0 and 0.0 < dt <= gap
    for row in range(k):
        drift[row] = 0.0
        if not differenced:
            continue
        for slot in range(memory_keys.shape[0]):
            if memory_keys[slot] == keys[row]:
                total = 0.0
                for j in range(n):
                    total += (jacobian[row, j] - memory_jacobian[slot, j]) * v[j]
                drift[row] = (total - (b[row] - memory_b[slot])) / dt
                break
    if not dt == 0.0:
        for slot in range(memory_keys.shape[0]):
            inside = slot < k
            memory_keys[slot] = keys[slot] if inside else 0.0
            memory_b[slot] = b[slot] if inside else 0.0
            for j in range(n):
                memory_jacobian[slot, j] = jacobian[slot, j] if inside else 0.0


@njit(cache=True)
def barrier_block(jacobian, g, g_dot, drift, k0, k1, A, lower, upper, first, bound):
    """:func:`~oac_drake.core.qp_rows.barrier_rows` into rows first.. of A, l, u.

    The K - k unused rows are zero and free (-inf, inf).
    """
    k, n = jacobian.shape
    rows = upper.shape[0]
    for row in range(rows):
        upper[row] = np.inf
        lower[row] = -np.inf
        for j in range(n):
            A[first + row, j] = 0.0
    for row in range(k):
        value = -k1 * g_dot[row] - k0 * g[row] - drift[row]
        bound[row] = value
        total = 0.0
        for j in range(n):
            total += jacobian[row, j] * jacobian[row, j]
        norm = np.sqrt(total)
        if np.isfinite(value) and norm > MIN_ROW_NORM:
            scale = 1.0 / norm
            lower[row] = value * scale
        else:
            scale = 0.0
        for j in range(n):
            A[first + row, j] = jacobian[row, j] * scale


@njit(cache=True)
def joint_bounds(q, v, q_limits, v_limits, horizon_p, horizon_v, lower, upper):
    """:func:`~oac_drake.core.qp_rows.joint_limit_bounds` into ``lower`` and ``upper``."""
    factor_p = 2.0 / horizon_p**2
    factor_v = 1.0 / horizon_v
    for j in range(q.shape[0]):
        p_low = (q_limits[0, j] - q[j] - v[j] * horizon_p) * factor_p
        p_high = (q_limits[1, j] - q[j] - v[j] * horizon_p) * factor_p
        v_low = (v_limits[0, j] - v[j]) * factor_v
        v_high = (v_limits[1, j] - v[j]) * factor_v
        high = min(p_high, v_high)
        low = max(p_low, v_low)
        if low > high:
            low, high = p_low, p_high
        lower[j], upper[j] = low, high


@njit(cache=True)
def torque_block(
    mass, period_damping, bias, damping, v, effort_limits, A, lower, upper, first, A_tau, h
):
    """:func:`~oac_drake.core.qp_rows.torque_model` and ``torque_limit_rows``, into A, l, u."""
    n = v.shape[0]
    for i in range(n):
        h[i] = bias[i] + damping[i] * v[i]
        total = 0.0
        for j in range(n):
            value = mass[i, j] + period_damping[i, j]
            A_tau[i, j] = value
            total += value * value
        scale = 1.0 / np.sqrt(total)
        for j in range(n):
            A[first + i, j] = A_tau[i, j] * scale
        lower[i] = (effort_limits[0, i] - h[i]) * scale
        upper[i] = (effort_limits[1, i] - h[i]) * scale


@njit(cache=True)
def task_block(J_e, Jdv_e, X, v, reference, kp, kd, A, lower, upper):
    """:func:`~oac_drake.core.qp_rows.task_rows`: J_e into A's first rows, l = u = the rhs."""
    m, n = J_e.shape
    for a in range(m):
        speed = 0.0
        for j in range(n):
            A[a, j] = J_e[a, j]
            speed += J_e[a, j] * v[j]
        task = reference[2 * m + a] + kd * (reference[m + a] - speed) + kp * (reference[a] - X[a])
        lower[a] = upper[a] = task - Jdv_e[a]


@njit(cache=True)
def posture_block(q, v, posture_reference, kp, kd, weight, linear):
    """:func:`~oac_drake.core.qp_rows.posture_cost` into ``linear``."""
    for j in range(q.shape[0]):
        linear[j] = -2.0 * weight * (kp[j] * (posture_reference[j] - q[j]) - kd[j] * v[j])


@njit(cache=True)
def qp_blocks(
    t,
    q,
    v,
    reference,
    mass,
    bias,
    J_e,
    Jdv_e,
    X,
    act_jacobian,
    act_g,
    act_rate,
    act_links,
    act_ids,
    x,
    layout,
    settings,
    gains,
    limits,
    period_damping,
    A,
    lower,
    upper,
    linear,
    sections,
    pattern,
    values,
    A_tau,
    h,
    J_c,
    record,
):
    """Every block of one step's QP, written as the ``set_*`` methods would, and OSQP's data.

    Args:
        t: the step's time [s].
        q: (n,) joint values, chain order.
        v: (n,) joint rates, chain order.
        reference: (9,) [X_d; dX_d; ddX_d].
        mass: (n, n) mass matrix.
        bias: (n,) C v - tau_g.
        J_e: (3, n) the tip's translational Jacobian.
        Jdv_e: (3,) its bias acceleration.
        X: (3,) its position.
        act_jacobian: (>= k, n) the active rows' J_c (the first k are the barriers').
        act_g: (>= k,) their g.
        act_rate: (>= k,) their dE_c/dt.
        act_links: (>= k,) their links.
        act_ids: (>= k,) their obstacle ids.
        x: the controller's packed state.
        layout: offsets in ``x`` of posture_ref, memory_time, memory_keys,
            memory_jacobian and memory_b.
        settings: (posture weight, task kp, task kd, barrier k0, k1, position
            horizon, velocity horizon, drift gap, OSQP's infinity).
        gains: (2, n) posture kp, then kd.
        limits: (7, n) the position limits (lower; upper), the velocity ones,
            the joint damping, then the effort limits (lower; upper).
        period_damping: (n, n) dt D.
        A: the solver's dense A.
        lower: its l.
        upper: its u.
        linear: its linear cost.
        sections: the first rows of its barrier, joint and torque blocks.
        pattern: (2, nnz) A's sparsity pattern (rows, columns) in CSC order.
        values: (nnz + 2 rows) out: A's values there, then l and u clipped to
            OSQP's infinity (what ``OsqpProblem.update`` sends).
        A_tau: (n, n) out, the torque map M + dt D.
        h: (n,) out, the torque offset.
        J_c: (k, n) out, the barrier rows' Jacobians.
        record: (4, k) out, their g, gdot, drift and bound.
    """
    k, n = J_c.shape
    m = 3
    K = sections[1] - sections[0]
    g, g_dot, drift, bound = record[0], record[1], record[2], record[3]
    keys = np.empty(k)
    for row in range(k):
        for j in range(n):
            J_c[row, j] = act_jacobian[row, j]
        g[row] = act_g[row]
        g_dot[row] = -act_rate[row]
        keys[row] = act_ids[row] * MAX_LINKS + (act_links[row] + 1.0)
    o_ref, o_time, o_keys, o_jacobian, o_b = layout[0], layout[1], layout[2], layout[3], layout[4]
    posture_block(q, v, x[o_ref : o_ref + n], gains[0], gains[1], settings[0], linear[:n])
    task_block(J_e, Jdv_e, X, v, reference, settings[1], settings[2], A, lower[:m], upper[:m])
    dt = t - x[o_time]
    barrier_drift(
        keys,
        J_c,
        g_dot,
        v,
        x[o_keys : o_keys + K],
        x[o_jacobian : o_jacobian + K * n].reshape(K, n),
        x[o_b : o_b + K],
        dt,
        settings[7],
        drift,
    )
    if not dt == 0.0:
        x[o_time] = t
    first, joints, torques = sections[0], sections[1], sections[2]
    barrier_block(
        J_c, g, g_dot, drift, settings[3], settings[4], A, lower[first:joints],
        upper[first:joints], first, bound,
    )  # fmt: skip
    joint_bounds(
        q, v, limits[0:2], limits[2:4], settings[5], settings[6], lower[joints:torques],
        upper[joints:torques],
    )  # fmt: skip
    torque_block(
        mass, period_damping, bias, limits[4], v, limits[5:7], A, lower[torques:],
        upper[torques:], torques, A_tau, h,
    )  # fmt: skip
    nnz = pattern.shape[1]
    for e in range(nnz):
        values[e] = A[pattern[0, e], pattern[1, e]]
    infinity = settings[8]
    rows = lower.shape[0]
    for i in range(rows):
        low, high = lower[i], upper[i]
        if low < -infinity:  # as np.maximum: a NaN stays
            low = -infinity
        if high > infinity:
            high = infinity
        values[nnz + i] = low
        values[nnz + rows + i] = high


#: The float arrays of :func:`qp_step_blocks`' packed buffer, in its order.
STEP_FLOATS = (
    "terms", "inertias", "reflected", "gravity", "poses", "links", "wrenches", "mass", "bias",
    "J_e", "Jdv_e", "settings", "gains", "limits", "period_damping", "A_tau", "h",
)  # fmt: skip
#: Its integer arrays, after the floats.
STEP_INTS = ("layout", "sections", "pattern")


@njit(cache=True)
def qp_step_blocks(
    t, q, v, reference, points, axes, prismatic, act_jacobian, act_g, act_rate, act_links,
    act_ids, x, A, lower, upper, linear, values, floats, ints, places, J_c, record,
):  # fmt: skip
    """The chain's dynamics, the tip's motion and :func:`qp_blocks`, in one call.

    What the step computes from the chain kinematics of its state before
    the solve: M and C v - tau_g (``mass_kernels.chain_dynamics_into``), the
    tip's Jacobian and bias acceleration (``chain_kernels.tip_motion``) at
    ``points`` (n+1, 3) and ``axes`` (n, 3), then every block. The constant
    and scratch arrays come packed (``floats``, ``ints`` and their
    ``places``, in the order of :data:`STEP_FLOATS` and :data:`STEP_INTS`);
    the other arguments are :func:`qp_blocks`' own. ``A_tau`` and ``h`` are
    left in their packed views.
    """
    terms, inertias = view_3d(floats, places, 0), view_2d(floats, places, 1)
    reflected, gravity = view_1d(floats, places, 2), view_1d(floats, places, 3)
    poses, links, wrenches = (
        view_3d(floats, places, 4),
        view_2d(floats, places, 5),
        view_2d(floats, places, 6),
    )
    mass, bias = view_2d(floats, places, 7), view_1d(floats, places, 8)
    J_e, Jdv_e = view_2d(floats, places, 9), view_1d(floats, places, 10)
    settings, gains = view_1d(floats, places, 11), view_2d(floats, places, 12)
    limits, period_damping = view_2d(floats, places, 13), view_2d(floats, places, 14)
    A_tau, h = view_2d(floats, places, 15), view_1d(floats, places, 16)
    layout, sections = view_1d(ints, places, 17), view_1d(ints, places, 18)
    pattern = view_2d(ints, places, 19)
    chain_dynamics_into(
        terms, q, v, prismatic, inertias, reflected, gravity, poses, links, wrenches, mass, bias
    )
    tip_motion(points, axes, prismatic, v, J_e, Jdv_e)
    qp_blocks(
        t, q, v, reference, mass, bias, J_e, Jdv_e, points[v.shape[0]], act_jacobian, act_g,
        act_rate, act_links, act_ids, x, layout, settings, gains, limits, period_damping, A,
        lower, upper, linear, sections, pattern, values, A_tau, h, J_c, record,
    )  # fmt: skip


@njit(cache=True)
def solved_torque(moved, h, effort, slack, torque):
    """T = A_tau qdd + h clipped to +-effort, into ``torque``; returns |slack|.

    ``moved`` is A_tau qdd (numpy's product, so that T is the numpy path's to
    the bit). The rest of ``QpController._step``'s numpy expressions for a
    solved step, in one call.
    """
    for i in range(torque.shape[0]):
        torque[i] = min(max(moved[i] + h[i], -effort[i]), effort[i])
    total = 0.0
    for k in range(slack.shape[0]):
        total += slack[k] * slack[k]
    return math.sqrt(total)
