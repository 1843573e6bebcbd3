"""Jacobians of points fixed on the links of a serial chain."""

from __future__ import annotations

from functools import cache

import numpy as np

from oac_drake.errors import InvalidInputError, excerpt

# (a x b)_i = sum_jk eps_ijk a_j b_k, with the (j, k) pairs flattened.
_LEVI_CIVITA = np.zeros((9, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[3 * _j + _k, _i] = 1.0
    _LEVI_CIVITA[3 * _k + _j, _i] = -1.0


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A x b over the last axis (broadcasting), exactly as np.cross, in two calls.

    The outer product a_j b_k is contracted with the Levi-Civita symbol; on
    arrays of a few rows np.cross costs six times as much.
    """
    outer = a[..., :, None] * b[..., None, :]
    return outer.reshape(outer.shape[:-2] + (9,)) @ _LEVI_CIVITA


def point_jacobians(
    points: np.ndarray,
    links: np.ndarray,
    joint_origins: np.ndarray,
    joint_axes: np.ndarray,
    prismatic: np.ndarray | None = None,
    fractions: np.ndarray | None = None,
) -> np.ndarray:
    """Jacobians dX_p/dtheta of points rigidly attached to chain links.

    For a point p fixed on link i (the body moved by joint i), column j is
    a_j x (p - o_j) for a revolute joint j <= i, a_j for a prismatic one, and
    zero for j > i. This is the J_x,c of eqs. 23-24 in docs/method.md, with the critical
    point taken as fixed on its link.

    A critical point is not quite fixed on its link: it stays at the fraction
    alpha / l of the segment X_i X_{i+1}, whose far end X_{i+1} is the origin
    of the next joint's moving frame. A revolute joint i+1 leaves that end
    where it is, a prismatic one slides it along a_{i+1}, which moves the
    point by (alpha / l) a_{i+1}: give ``fractions`` to include that column.

    Args:
        points: (c, 3) world positions of the points.
        links: (c,) index i of the link each point is fixed on (0-based).
        joint_origins: (n, 3) world positions o_j of the joint origins.
        joint_axes: (n, 3) world unit axes a_j.
        prismatic: (n,) bool, True for prismatic joints; all revolute if None.
        fractions: (c,) alpha / l of each point along its link's segment, for
            critical points (see above); None for points fixed on their link.

    Returns:
        (c, 3, n) Jacobians, columns in chain order.

    Raises:
        InvalidInputError: a link index is not an integer in [0, n).
    """
    n = joint_origins.shape[0]
    links = np.asarray(links)
    if links.size and (
        not np.issubdtype(links.dtype, np.integer) or links.min() < 0 or links.max() >= n
    ):
        raise InvalidInputError(
            f"links must be integer link indices in [0, {n}); got {excerpt(links.tolist())}"
        )
    columns = cross(joint_axes[None, :, :], points[:, None, :] - joint_origins[None, :, :])
    if prismatic is not None and prismatic.any():
        columns[:, prismatic, :] = joint_axes[prismatic]
    columns *= (_joint_numbers(n) <= links[:, None])[:, :, None]
    sliding = _sliding_ends(links, prismatic, fractions)
    if sliding is not None:
        which, fraction = sliding
        columns[which, links[which] + 1] += fraction[:, None] * joint_axes[links[which] + 1]
    return columns.transpose(0, 2, 1)


def projected_jacobians(
    points: np.ndarray,
    directions: np.ndarray,
    links: np.ndarray,
    joint_origins: np.ndarray,
    joint_axes: np.ndarray,
    prismatic: np.ndarray | None = None,
    fractions: np.ndarray | None = None,
) -> np.ndarray:
    """Rows u^T J_x,p of points fixed on links, without forming J_x,p.

    For a revolute joint j, u . (a_j x (p - o_j)) = a_j . (p x u) - u . (a_j x o_j),
    so all c rows come from two small matrix products; this is J_c of
    eqs. 23-24 in docs/method.md when u is the constraint normal.

    Args:
        points: (c, 3) point positions.
        directions: (c, 3) unit vectors u to project on.
        links: (c,) index i of the link each point is fixed on (0-based).
        joint_origins: (n, 3) world positions o_j of the joint origins.
        joint_axes: (n, 3) world unit axes a_j.
        prismatic: (n,) bool, True for prismatic joints; all revolute if None.
        fractions: (c,) alpha / l of each point along its link's segment, for
            critical points (see :func:`point_jacobians`); None for points
            fixed on their link.

    Returns:
        (c, n) rows in chain order.
    """
    n = joint_origins.shape[0]
    rows = (
        cross(points, directions) @ joint_axes.T - directions @ cross(joint_axes, joint_origins).T
    )
    if prismatic is not None and prismatic.any():
        rows[:, prismatic] = directions @ joint_axes[prismatic].T
    rows *= _moving_joints(n)[links]
    sliding = _sliding_ends(links, prismatic, fractions)
    if sliding is not None:
        which, fraction = sliding
        next_axes = joint_axes[links[which] + 1]
        rows[which, links[which] + 1] += fraction * np.add.reduce(
            directions[which] * next_axes, axis=1
        )
    return rows


def tip_motion(
    chain_points: np.ndarray, joint_axes: np.ndarray, prismatic: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The tip's translational Jacobian J and bias acceleration dJ/dt v at one state.

    The tip is the last chain point. Column i of J is a_i x (X_tip - X_i) for
    a revolute joint, a_i for a prismatic one. dJ/dt v is the tip's
    acceleration at zero joint acceleration: each axis turns with the
    angular velocity w_i of the links before it (da_i/dt = w_i x a_i), and a
    revolute column's lever changes at the tip's velocity less that of the
    joint's origin. The same as Drake's ``CalcJacobianTranslationalVelocity``
    and ``CalcBiasTranslationalAcceleration`` for the tip frame, from the
    chain's kinematics alone.

    Args:
        chain_points: (n+1, 3) joint origins and tip, world.
        joint_axes: (n, 3) world unit axes.
        prismatic: (n,) bool.
        v: (n,) joint rates, chain order.

    Returns:
        J (3, n) and dJ/dt v (3,).
    """
    origins, tip = chain_points[:-1], chain_points[-1]
    revolute = ~prismatic
    spin = joint_axes * (v * revolute)[:, None]  # each joint's own angular velocity
    slide = joint_axes * (v * prismatic)[:, None]
    omega_before = np.cumsum(spin, axis=0) - spin  # of the links before each joint
    # A point p's velocity from the joints before joint i:
    # sum_j<i w_j x (p - X_j) + slides = W_i x p - sum_j<i w_j x X_j + sum_j<i slides.
    moments = cross(spin, origins)
    moments_before = np.cumsum(moments, axis=0) - moments
    slides_before = np.cumsum(slide, axis=0) - slide
    origin_velocity = cross(omega_before, origins) - moments_before + slides_before
    omega = spin.sum(axis=0)
    tip_velocity = cross(omega, tip) - moments.sum(axis=0) + slide.sum(axis=0)
    levers = tip - origins
    columns = np.where(revolute[:, None], cross(joint_axes, levers), joint_axes)
    turning = cross(omega_before, joint_axes)  # da_i/dt
    revolute_rate = cross(turning, levers) + cross(joint_axes, tip_velocity - origin_velocity)
    rates = np.where(revolute[:, None], revolute_rate, turning)
    return columns.T, v @ rates


def _sliding_ends(links, prismatic, fractions):
    """The points on a link whose far end a prismatic joint i+1 slides.

    Returns (which points, their fractions), or None (no fractions, or no
    such link).
    """
    if fractions is None or prismatic is None or not prismatic[1:].any():
        return None
    which = (links < prismatic.size - 1).nonzero()[0]
    which = which[prismatic[links[which] + 1]]
    return (which, np.asarray(fractions, float)[which]) if which.size else None


@cache
def _moving_joints(n: int) -> np.ndarray:
    """(n, n): row i is True for the joints 0..i, which move link i."""
    table = np.tri(n, dtype=bool)
    table.setflags(write=False)
    return table


@cache
def _joint_numbers(n: int) -> np.ndarray:
    """(1, n) 0..n-1, made once per n: the mask of the joints that move a link."""
    numbers = np.arange(n)[None, :]
    numbers.setflags(write=False)
    return numbers
