"""The settings of the potential-field baseline (:class:`PotentialController`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from oac_drake.core.potential import RepulsionParameters
from oac_drake.core.validation import check_flag, check_number, check_numbers, check_optional_period
from oac_drake.errors import InvalidInputError, excerpt

#: Control period of a controller whose config leaves it to the builder [s].
DEFAULT_PERIOD = 0.001


@dataclass(frozen=True)
class PotentialControllerConfig:
    """Settings of :class:`PotentialController`.

    Attributes:
        period: control period [s]. None: the scenario's control period when
            a builder adds the controller, :data:`DEFAULT_PERIOD` when it is
            constructed directly.
        task_gain: K_p of xdot_e = dX_d + K_p (X_d - X) [1/s].
        centering_gain: K_c of the joint-centering term [1/s] (scalar or per
            joint, chain order). For both, None (the default) derives them
            from the arm: the shipped arm's 20 and 1 on the shipped arm
            (:func:`~oac_drake.systems.default_gains.tracker_gains`).
        posture_reference: q_0 of the centering term (chain order); the
            configuration at initialization if None.
        influence_distance: d_i [m]: pairs with g = d_c - r_o below it are
            repelled; the wiring passes it to the ObstacleConstraintSystem.
        full_gain_distance: g at which alpha_h reaches 1 [m], in [0,
            ``influence_distance``).
        repulsion_speed: v_0, alpha_o at the SOI boundary (g = 0) [m/s].
        repulsion_exponent: p of alpha_o = v_0 ((d_i - g) / d_i)^p.
        max_repulsion_speed: cap of alpha_o [m/s].
        obstacle_feedforward: add max(0, u^T dX_o) (a moving obstacle's
            approach speed) to the requested normal speed.
        task_epsilon, task_damping: eps, lambda of the damped J_e^+ [m/rad].
        obstacle_epsilon, obstacle_damping: eps, lambda of the damped
            inverse of the obstacle rows [m/rad].
        velocity_scale: the joint velocity limits are scaled by this (<= 1).
        limit_gain: k_l of the position-limit velocity bound
            k_l (q_max - margin - q) [1/s].
        position_margin: margin inside the joint position limits [rad].
        max_clamped: at most this many joints (an int >= 0; more than the
            arm has are all of them) are fixed at a bound by joint clamping
            before the command is clipped.
        tracking_kp: joint-tracking gains of the inverse-dynamics controller
            the wiring adds (chain order) [1/s^2]; None: the wiring's default.
        tracking_kd: its damping [1/s]; None: critical damping 2 sqrt(kp).
        joint_limit_repulsion: repel the joints from their position limits
            as from obstacles: the wiring adds the joint-limit rows
            (g = distance to the limit - ``position_margin``, rows +-e_i,
            docs/limits.md) to the constraint system, and each row within the
            influence distance gets the same null-space repulsion as a
            critical point (rad/s instead of m/s).

    Raises:
        InvalidInputError: a setting of the wrong type or out of its range,
            named with its value (the per-joint lengths are checked against
            the arm by the controller and the wiring).
    """

    period: float | None = None
    task_gain: float | None = None
    centering_gain: float | tuple | None = None
    posture_reference: tuple[float, ...] | None = None
    influence_distance: float = 0.08
    full_gain_distance: float = 0.0
    repulsion_speed: float = 0.15
    repulsion_exponent: float = 2.0
    max_repulsion_speed: float = 0.5
    obstacle_feedforward: bool = True
    task_epsilon: float = 0.05
    task_damping: float = 0.05
    obstacle_epsilon: float = 0.05
    obstacle_damping: float = 0.05
    velocity_scale: float = 0.95
    limit_gain: float = 5.0
    position_margin: float = 0.02
    max_clamped: int = 4
    tracking_kp: float | tuple | None = None
    tracking_kd: float | tuple | None = None
    joint_limit_repulsion: bool = True

    def __post_init__(self):
        check_optional_period(self.period)
        if self.task_gain is not None:
            check_number(self.task_gain, "task_gain", low=0, unit="1/s")
        for name, low, open_ in (
            ("centering_gain", 0, False),
            ("tracking_kp", 0, True),  # no stiffness, no tracking: the arm would sag
            ("tracking_kd", 0, False),
        ):
            value = getattr(self, name)
            if value is not None:
                check_numbers(value, name, low=low, low_open=open_)
        if self.posture_reference is not None:
            _check_reference(self.posture_reference)
        check_number(self.influence_distance, "influence_distance", low=0, low_open=True, unit="m")
        # Negative: alpha_h would reach 1 only inside the obstacle.
        check_number(
            self.full_gain_distance,
            "full_gain_distance",
            low=0,
            high=self.influence_distance,
            high_open=True,
            unit="m",
        )
        for name in ("repulsion_speed", "max_repulsion_speed"):
            check_number(getattr(self, name), name, low=0, unit="m/s")
        check_number(self.repulsion_exponent, "repulsion_exponent", low=0, low_open=True)
        for name in ("task_epsilon", "task_damping", "obstacle_epsilon", "obstacle_damping"):
            check_number(getattr(self, name), name, low=0, unit="m/rad")
        check_number(self.velocity_scale, "velocity_scale", low=0, high=1, low_open=True)
        check_number(self.limit_gain, "limit_gain", low=0, low_open=True, unit="1/s")
        check_number(self.position_margin, "position_margin", low=0, unit="rad")
        check_number(self.max_clamped, "max_clamped", low=0, integer=True)
        for name in ("obstacle_feedforward", "joint_limit_repulsion"):
            check_flag(getattr(self, name), name)

    @property
    def repulsion(self) -> RepulsionParameters:
        """The repulsion shape for :func:`~oac_drake.core.potential.potential_velocity`."""
        return RepulsionParameters(
            self.influence_distance,
            self.full_gain_distance,
            self.repulsion_speed,
            self.repulsion_exponent,
            self.max_repulsion_speed,
        )


def _check_reference(value) -> None:
    """Finite numbers, one per joint (the arm checks how many)."""
    entries = value if isinstance(value, (list, tuple, np.ndarray)) else None
    if (
        entries is None
        or (isinstance(entries, np.ndarray) and entries.ndim != 1)
        or not all(isinstance(q, numbers.Real) and not isinstance(q, bool) for q in entries)
        or not np.isfinite(np.asarray(entries, float)).all()
    ):
        raise InvalidInputError(
            "posture_reference must be None or a list of finite joint angles [rad]; "
            f"got {excerpt(value)}"
        )
