"""Conditional integration: adaptation frozen on the rows that would wind up."""

from __future__ import annotations

import numpy as np


def without_windup(
    steps: np.ndarray,
    jacobian: np.ndarray,
    q: np.ndarray,
    torque: np.ndarray,
    clipped: np.ndarray,
) -> np.ndarray:
    """The rows' integration steps with the rows that would wind up set to 0.

    While joint j's torque is at its effort limit (which the plant enforces
    whatever the controller clips), a row whose adaptation would push that
    torque further past the limit keeps its integrals. Every term of eq. 10
    grows by q times its signal squared, so a row's force moves with the
    sign of its q; through the row's Jacobian entry it pushes joint j further
    when J_y[i, j] q_i sign(T_j) > 0. A row that pulls a clipped torque back
    keeps integrating, so the adaptation can still leave the limit.

    Args:
        steps: (rows, 1) integration steps of the rows [s].
        jacobian: (rows, n) J_y of the rows, chain order.
        q: (rows,) the rows' q = W_p E + W_v dE.
        torque: (n,) the torque T = J_y^T F before clipping.
        clipped: (n,) bool, whether |T_j| is at or past joint j's limit.

    Returns:
        (rows, 1) steps, zero on the frozen rows.
    """
    push = jacobian[:, clipped] * (q[:, None] * np.sign(torque[clipped]))
    return steps * ~(push > 0.0).any(axis=1, keepdims=True)
