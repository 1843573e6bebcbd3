"""Braking the arm in joint space through its mass matrix: the stops and holds of the controllers.

A per-joint damping kd_j (N m s/rad) on a diagonal, tau = -kd v, brakes
joint j at the rate kd_j / M_jj only while the arm moves along that joint
alone. A mode of the arm that moves little mass has an inertia far below
any diagonal entry (on a 7-joint arm with its shoulder joint near 0, joints
0 and 2 line up and their counter-rotation moves one link), and there
kd dt / M of that mode exceeds the bound of a damper whose torque reaches
the plant a period after its sample (D dt < 1): it rings and chatters
between the effort limits. Damping through the mass matrix, tau = -M(q) D v
with per-joint rates D_j = kd_j / M̄_jj of the arm's typical inertia M̄,
brakes every mode at those rates and, at a typical configuration, is close
to the diagonal damping the gains were set for.
"""

from __future__ import annotations

import numpy as np

from oac_drake.model.arm import ArmKinematics

#: The largest damping rate times the period: with the torque applied a
#: period after its sample, D dt < 1 bounds a stable damper.
MAX_DAMPING_STEP = 0.5


def joint_rates(gains: np.ndarray, arm: ArmKinematics) -> np.ndarray:
    """(n,) per-joint gains [N m / rad or N m s / rad] as rates of the arm's typical inertia.

    Divides by :meth:`~oac_drake.model.arm.ArmKinematics.joint_inertias`.
    """
    return np.asarray(gains, dtype=float) / arm.joint_inertias()


def damping_rates(kd: np.ndarray, arm: ArmKinematics, period: float) -> np.ndarray:
    """(n,) damping rates D = kd / M̄ [1/s], at most :data:`MAX_DAMPING_STEP` / ``period``."""
    return np.minimum(joint_rates(kd, arm), MAX_DAMPING_STEP / period)


def damped_stop_torque(gravity_torque, mass, rates, v, effort) -> np.ndarray:
    """The torque gravity_torque - M D v, non-finite entries 0, clipped to the effort limits.

    Args:
        gravity_torque: (n,) the torque holding the arm's weight.
        mass: (n, n) the mass matrix at the measured configuration.
        rates: (n,) the damping rates D [1/s].
        v: (n,) the joint velocities (finite).
        effort: (n,) the torque limits (inf where not clipped).
    """
    torque = gravity_torque - mass @ (rates * v)
    torque = np.where(np.isfinite(torque), torque, 0.0)
    return np.clip(torque, -effort, effort)
