"""The discrete bound on joint dampers sampled once a control period.

A damper tau = -D v held for one period dt changes the joint velocities of an
arm of mass matrix M by -dt M^-1 D v. On the eigenvector of M^-1 D with the
largest eigenvalue lambda that is v_{k+1} = (1 - dt lambda) v_k: past
dt lambda = 1 the damper reverses the velocity every period, past 2 the
reversal grows, and the torque swings between the effort limits at half the
control rate. M changes with the configuration, so a damping that is safe
where the arm is heavy can pass 2 where it is light: two joint axes lined up
(an elbow stretched straight) make a mode, their counter-rotation, that moves
a single link. docs/method.md ("The posture rows' damping bound") has the
measurements that led here.

:func:`damping_scale` is the factor on the posture rows' D (joint dampers)
that keeps dt lambda at a bound, :func:`row_damping_scale` the factor on
every row's (task, posture and constraint rows, D = J^T diag(d) J): a
torque that acts a period late is stable only below dt lambda = 1, and then
the rows' dampers add up (docs/method.md, "A period of delay").
"""

from __future__ import annotations

import numpy as np


def damping_scale(
    mass: np.ndarray, joints: np.ndarray, damping: np.ndarray, period: float, bound: float
) -> float:
    """The factor s <= 1 for which period * lambda_max(M^-1 diag(s d)) is at most ``bound``.

    D is zero off ``joints``, so only their block of M^-1 counts: the
    eigenvalues of D^1/2 (M^-1)_jj D^1/2 are those of M^-1 D that are not zero.

    Args:
        mass: (n, n) the arm's mass matrix at the configuration.
        joints: (r,) the damped joints.
        damping: (r,) their dampings d (a negative one counts as 0).
        period: the control period [s].
        bound: the largest period * lambda allowed, > 0.

    Returns:
        1 where the damping is within the bound, else bound / (period * lambda).
    """
    return row_damping_scale(mass, np.eye(mass.shape[0])[joints], damping, period, bound)


def bound_damping(
    forces: np.ndarray,
    damping: np.ndarray,
    rate: np.ndarray,
    weight: np.ndarray,
    mass: np.ndarray,
    joints: np.ndarray,
    period: float,
    bound: float,
) -> float:
    """Scales the damping part K_v dE of rows' forces in place, to :func:`damping_scale`'s bound.

    Args:
        forces: (r,) the rows' forces, K_v dE among their terms; changed in place.
        damping: (r,) their K_v.
        rate: (r,) their dE.
        weight: (r,) their weights in the torque (D = diag(weight K_v)).
        mass: (n, n) the arm's mass matrix at the configuration.
        joints: (r,) the rows' joints.
        period: the control period [s].
        bound: the largest period * lambda allowed, > 0.

    Returns:
        the scale applied (1: the forces are untouched).
    """
    return _take_damping(
        forces, damping, rate, damping_scale(mass, joints, damping * weight, period, bound)
    )


def row_damping_scale(
    mass: np.ndarray, jacobian: np.ndarray, damping: np.ndarray, period: float, bound: float
) -> float:
    """The factor s <= 1 for which period * lambda_max(M^-1 J^T diag(s d) J) is at most ``bound``.

    The dampers of task-space rows: row i damps J_i v with gain d_i, so
    together they are the joint damper J^T diag(d) J. Its nonzero
    eigenvalues against M are those of diag(d)^1/2 J M^-1 J^T diag(d)^1/2.

    Args:
        mass: (n, n) the arm's mass matrix at the configuration.
        jacobian: (rows, n) the rows' Jacobians.
        damping: (rows,) their dampings d (a negative one counts as 0).
        period: the control period [s].
        bound: the largest period * lambda allowed, > 0.

    Returns:
        1 where the damping is within the bound, else bound / (period * lambda).
    """
    if len(damping) == 0:
        return 1.0
    mobility = jacobian @ np.linalg.solve(mass, jacobian.T)
    root = np.sqrt(np.maximum(damping, 0.0))
    largest = period * np.linalg.eigvalsh(root[:, None] * mobility * root[None, :])[-1]
    return 1.0 if largest <= bound else bound / largest


def bound_dampers(
    forces: np.ndarray,
    damping: np.ndarray,
    rate: np.ndarray,
    weight: np.ndarray,
    mass: np.ndarray,
    jacobian: np.ndarray,
    posture: np.ndarray,
    posture_rows: slice,
    all_rows: bool,
    period: float,
    bound: float,
) -> float:
    """Scales the damping part K_v dE of the rows' forces in place, to the bound.

    Every row's dampers together (``all_rows``: :func:`row_damping_scale`)
    or the posture rows' (:func:`bound_damping`).

    Args:
        forces: (rows,) every row's force, changed in place.
        damping: (rows,) their K_v.
        rate: (rows,) their dE.
        weight: (rows,) their weights in the torque.
        mass: (n, n) the arm's mass matrix at the configuration.
        jacobian: (rows, n) every row's Jacobian.
        posture: the posture rows' joints.
        posture_rows: where the posture rows are among the rows.
        all_rows: bound every row's dampers together, not the posture rows'.
        period: the control period [s].
        bound: the largest period * lambda allowed, > 0.

    Returns:
        the scale applied (1: the forces are untouched).
    """
    if not all_rows:
        p = posture_rows
        return bound_damping(
            forces[p], damping[p], rate[p], weight[p], mass, posture, period, bound
        )
    return _take_damping(
        forces, damping, rate, row_damping_scale(mass, jacobian, damping * weight, period, bound)
    )


def _take_damping(forces, damping, rate, scale: float) -> float:
    """Takes (1 - scale) of each row's damping term K_v dE out of its force; returns ``scale``."""
    if scale < 1.0:
        forces -= (1.0 - scale) * damping * rate
    return scale
