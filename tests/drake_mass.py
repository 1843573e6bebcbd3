"""Drake's own mass matrix of an arm's joints: the reference the package's is tested against."""

from __future__ import annotations

import numpy as np

from oac_drake.model.arm import ArmKinematics


class DrakeMassMatrix:
    """The plant's ``CalcMassMatrix`` block of the arm's joints at q, in chain order."""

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


class DrakeBiasTorque(DrakeMassMatrix):
    """The plant's ``CalcBiasTerm - CalcGravityGeneralizedForces`` of the arm's joints at (q, v)."""

    def __init__(self, arm: ArmKinematics):
        super().__init__(arm)
        self._velocities = np.array(self._plant.GetVelocities(self._context, arm.model_instance))
        self._v_index = arm.velocity_indices
        self._columns = np.array([joint.velocity_start() for joint in arm.joints])

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v - tau_g(q) at ``q`` and ``v`` (n,), chain order."""
        self._positions[self._q_index] = q
        self._velocities[self._v_index] = v
        plant, context = self._plant, self._context
        plant.SetPositions(context, self._instance, self._positions)  # type: ignore[arg-type]  # pydrake stub
        plant.SetVelocities(context, self._instance, self._velocities)  # type: ignore[arg-type]  # pydrake stub
        bias = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
        return bias[self._columns]
