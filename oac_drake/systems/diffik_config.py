"""Settings of the "diffik" controller (Drake's DifferentialInverseKinematicsSystem)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.core.validation import check_flag, check_number, check_numbers, per_joint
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
            are scaled by the mass matrix (units 1/s^2 and 1/s; a scalar or
            one per joint, kp > 0, kd >= 0). kd None means critical
            damping, 2 sqrt(kp).

    Raises:
        InvalidInputError: a setting of the wrong type or out of its range,
            named with its value.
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

    def __post_init__(self):
        # Checked here: Drake's own checks end in a SystemExit, and a NaN or
        # negative gain runs on into collisions.
        for name in ("position_gain", "posture_gain"):
            value = getattr(self, name)
            if value is not None:
                check_number(value, name, low=0, unit="1/s")
        check_number(self.max_ee_speed, "max_ee_speed", low=0, low_open=True, unit="m/s")
        check_number(self.cartesian_qp_weight, "cartesian_qp_weight", low=0)
        if self.collision_horizon is not None:
            check_number(
                self.collision_horizon, "collision_horizon", low=0, low_open=True, unit="s"
            )
        check_flag(self.predict_obstacles, "predict_obstacles")
        check_number(self.influence_margin, "influence_margin", low=0, low_open=True, unit="m")
        check_number(self.joint_limit_min_margin, "joint_limit_min_margin", low=0, unit="rad")
        check_number(
            self.joint_limit_influence_margin,
            "joint_limit_influence_margin",
            low=self.joint_limit_min_margin,
            low_open=True,  # Drake's rule
            unit="rad",
        )
        if self.kp is not None:
            # kp = 0 tracks nothing; kd = 2 sqrt(kp) needs kp >= 0.
            check_numbers(self.kp, "kp", low=0, low_open=True, unit="1/s^2")
        if self.kd is not None:
            check_numbers(self.kd, "kd", low=0, unit="1/s")

    def tracking_gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The joint-tracking gains for an n-joint arm.

        Args:
            n: number of joints.

        Returns:
            (kp, kd), each an n-vector.

        Raises:
            InvalidInputError: kp is None, or kp or kd is neither a scalar
                nor n values.
        """
        if self.kp is None:
            raise InvalidInputError(
                "DiffIkConfig.kp is None: fill it in for the arm first "
                "(oac_drake.systems.default_gains.with_arm_gains)"
            )
        kp = per_joint(self.kp, None, n, "kp")
        return kp, per_joint(self.kd, 2.0 * np.sqrt(kp), n, "kd")
