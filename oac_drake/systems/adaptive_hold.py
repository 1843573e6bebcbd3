"""The adaptive controller's damped joint-space hold, after an abort or a fault."""

from __future__ import annotations

import numpy as np


def capture_hold(holding: np.ndarray, hold_q: np.ndarray, hold_bias: np.ndarray, q) -> None:
    """Latches the hold in place: its target q where measured (else the last one).

    Args:
        holding: the (1,) flag slice, set to 1.
        hold_q: the (n,) target slice, overwritten where q is finite.
        hold_bias: the (n,) bias slice (J_y^T d learned so far), zeroed if
            any of it is not finite.
        q: (n,) the measured configuration, chain order.
    """
    holding[0] = 1.0
    if not np.isfinite(q).all():
        hold_q[:] = np.where(np.isfinite(q), q, hold_q)
    else:
        hold_q[:] = q
    if not np.isfinite(hold_bias).all():
        hold_bias[:] = 0.0


def hold_torque(hold_q, hold_bias, q, v, kp, kd, effort) -> np.ndarray:
    """The torque bias + kp (q_hold - q) - kd v, clipped to the effort limits.

    A joint never measured yet is only damped, and is held where it is first
    measured (``hold_q`` is updated in place); non-finite measurements count
    as the target (q) or as rest (v).
    """
    if not np.isfinite(hold_q).all():  # non-finite since initialization
        hold_q[:] = np.where(np.isfinite(hold_q), hold_q, q)
    q = np.where(np.isfinite(q), q, hold_q)
    v = np.where(np.isfinite(v), v, 0.0)
    stiffness = np.where(np.isfinite(hold_q), kp * (hold_q - q), 0.0)
    torque = hold_bias + stiffness - kd * v
    return np.clip(np.where(np.isfinite(torque), torque, 0.0), -effort, effort)
