"""numba kernels of the serial chain's forward kinematics (core.forward_kinematics).

:func:`evaluate_state` runs it and the constraint evaluation in one call, and
:func:`state_rows` copies the kept rows out as well.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.constraint_kernels import active_arrays, evaluate_chain
from oac_drake.core.compiled.packed import view_1d, view_2d, view_3d
from oac_drake.core.forward_kinematics import SerialChainKinematics


@njit(cache=True)
def chain_poses(terms, q, poses):
    """:meth:`SerialChainKinematics.poses` as a running product, into ``poses`` (n+1, 4, 4).

    Joint i's pose in its parent is terms[i, 0] + sin q_i terms[i, 1] +
    cos q_i terms[i, 2] + q_i terms[i, 3] (the last, constant, one the tip).
    """
    n = q.shape[0]
    local = np.empty((4, 4))
    for i in range(n + 1):
        if i < n:
            s, c, x = np.sin(q[i]), np.cos(q[i]), q[i]
        else:
            s, c, x = 0.0, 1.0, 0.0  # the tip's term has no joint: only terms[n, 0]
        for e in range(16):
            value = terms[i, 0, e]
            if i < n:
                value += s * terms[i, 1, e] + c * terms[i, 2, e] + x * terms[i, 3, e]
            local[e // 4, e % 4] = value
        if i == 0:
            poses[0] = local
            continue
        for r in range(4):
            for col in range(4):
                poses[i, r, col] = (
                    poses[i - 1, r, 0] * local[0, col]
                    + poses[i - 1, r, 1] * local[1, col]
                    + poses[i - 1, r, 2] * local[2, col]
                    + poses[i - 1, r, 3] * local[3, col]
                )


@njit(cache=True)
def chain_poses_along(terms, q_all, frames):
    """:func:`chain_poses` at each row of ``q_all`` (T, n), into ``frames`` (T, n+1, 4, 4)."""
    for i in range(q_all.shape[0]):
        chain_poses(terms, q_all[i], frames[i])


class CompiledChain:
    """Chain points and world joint axes of a :class:`SerialChainKinematics`, compiled."""

    def __init__(self, forward: SerialChainKinematics):
        """Takes the chain's constant terms.

        Args:
            forward: the chain, from :func:`~oac_drake.model.add_arm`.
        """
        self.terms = forward.terms
        self.num_joints = forward.num_joints

    def poses(self, q: np.ndarray) -> np.ndarray:
        """(n+1, 4, 4) world poses of the link frames at q, the last the tip's, in a new array."""
        poses = np.empty((self.num_joints + 1, 4, 4))
        chain_poses(self.terms, np.ascontiguousarray(q, dtype=float), poses)
        return poses

    def chain_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chain points X (n+1, 3) and world joint axes (n, 3) at q (chain order).

        Both are views of one array of poses made for this call (a caller may keep them).
        """
        poses = self.poses(q)
        return poses[:, :3, 3], poses[:-1, :3, 2]


@njit(cache=True)
def tip_motion(points, axes, prismatic, v, jacobian, bias):
    """``jacobians.tip_motion`` into ``jacobian`` (3, n) and ``bias`` (3,); that is its reference.

    Two passes over the joints, on scalars: the first sums the tip's
    velocity, the second the columns and their rates, each joint origin's
    velocity from the running sums of the joints before it.
    """
    n = v.shape[0]
    tip = points[n]
    w0 = w1 = w2 = 0.0  # angular velocity of the links so far
    m0 = m1 = m2 = 0.0  # sum of w_j x X_j
    s0 = s1 = s2 = 0.0  # sum of the slides
    for i in range(n):
        a, p, rate = axes[i], points[i], v[i]
        if prismatic[i]:
            s0 += rate * a[0]
            s1 += rate * a[1]
            s2 += rate * a[2]
        else:
            x0, x1, x2 = rate * a[0], rate * a[1], rate * a[2]
            m0 += x1 * p[2] - x2 * p[1]
            m1 += x2 * p[0] - x0 * p[2]
            m2 += x0 * p[1] - x1 * p[0]
            w0 += x0
            w1 += x1
            w2 += x2
    u0 = w1 * tip[2] - w2 * tip[1] - m0 + s0  # the tip's velocity
    u1 = w2 * tip[0] - w0 * tip[2] - m1 + s1
    u2 = w0 * tip[1] - w1 * tip[0] - m2 + s2
    b0 = b1 = b2 = 0.0
    w0 = w1 = w2 = m0 = m1 = m2 = s0 = s1 = s2 = 0.0
    for i in range(n):
        a, p, rate = axes[i], points[i], v[i]
        t0 = w1 * a[2] - w2 * a[1]  # da_i/dt = w x a_i
        t1 = w2 * a[0] - w0 * a[2]
        t2 = w0 * a[1] - w1 * a[0]
        if prismatic[i]:
            jacobian[0, i], jacobian[1, i], jacobian[2, i] = a[0], a[1], a[2]
            b0 += rate * t0
            b1 += rate * t1
            b2 += rate * t2
            s0 += rate * a[0]
            s1 += rate * a[1]
            s2 += rate * a[2]
            continue
        l0, l1, l2 = tip[0] - p[0], tip[1] - p[1], tip[2] - p[2]
        jacobian[0, i] = a[1] * l2 - a[2] * l1
        jacobian[1, i] = a[2] * l0 - a[0] * l2
        jacobian[2, i] = a[0] * l1 - a[1] * l0
        d0 = u0 - (w1 * p[2] - w2 * p[1] - m0 + s0)  # the lever's rate
        d1 = u1 - (w2 * p[0] - w0 * p[2] - m1 + s1)
        d2 = u2 - (w0 * p[1] - w1 * p[0] - m2 + s2)
        b0 += rate * (t1 * l2 - t2 * l1 + a[1] * d2 - a[2] * d1)
        b1 += rate * (t2 * l0 - t0 * l2 + a[2] * d0 - a[0] * d2)
        b2 += rate * (t0 * l1 - t1 * l0 + a[0] * d1 - a[1] * d0)
        x0, x1, x2 = rate * a[0], rate * a[1], rate * a[2]
        m0 += x1 * p[2] - x2 * p[1]
        m1 += x2 * p[0] - x0 * p[2]
        m2 += x0 * p[1] - x1 * p[0]
        w0 += x0
        w1 += x1
        w2 += x2
    bias[0], bias[1], bias[2] = b0, b1, b2


@njit(cache=True)
def evaluate_state(
    terms,
    state,
    q_index,
    v_index,
    poses,
    joints,
    prismatic,
    centers,
    velocities,
    soi_radii,
    shape_ids,
    grouped,
    settings,
    frames,
    segment_link,
    scratch,
    indices,
    rows,
):
    """:func:`chain_poses` and ``constraint_kernels.evaluate_chain`` at an arm state, in one call.

    ``state`` is the arm's [q; v] in plant order; ``q_index`` and ``v_index``
    (n,) int64 locate the chain's joint values and rates in it. The link
    frames' world poses go into ``poses`` (n+1, 4, 4): their columns 3 and 2
    are the chain points and joint axes the evaluation takes; ``joints``
    (2, n) is scratch for the gathered q and v. The other arguments, and what
    it returns, are ``evaluate_chain``'s.
    """
    n = q_index.shape[0]
    q, v = joints[0], joints[1]
    for i in range(n):
        q[i] = state[q_index[i]]
        v[i] = state[v_index[i]]
    chain_poses(terms, q, poses)
    return evaluate_chain(
        poses[:, :3, 3],
        poses[:-1, :3, 2],
        v,
        prismatic,
        centers,
        velocities,
        soi_radii,
        shape_ids,
        grouped,
        settings,
        frames,
        segment_link,
        scratch,
        indices,
        rows,
    )


#: The evaluator's arrays :func:`state_rows` takes packed (``packed.PackedArrays``),
#: floats then ints, in this order.
STATE_ROWS_FLOATS = ("joints", "settings", "frames", "scratch", "rows")
STATE_ROWS_INTS = ("segment_link", "indices")


@njit(cache=True)
def state_rows_layout(n, rows):
    """Where :func:`state_rows` writes into its ``out`` block, for n joints and ``rows`` rows.

    Returns the block's size, then where E_c, dE_c/dt, g, J_c, the critical
    points and the normals start; the link poses take its first 16 (n+1).
    """
    error = 16 * (n + 1)
    jacobian = error + 3 * rows
    points = jacobian + rows * n
    size = points + 6 * rows
    return size, error, error + rows, error + 2 * rows, jacobian, points, points + 3 * rows


@njit(cache=True)
def state_rows(
    terms,
    state,
    selectors,
    prismatic,
    centers,
    velocities,
    soi_radii,
    shape_ids,
    grouped,
    floats,
    ints,
    places,
    out,
    out_ids,
):
    """:func:`evaluate_state` and ``constraint_kernels.active_arrays``, in one call.

    The evaluator's arrays come packed in the order of
    :data:`STATE_ROWS_FLOATS` and :data:`STATE_ROWS_INTS`; ``selectors``
    (2, n) locate the chain's q and v in ``state``. The link poses and the
    kept rows go into ``out``, laid out for R = ``rows.shape[0]`` rows as
    :func:`state_rows_layout` says: the poses (n+1, 4, 4), then E_c, dE_c/dt
    and g (R each), J_c (R, n), the critical points and the normals (R, 3
    each); the rows' links and obstacle shapes into ``out_ids`` (2R).
    Returns :func:`evaluate_state`'s kept, active, violated, smallest and
    pruned.
    """
    joints, settings = view_2d(floats, places, 0), view_1d(floats, places, 1)
    frames, scratch = view_2d(floats, places, 2), view_3d(floats, places, 3)
    rows = view_2d(floats, places, 4)
    segment_link, indices = view_1d(ints, places, 5), view_2d(ints, places, 6)
    n, size = selectors.shape[1], rows.shape[0]
    poses = out[: 16 * (n + 1)].reshape((n + 1, 4, 4))
    kept, active, violated, smallest, _, pruned = evaluate_state(
        terms, state, selectors[0], selectors[1], poses, joints, prismatic, centers,
        velocities, soi_radii, shape_ids, grouped, settings, frames, segment_link, scratch,
        indices, rows,
    )  # fmt: skip
    _, error, _, _, at_jacobian, at_points, _ = state_rows_layout(n, size)
    scalars = out[error : error + 3 * size].reshape((3, size))
    jacobian = out[at_jacobian : at_jacobian + size * n].reshape((size, n))
    vectors = out[at_points : at_points + 6 * size].reshape((2, size, 3))
    ids = out_ids.reshape((2, size))
    active_arrays(
        rows, indices, segment_link, shape_ids, kept, int(settings[0]), pruned, scalars,
        jacobian, ids, vectors,
    )  # fmt: skip
    return kept, active, violated, smallest, pruned
