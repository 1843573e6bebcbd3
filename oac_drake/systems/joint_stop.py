"""The arm model's side of the joint-space holds and stops: their damping rates.

The holds and stops (:mod:`oac_drake.core.joint_hold`) damp through the
mass matrix, tau = -M(q) D v, with per-joint rates D_j = kd_j / M̄_jj of the
arm's typical inertia M̄, so that every mode brakes at those rates. A
diagonal kd v brakes joint j at kd_j / M_jj only while the arm moves along
that joint alone: a mode that moves little mass has an inertia far below
any diagonal entry (on a 7-joint arm with its shoulder joint near 0, joints
0 and 2 line up and their counter-rotation moves one link), there kd dt / M
exceeds the bound of a damper whose torque reaches the plant a period after
its sample (D dt < 1), and the damping rings and chatters between the
effort limits. At a typical configuration -M D v is close to the diagonal
damping the gains were set for.
"""

from __future__ import annotations

import numpy as np

from oac_drake.core.joint_hold import MAX_DAMPING_STEP


def damping_rates(kd, inertia: np.ndarray, period: float) -> np.ndarray:
    """(n,) damping rates D = kd / M̄ [1/s], at most :data:`MAX_DAMPING_STEP` / ``period``.

    Args:
        kd: (n,) or scalar joint damping [N m s / rad].
        inertia: (n,) the arm's typical inertia M̄
            (:meth:`~oac_drake.model.arm.ArmKinematics.joint_inertias`).
        period: the control period [s].
    """
    return np.minimum(np.asarray(kd, dtype=float) / inertia, MAX_DAMPING_STEP / period)
