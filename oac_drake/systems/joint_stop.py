"""The arm model's side of the joint-space holds and stops: rates and mass matrices.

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
from oac_drake.model.arm import ArmKinematics


def damping_rates(kd, inertia: np.ndarray, period: float) -> np.ndarray:
    """(n,) damping rates D = kd / M̄ [1/s], at most :data:`MAX_DAMPING_STEP` / ``period``.

    Args:
        kd: (n,) or scalar joint damping [N m s / rad].
        inertia: (n,) the arm's typical inertia M̄
            (:meth:`~oac_drake.model.arm.ArmKinematics.joint_inertias`).
        period: the control period [s].
    """
    return np.minimum(np.asarray(kd, dtype=float) / inertia, MAX_DAMPING_STEP / period)


class MassMatrixAt:
    """The arm model's (n, n) mass matrix at configurations in chain order, on its own context.

    For the holds and stops: the positions are written into a buffer kept for
    the purpose and the block of the arm's joints is a view where they are
    one block of the plant's velocities.
    """

    def __init__(self, arm: ArmKinematics):
        plant = arm.plant
        self._plant, self._instance = plant, arm.model_instance
        self._context = plant.CreateDefaultContext()
        self._positions = np.array(plant.GetPositions(self._context, arm.model_instance))
        self._q_index = arm.position_indices
        columns = np.array([joint.velocity_start() for joint in arm.joints])
        start = int(columns[0])
        if np.array_equal(columns, np.arange(start, start + columns.size)):
            self._take: tuple = (slice(start, start + columns.size),) * 2
        else:
            self._take = np.ix_(columns, columns)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """M at ``q`` (n,), chain order; ``q`` must be finite."""
        self._positions[self._q_index] = q
        self._plant.SetPositions(self._context, self._instance, self._positions)  # type: ignore[arg-type]  # pydrake stub
        return self._plant.CalcMassMatrix(self._context)[self._take]
