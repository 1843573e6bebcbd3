"""Translational Jacobians of points fixed on the links of a serial chain."""

from __future__ import annotations

import numpy as np


def point_jacobians(
    points: np.ndarray,
    links: np.ndarray,
    joint_origins: np.ndarray,
    joint_axes: np.ndarray,
    prismatic: np.ndarray | None = None,
) -> np.ndarray:
    """Jacobians dX_p/dtheta of points rigidly attached to chain links.

    For a point p fixed on link i (the body moved by joint i), column j is
    a_j x (p - o_j) for a revolute joint j <= i, a_j for a prismatic one, and
    zero for j > i. This is the J_x,c of equations 23-24, with the critical
    point taken as fixed on its link.

    Args:
        points: (c, 3) world positions of the points.
        links: (c,) index i of the link each point is fixed on (0-based).
        joint_origins: (n, 3) world positions o_j of the joint origins.
        joint_axes: (n, 3) world unit axes a_j.
        prismatic: (n,) bool, True for prismatic joints; all revolute if None.

    Returns:
        (c, 3, n) Jacobians, columns in chain order.
    """
    n = joint_origins.shape[0]
    arms = points[:, None, :] - joint_origins[None, :, :]
    columns = _cross(joint_axes[None, :, :], arms)
    if prismatic is not None and prismatic.any():
        columns[:, prismatic, :] = joint_axes[prismatic]
    moves = np.arange(n)[None, :] <= links[:, None]
    columns *= moves[:, :, None]
    return columns.transpose(0, 2, 1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis; np.cross costs several times more on small arrays."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
