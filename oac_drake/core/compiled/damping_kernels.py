"""numba kernels of the posture dampers' discrete bound (:mod:`oac_drake.core.discrete_damping`).

Allocation-free: a Cholesky factor of the mass matrix, the damped joints'
columns of its inverse, a Cholesky test of whether their block's eigenvalues
are all within the bound, and only if not its largest eigenvalue by Jacobi
rotations, all in caller-owned scratch. The property tests hold them to the
numpy reference and to ``numpy.linalg.eigvalsh``.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def largest_eigenvalue(a):
    """The largest eigenvalue of the symmetric ``a`` (r, r) by cyclic Jacobi rotations.

    ``a`` is overwritten (diagonalized). Jacobi converges quadratically and to
    full precision on a symmetric matrix; these are at most n x n.
    """
    r = a.shape[0]
    for _ in range(30):
        off, total = 0.0, 0.0
        for i in range(r):
            for j in range(r):
                total += a[i, j] * a[i, j]
                if i != j:
                    off += a[i, j] * a[i, j]
        if off <= 1e-32 * total:
            break
        for p in range(r - 1):
            for q in range(p + 1, r):
                if a[p, q] == 0.0:
                    continue
                tau = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                if tau >= 0.0:
                    t = 1.0 / (tau + math.sqrt(1.0 + tau * tau))
                else:
                    t = -1.0 / (-tau + math.sqrt(1.0 + tau * tau))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for k in range(r):  # A J
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(r):  # J^T (A J)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
    largest = a[0, 0]
    for i in range(1, r):
        largest = max(largest, a[i, i])
    return largest


@njit(cache=True)
def cholesky_into(mass, lower):
    """The lower Cholesky factor L (M = L L^T) of the positive definite ``mass``, into ``lower``.

    Column by column; only the lower triangle (diagonal included) is written.
    """
    n = mass.shape[0]
    for j in range(n):
        total = mass[j, j]
        for k in range(j):
            total -= lower[j, k] * lower[j, k]
        lower[j, j] = math.sqrt(total)
        for i in range(j + 1, n):
            total = mass[i, j]
            for k in range(j):
                total -= lower[i, k] * lower[j, k]
            lower[i, j] = total / lower[j, j]


@njit(cache=True)
def damping_scale(mass, joints, damping, period, bound, work):
    """:func:`~oac_drake.core.discrete_damping.damping_scale`, without allocating.

    (M^-1)_ab = (L^-1 e_a) . (L^-1 e_b) with M = L L^T, so only the damped
    joints' columns of L^-1 are solved for. ``work`` (n + 3r + 1, n) is
    scratch: L, those columns, the block, the dampings' roots and the factor
    of :func:`below`.
    """
    n, r = mass.shape[0], joints.shape[0]
    if r == 0:
        return 1.0
    lower = work[:n]
    cholesky_into(mass, lower)
    columns = work[n : n + r]
    for a in range(r):  # L y = e_joint
        for i in range(n):
            total = 1.0 if i == joints[a] else 0.0
            for k in range(i):
                total -= lower[i, k] * columns[a, k]
            columns[a, i] = total / lower[i, i]
    block, roots = work[n + r : n + 2 * r, :r], work[n + 2 * r, :r]
    for a in range(r):
        roots[a] = math.sqrt(max(damping[a], 0.0))
    for a in range(r):
        for b in range(r):
            dot = 0.0
            for i in range(n):
                dot += columns[a, i] * columns[b, i]
            block[a, b] = roots[a] * dot * roots[b]
    if below(block, bound / period, work[n + 2 * r + 1 : n + 3 * r + 1, :r]):
        return 1.0  # no eigenvalue reaches the bound: no need to know the largest
    largest = period * largest_eigenvalue(block)
    return 1.0 if largest <= bound else bound / largest


@njit(cache=True)
def below(a, limit, work):
    """Whether every eigenvalue of the symmetric ``a`` (r, r) is below ``limit``.

    True iff limit I - a is positive definite, which its Cholesky factor (in
    ``work``, (r, r) scratch) decides in r^3/6 operations: a fraction of the
    Jacobi rotations, and the common case of a step.
    """
    r = a.shape[0]
    for j in range(r):
        total = limit - a[j, j]
        for k in range(j):
            total -= work[j, k] * work[j, k]
        if not total > 0.0:
            return False
        work[j, j] = math.sqrt(total)
        for i in range(j + 1, r):
            total = -a[i, j]
            for k in range(j):
                total -= work[i, k] * work[j, k]
            work[i, j] = total / work[j, j]
    return True


@njit(cache=True)
def bound_damping(forces, damping, rate, weight, mass, joints, period, bound, damped, work):
    """:func:`~oac_drake.core.discrete_damping.bound_damping`; ``damped`` (r,) scratch."""
    _weighted(damping, weight, damped)
    return _take_damping(
        forces, damping, rate, damping_scale(mass, joints, damped, period, bound, work)
    )


@njit(cache=True)
def _weighted(damping, weight, damped):
    for i in range(damped.shape[0]):
        damped[i] = damping[i] * weight[i]


@njit(cache=True)
def _take_damping(forces, damping, rate, scale):
    """Takes (1 - scale) of each row's damping term K_v dE out of its force; returns ``scale``."""
    if scale < 1.0:
        for i in range(forces.shape[0]):
            forces[i] -= (1.0 - scale) * damping[i] * rate[i]
    return scale


@njit(cache=True)
def row_damping_scale(mass, jacobian, damping, period, bound, work):
    """:func:`~oac_drake.core.discrete_damping.row_damping_scale`, without allocating.

    With M = L L^T, the block d^1/2 J M^-1 J^T d^1/2 is C^T C for
    C = L^-1 J^T d^1/2, solved column by column. ``work`` (n + 3 rows + 1,
    max(n, rows)) is scratch: L, the rows of C^T, the block, the dampings'
    roots and the factor of :func:`below`.
    """
    n, rows = mass.shape[0], jacobian.shape[0]
    if rows == 0:
        return 1.0
    lower = work[:n, :n]
    cholesky_into(mass, lower)
    roots = work[n + 2 * rows, :rows]
    for a in range(rows):
        roots[a] = math.sqrt(max(damping[a], 0.0))
    columns = work[n : n + rows, :n]
    for a in range(rows):  # L y = J_a^T d_a^1/2
        for i in range(n):
            total = jacobian[a, i] * roots[a]
            for k in range(i):
                total -= lower[i, k] * columns[a, k]
            columns[a, i] = total / lower[i, i]
    block = work[n + rows : n + 2 * rows, :rows]
    for a in range(rows):
        for b in range(rows):
            dot = 0.0
            for i in range(n):
                dot += columns[a, i] * columns[b, i]
            block[a, b] = dot
    if below(block, bound / period, work[n + 2 * rows + 1 : n + 3 * rows + 1, :rows]):
        return 1.0
    largest = period * largest_eigenvalue(block)
    return 1.0 if largest <= bound else bound / largest


@njit(cache=True)
def bound_row_damping(forces, damping, rate, weight, mass, jacobian, period, bound, damped, work):
    """:func:`~oac_drake.core.discrete_damping.bound_dampers`, every row's; ``damped`` scratch."""
    _weighted(damping, weight, damped)
    scale = row_damping_scale(mass, jacobian, damped, period, bound, work)
    return _take_damping(forces, damping, rate, scale)
