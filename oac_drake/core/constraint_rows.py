"""Error, rate and Jacobian of obstacle constraints (eqs. 15, 21-24 in docs/method.md)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# Below this distance the direction from obstacle centre to critical point is
# numerically meaningless; a direction normal to the link is used instead.
MIN_DIRECTION_NORM = 1e-9


class ConstraintRows(NamedTuple):
    """Rows for c link/obstacle pairs.

    Attributes:
        g: (c,) constraint values g = d_c - r_o (15); negative inside the SOI.
        g_dot: (c,) time derivatives of g, moving obstacles included.
        error: (c,) E_c = r_o - d_c (21).
        error_rate: (c,) dE_c/dt = -g_dot (22).
        jacobian: (c, n) J_c = dg/dtheta = u^T J_x,c (23, 24).
        normals: (c, 3) unit vectors u from obstacle centre to critical point.
    """

    g: np.ndarray
    g_dot: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    jacobian: np.ndarray
    normals: np.ndarray


def normals_from(
    critical_points: np.ndarray,
    centers: np.ndarray,
    distances: np.ndarray,
    link_directions: np.ndarray,
) -> np.ndarray:
    """Unit vectors u from obstacle centres to critical points.

    Where the centre lies on the link (d_c = 0) the gradient of d_c is a cone;
    any normal to the link is then a valid choice.
    """
    normals = (critical_points - centers) / np.maximum(distances, MIN_DIRECTION_NORM)[:, None]
    if np.minimum.reduce(distances, initial=np.inf) <= MIN_DIRECTION_NORM:
        degenerate = distances <= MIN_DIRECTION_NORM
        normals[degenerate] = _normal_to(link_directions[degenerate])
    return normals


def constraint_rows(
    critical_points: np.ndarray,
    distances: np.ndarray,
    point_jacobians: np.ndarray,
    centers: np.ndarray,
    velocities: np.ndarray,
    soi_radii: np.ndarray,
    theta_dot: np.ndarray,
    link_directions: np.ndarray,
) -> ConstraintRows:
    """Constraint rows of c pairs, each a critical point and its obstacle.

    With u = (X_c - X_o) / d_c (see :func:`normals_from`),

        g       = d_c - r_o                              (15)
        E_c     = r_o - d_c                              (21)
        dE_c/dt = -u^T (J_x,c theta_dot - dX_o/dt)       (22)
        J_c     = u^T J_x,c                              (23), (24)

    Because d_c is minimal along the link, moving the critical point along the
    link does not change it to first order, so treating X_c as fixed on the link
    gives the exact gradient wherever alpha is not at a clip boundary.

    Args:
        critical_points: (c, 3) X_c.
        distances: (c,) d_c.
        point_jacobians: (c, 3, n) J_x,c.
        centers: (c, 3) X_o of each pair's obstacle.
        velocities: (c, 3) dX_o/dt of each pair's obstacle.
        soi_radii: (c,) r_o of each pair's obstacle.
        theta_dot: (n,) joint rates.
        link_directions: (c, 3) unit direction of each pair's link, used for u
            when the obstacle centre lies on the link (d_c = 0).
    """
    normals = normals_from(critical_points, centers, distances, link_directions)
    jacobian = np.einsum("cd,cdn->cn", normals, point_jacobians)
    return rows_from_jacobian(distances, jacobian, normals, velocities, soi_radii, theta_dot)


def rows_from_jacobian(
    distances: np.ndarray,
    jacobian: np.ndarray,
    normals: np.ndarray,
    velocities: np.ndarray | None,
    soi_radii: np.ndarray,
    theta_dot: np.ndarray,
) -> ConstraintRows:
    """:func:`constraint_rows` given J_c already (the per-step path forms it directly).

    ``velocities`` None stands for static obstacles.
    """
    g = distances - soi_radii
    g_dot = jacobian @ theta_dot
    if velocities is not None:  # None: the obstacles are static
        g_dot -= np.add.reduce(normals * velocities, axis=1)
    return ConstraintRows(g, g_dot, -g, -g_dot, jacobian, normals)


def _normal_to(directions: np.ndarray) -> np.ndarray:
    """A unit vector normal to each direction (any normal: the gradient is a cone)."""
    helper = np.where(np.abs(directions[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    normals = np.cross(directions, helper)
    norms = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(norms > 0.0, normals / np.where(norms > 0, norms, 1), [[1.0, 0.0, 0.0]])
