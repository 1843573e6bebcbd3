"""Settings of Khatib's operational-space controller, and their checks."""

from __future__ import annotations

from dataclasses import dataclass

from oac_drake.core.operational_space import FirstParameters, check_first, stable_min_distance
from oac_drake.core.validation import (
    check_flag,
    check_joint_settings,
    check_number,
    check_optional_period,
    per_joint,
)
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.systems.qp_config import MAX_OBSTACLE_ROWS

#: Control period of a controller whose config leaves it to the builder [s].
DEFAULT_PERIOD = 0.001
#: The smallest rho_min [m]: the tangent below it has the stiffness
#: 3 eta / rho_min^4, already far beyond what a control period can follow at
#: a micrometre, and beyond the floats' range as rho_min nears 0.
MIN_DISTANCE = 1.0e-6


@dataclass(frozen=True)
class KhatibControllerConfig:
    """Settings of :class:`~oac_drake.systems.khatib_controller.KhatibController`.

    Every gain is an acceleration gain: the controller multiplies it by the
    arm's own inertia (Lambda for the task, M for the posture and the stop,
    the point's lambda for a repulsion), so the defaults suit any arm; the
    torque limits are the arm's effort limits.

    Attributes:
        period: control period [s]. None: the scenario's control period when
            a builder adds the controller, :data:`DEFAULT_PERIOD` when it is
            constructed directly.
        task_kp: K_p of the end-effector task [1/s^2].
        task_kd: K_v of the end-effector task [1/s].
        posture_kp: joint-space stiffness of the null-space posture
            T_null = M (kp (q_ref - q) - kd qdot) [1/s^2] (scalar or per
            joint, chain order).
        posture_kd: its damping [1/s]. For these four gains None (the
            default) derives them from the arm: the shipped arm's 900, 60, 25
            and 10 on the shipped arm, those bandwidths bounded by the
            actuators on another
            (:func:`~oac_drake.systems.default_gains.tracker_gains`).
        posture_reference: q_ref (chain order); the configuration at
            initialization if None.
        influence_distance: rho_0 [m], measured from the SOI boundary: rows
            with g below it are repelled; the wiring passes it to the
            ObstacleConstraintSystem.
        repulsion_gain: eta of the FIRST force f = eta (1/rho - 1/rho_0) / rho^2
            [m^4/s^2].
        min_distance: rho_min [m], in [:data:`MIN_DISTANCE`,
            ``influence_distance``): below it (and inside the SOI) the force
            continues as its tangent at rho_min, a spring of bounded
            stiffness. None: the distance at which the stiffness is
            (0.1 / period)^2 (:func:`~oac_drake.core.operational_space.stable_min_distance`).
        approach_damping: k_d [1/s] of the approach damping
            k_d max(-rho_dot, 0) (1 - rho/rho_0) added to the force.
        project_repulsion: pass the repulsion torques through the task's
            null-space projector N^T (the task keeps priority, obstacles are
            avoided with the redundancy only) instead of adding them as they
            are (Khatib 1986).
        limit_influence_distance: rho_0 of the joint-limit repulsion [rad, or
            m for a prismatic joint]: a joint closer than this to a limit is
            pushed away from it (0: no joint-limit repulsion).
        limit_gain: eta of the joint-limit repulsion [rad^4/s^2]; its
            rho_min and approach damping follow the obstacles' rules.
        max_obstacle_rows: rows of the constraint system: every pair within
            rho_0, closest first, up to this many (more: status OVERLOADED).
        inertia_conditioning: eigenvalues of J M^-1 J^T below this fraction of
            its largest are raised to it before Lambda is formed.
        max_row_inertia: cap of a repulsion row's inertia lambda [kg]; the
            arm's mass if None. A point the joints can hardly move along its
            normal (near an axis) has an inertia without bound and, uncapped,
            would take the whole effort budget.
        effort_limits: torque limits (chain order) [N m]; the arm's actuator
            effort limits if None.
        model_joint_damping: compensate the joints' viscous damping.
        stop_kd: damping of the damped stop after a FAULT,
            T = -tau_g - M kd qdot [1/s].
    """

    period: float | None = None
    task_kp: float | None = None
    task_kd: float | None = None
    posture_kp: float | tuple | None = None
    posture_kd: float | tuple | None = None
    posture_reference: tuple[float, ...] | None = None
    influence_distance: float = 0.08
    repulsion_gain: float = 1.0e-5
    min_distance: float | None = None
    approach_damping: float = 20.0
    max_obstacle_rows: int = 16
    project_repulsion: bool = False
    limit_influence_distance: float = 0.2
    limit_gain: float = 3.0e-3
    inertia_conditioning: float = 1.0e-4
    max_row_inertia: float | None = None
    effort_limits: tuple[float, ...] | None = None
    model_joint_damping: bool = True
    stop_kd: float = 20.0

    def __post_init__(self):
        check_optional_period(self.period)

    @property
    def repulsion(self) -> FirstParameters:
        """The FIRST shape for :func:`~oac_drake.core.operational_space.first_repulsion`.

        A ``min_distance`` of None is derived from the gain and the period
        (:data:`DEFAULT_PERIOD` if that is None too).
        """
        rho_min = self.min_distance
        if rho_min is None:
            period = DEFAULT_PERIOD if self.period is None else self.period
            rho_min = stable_min_distance(self.repulsion_gain, self.influence_distance, period)
        return FirstParameters(
            self.influence_distance, self.repulsion_gain, rho_min, self.approach_damping
        )

    @property
    def limit_repulsion(self) -> FirstParameters | None:
        """The joint-limit FIRST shape, None if ``limit_influence_distance`` is 0."""
        rho_0 = self.limit_influence_distance
        if rho_0 == 0:
            return None
        period = DEFAULT_PERIOD if self.period is None else self.period
        rho_min = stable_min_distance(self.limit_gain, rho_0, period)
        return FirstParameters(rho_0, self.limit_gain, rho_min, self.approach_damping)


def check_khatib_config(c: KhatibControllerConfig, n: int) -> None:
    """Refuses settings the controller of an n-joint arm cannot run with.

    Args:
        c: the settings.
        n: number of joints of the arm.

    Raises:
        InvalidInputError: naming the setting, what it must be and its value.
    """
    check_number(c.influence_distance, "influence_distance", low=0, low_open=True, unit="m")
    for name in (
        "repulsion_gain",
        "limit_gain",
        "limit_influence_distance",
        "approach_damping",
        "task_kp",
        "task_kd",
        "stop_kd",
    ):
        check_number(getattr(c, name), name, low=0)  # before rho_min is derived from them
    if c.min_distance is not None:
        check_number(
            c.min_distance,
            "min_distance",
            low=MIN_DISTANCE,
            high=c.influence_distance,
            high_open=True,
            unit="m",
        )
    elif c.repulsion.min_distance < MIN_DISTANCE:
        raise InvalidInputError(
            f"repulsion_gain {excerpt(c.repulsion_gain)} gives a min_distance of "
            f"{c.repulsion.min_distance:.3g} m, below {MIN_DISTANCE} m: raise the gain "
            "or give min_distance"
        )
    check_first(c.repulsion)
    limits = c.limit_repulsion
    if limits is not None:
        if limits.min_distance < MIN_DISTANCE:
            # rho_min = min(from the gain, rho_0 / 2): name the one that set it
            name = "limit_influence_distance"
            if limits.min_distance < 0.5 * limits.influence_distance:
                name = "limit_gain"
            raise InvalidInputError(
                f"{name} {excerpt(getattr(c, name))} gives the joint-limit repulsion a "
                f"min_distance of {limits.min_distance:.3g}, below {MIN_DISTANCE}: raise it "
                "(limit_influence_distance = 0: no joint-limit repulsion)"
            )
        check_first(limits)
    if c.max_row_inertia is not None:
        check_number(c.max_row_inertia, "max_row_inertia", low=0, low_open=True, unit="kg")
    check_number(
        c.inertia_conditioning, "inertia_conditioning", low=0, high=1, low_open=True, high_open=True
    )
    check_number(
        c.max_obstacle_rows, "max_obstacle_rows", low=0, high=MAX_OBSTACLE_ROWS, integer=True
    )
    check_flag(c.project_repulsion, "project_repulsion")
    check_flag(c.model_joint_damping, "model_joint_damping")
    for name in ("posture_kp", "posture_kd", "effort_limits", "posture_reference"):
        value = getattr(c, name)
        if value is not None:
            per_joint(value, 0.0, n, name)  # numbers, n or one, finite
    check_joint_settings(
        c,
        ("posture_kp", "posture_kd", "effort_limits", "posture_reference"),
        n,
        positive=("effort_limits",),
    )
