"""Jacobians of points fixed on the links of a serial chain."""

from __future__ import annotations

import numpy as np

_NEXT = np.array([1, 2, 0])
_PREVIOUS = np.array([2, 0, 1])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis; np.cross costs three times more on small arrays."""
    return a[..., _NEXT] * b[..., _PREVIOUS] - a[..., _PREVIOUS] * b[..., _NEXT]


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
    columns = cross(joint_axes[None, :, :], points[:, None, :] - joint_origins[None, :, :])
    if prismatic is not None and prismatic.any():
        columns[:, prismatic, :] = joint_axes[prismatic]
    columns *= (np.arange(n)[None, :] <= links[:, None])[:, :, None]
    return columns.transpose(0, 2, 1)


def projected_jacobians(
    points: np.ndarray,
    directions: np.ndarray,
    links: np.ndarray,
    joint_origins: np.ndarray,
    joint_axes: np.ndarray,
    prismatic: np.ndarray | None = None,
) -> np.ndarray:
    """Rows u^T J_x,p of points fixed on links, without forming J_x,p.

    For a revolute joint j, u . (a_j x (p - o_j)) = a_j . (p x u) - u . (a_j x o_j),
    so all c rows come from two small matrix products; this is J_c of
    equations 23-24 when u is the constraint normal.

    Args:
        points: (c, 3) point positions.
        directions: (c, 3) unit vectors u to project on.
        links, joint_origins, joint_axes, prismatic: as for :func:`point_jacobians`.

    Returns:
        (c, n) rows in chain order.
    """
    n = joint_origins.shape[0]
    rows = cross(points, directions) @ joint_axes.T - directions @ cross(
        joint_axes, joint_origins
    ).T
    if prismatic is not None and prismatic.any():
        rows[:, prismatic] = directions @ joint_axes[prismatic].T
    rows *= np.arange(n)[None, :] <= links[:, None]
    return rows
