"""The adaptive step's task rows in numba: the position rows and the orientation rows.

:func:`task_rows` is the position task's assembly in ``AdaptiveController._step``;
:func:`orientation_rows` is ``systems.adaptive_orientation.orientation_rows``.
The property tests hold the compiled step they are part of to the numpy path.
"""

from __future__ import annotations

from numba import njit

from oac_drake.core.compiled.rotation_kernels import rotation_matrix_into, rotation_vector_into


@njit(cache=True)
def task_rows(points, axes, prismatic, v, reference, jacobian, signals):
    """Rows 0-2 (the position task): J_e, E = X_d - X, dE = dX_d - J_e v, feedforward.

    ``reference`` is [X_d; dX_d; ddX_d] of the task, 3m entries (m = 3 or 6).
    """
    n = axes.shape[0]
    m = reference.shape[0] // 3
    tip = points[n]
    for a in range(3):
        signals[a, 1] = reference[a] - tip[a]
    for j in range(n):
        if prismatic[j]:
            c0, c1, c2 = axes[j, 0], axes[j, 1], axes[j, 2]
        else:
            r0, r1, r2 = tip[0] - points[j, 0], tip[1] - points[j, 1], tip[2] - points[j, 2]
            c0 = axes[j, 1] * r2 - axes[j, 2] * r1
            c1 = axes[j, 2] * r0 - axes[j, 0] * r2
            c2 = axes[j, 0] * r1 - axes[j, 1] * r0
        jacobian[0, j], jacobian[1, j], jacobian[2, j] = c0, c1, c2
    for a in range(3):
        speed = 0.0
        for j in range(n):
            speed += jacobian[a, j] * v[j]
        signals[a, 2] = reference[m + a] - speed
        for t in range(3):
            signals[a, 3 + t] = reference[m * t + a]


@njit(cache=True)
def orientation_rows(axes, prismatic, v, reference, rotation, rotation_work, jacobian, signals):
    """Rows 3-5 of the full pose (m = 6): ``systems.adaptive_orientation.orientation_rows``.

    J_w (the revolute joints' world axes), E = the world rotation vector of
    R_d R^T, dE = w_d - J_w v, and feedforward (0, w_d, dw_d): orientation
    rows take no position-type feedforward.

    Args:
        axes: (n, 3) world joint axes.
        prismatic: (n,) prismatic-joint mask.
        v: (n,) joint rates, chain order.
        reference: (18,) [X_d; dX_d; ddX_d], the orientation a rotation vector.
        rotation: (3, 3) the tip frame's rotation in the world, R.
        rotation_work: (3, 3, 3) scratch.
        jacobian: the step's rows, 3-5 written.
        signals: the step's signals, rows 3-5 written.
    """
    n = axes.shape[0]
    desired, product, error = rotation_work[0], rotation_work[1], rotation_work[2, 0]
    rotation_matrix_into(reference[3:6], desired)
    for i in range(3):
        for j in range(3):
            product[i, j] = (
                desired[i, 0] * rotation[j, 0]
                + desired[i, 1] * rotation[j, 1]
                + desired[i, 2] * rotation[j, 2]
            )
    rotation_vector_into(product, error)
    for a in range(3):
        row = 3 + a
        speed = 0.0
        for j in range(n):
            jacobian[row, j] = 0.0 if prismatic[j] else axes[j, a]
            speed += jacobian[row, j] * v[j]
        signals[row, 1] = error[a]
        signals[row, 2] = reference[9 + a] - speed
        signals[row, 3] = 0.0
        signals[row, 4] = reference[9 + a]
        signals[row, 5] = reference[15 + a]
