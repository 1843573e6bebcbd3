"""Settings of the "diffik" controller (Drake's DifferentialInverseKinematicsSystem)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InvalidInputError


@dataclass(frozen=True)
class DiffIkConfig:
    """Settings of the "diffik" controller.

    The defaults are those of the demo scenarios: a 50 ms collision horizon
    with obstacle prediction, and critically damped joint tracking at
    900 1/s^2 on every joint of the shipped arm. ``position_gain``,
    ``posture_gain`` and ``kp`` left None are derived from the arm
    (:func:`~oac_drake.systems.default_gains.with_arm_gains`): the shipped
    arm's 20, 1 and 900 on the shipped arm.

    Attributes:
        position_gain: K of the end-effector position correction [1/s].
        max_ee_speed: clamp on each component of the desired ee velocity [m/s].
        cartesian_qp_weight: weight G of the LeastSquaresCost against the
            JointCenteringCost (weight 1).
        posture_gain: JointCenteringCost gain toward the initial posture [1/s].
        collision_horizon: DiffIK's time step, the horizon of its
            CollisionConstraint [s]; None for the control period.
        predict_obstacles: give the checker each obstacle's centre predicted
            one ``collision_horizon`` ahead at its current velocity.
        influence_margin: influence distance minus safety distance [m].
        joint_limit_min_margin, joint_limit_influence_margin: the
            JointVelocityLimitConstraint's attenuation band near position
            limits [rad].
        kp, kd: joint-tracking gains of the inverse-dynamics controller; they
            are scaled by the mass matrix (units 1/s^2 and 1/s). kd None
            means critical damping, 2 sqrt(kp).
    """

    position_gain: float | None = None
    max_ee_speed: float = 1.0
    cartesian_qp_weight: float = 1.0e4
    posture_gain: float | None = None
    collision_horizon: float | None = 0.05
    predict_obstacles: bool = True
    influence_margin: float = 0.05
    joint_limit_min_margin: float = 0.0025
    joint_limit_influence_margin: float = 0.1
    kp: float | tuple | None = None
    kd: tuple | None = None

    def tracking_gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The joint-tracking gains for an n-joint arm.

        Args:
            n: number of joints.

        Returns:
            (kp, kd), each an n-vector.
        """
        if self.kp is None:
            raise InvalidInputError(
                "DiffIkConfig.kp is None: fill it in for the arm first "
                "(oac_drake.systems.default_gains.with_arm_gains)"
            )
        kp = np.broadcast_to(np.asarray(self.kp, dtype=float), (n,)).copy()
        kd = 2.0 * np.sqrt(kp) if self.kd is None else np.asarray(self.kd, dtype=float)
        return kp, np.broadcast_to(kd, (n,)).copy()
