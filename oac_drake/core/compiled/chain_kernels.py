"""numba kernels of the serial chain's forward kinematics (core.forward_kinematics).

:func:`evaluate_state` runs it and the constraint evaluation in one call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.constraint_kernels import evaluate_chain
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
