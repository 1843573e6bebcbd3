"""Settings of the QP obstacle controller, and their checks."""

from __future__ import annotations

from dataclasses import dataclass

from oac_drake.core.self_collision_rows import SelfCollisionSettings
from oac_drake.core.validation import (
    check_flag,
    check_joint_settings,
    check_number,
    check_numbers,
    check_optional_period,
    per_joint,
    task_dimension,
)
from oac_drake.errors import InvalidInputError, excerpt


@dataclass(frozen=True)
class QpControllerConfig:
    """Settings of :class:`QpController`.

    Attributes:
        period: control period [s]; 1 ms by default. None: the scenario's in
            a scenario diagram, 1 ms for a controller built alone.
        task_dimension: m = 3 (the end-effector position) or 6 (its full
            pose; orientation error as the adaptive controller's). None: the
            scenario's in a scenario diagram, 3 for a controller built alone;
            a scenario diagram refuses another value than its scenario's.
        task_kp: stiffness of the end-effector task acceleration [1/s^2]
            (orientation rows: [rad/s^2 per rad]).
        task_kd: damping of the end-effector task acceleration [1/s].
        posture_kp: joint-space stiffness of the null-space posture task
            [1/s^2] (scalar or per joint, chain order).
        posture_kd: joint-space damping of the posture task [1/s]. For these
            four gains None (the default) derives them from the arm: the
            shipped arm's 900, 60, 25 and 10 on the shipped arm, those
            bandwidths bounded by the actuators on another
            (:func:`~oac_drake.systems.default_gains.tracker_gains`).
        posture_reference: joint angles the posture task pulls towards
            (chain order); the configuration at initialization if None.
        slack_weight: weight w_s of the task slack ||s||^2 [(s^2/m)^2].
        posture_weight: weight w_p of the posture term [(s^2/rad)^2]; keep it
            many orders below ``slack_weight`` so that it only decides the
            redundant (null-space) motion.
        regularization: weight of ||qdd||^2, keeps the problem strictly
            convex in qdd [(s^2/rad)^2].
        barrier_k0: k0 of the barrier gdd + k1 gdot + k0 g >= 0 [1/s^2].
        barrier_k1: k1 of the barrier [1/s]. k0 = lambda^2, k1 = 2 lambda
            makes the barrier a critically damped second-order filter on g.
        influence_distance: pairs with g below this [m] get a barrier row;
            the wiring passes it to the ObstacleConstraintSystem.
        max_obstacle_rows: fixed number of barrier rows of the QP, an int in
            [0, :data:`MAX_OBSTACLE_ROWS`]. More pairs than this: the closest
            are kept and the overload is logged.
        position_horizon: horizon T_p of the joint position bounds [s] (both
            horizons within :data:`HORIZON_RANGE`): qdd
            keeps q + v T_p + qdd T_p^2 / 2 within the position limits.
        velocity_horizon: horizon T_v of the joint velocity bounds [s]: qdd
            keeps v + qdd T_v within the velocity limits.
        position_margin: the position limits are tightened by this [rad].
        velocity_scale: the velocity limits are scaled by this (<= 1).
        effort_limits: torque limits (chain order) [N m]; the actuators'
            effort limits if None.
        model_joint_damping: include the joints' viscous damping in the
            inverse dynamics, treated implicitly as in the discrete plant.
        stop_kd: joint damping of the damped stop after a solver failure or a
            fault [N m s/rad] (scalar or per joint, chain order), applied
            through the mass matrix at the arm's typical inertia
            (:mod:`~oac_drake.core.joint_hold`); None: the arm's defaults
            (:func:`~oac_drake.systems.default_gains.hold_gains`).
        infeasible_fallback: what a step does when the QP cannot be solved:
            "relax_barriers" (default) solves for the least barrier violation
            the joint and torque limits allow and then tracks within that
            (status BARRIERS_RELAXED); "damped_stop" applies the damped stop
            at once (status SOLVER_FAILED).
        barrier_relax_tolerance: a barrier relaxation below this [m/s^2, on
            the normalized rows] is solver noise, not a relaxation.
        barrier_relax_length: depth scale L [m] of the relaxation's weights
            exp(-g / L) (clipped to e^-7..e^7): a pair L deeper in its SOI
            weighs e times more.
        relaxed_tolerance: a step whose task-slack norm exceeds this [m/s^2]
            counts as relaxed (status RELAXED).
        eps_abs, eps_rel, max_iter, check_termination, adaptive_rho_interval,
        rho, scaling: OSQP settings. A fixed ``adaptive_rho_interval`` keeps
            the solves deterministic (OSQP's default ties it to the measured
            setup time); ``scaling`` is off because every row is normalized
            each step (OSQP's Ruiz scaling is computed once, at setup, and
            made the warm-started solves slower and less reliable). They
            follow OSQP's rules: ints where it takes ints, rho > 0, eps_abs
            and eps_rel >= 0 and not both 0, max_iter >= 1, scaling at most
            :data:`MAX_SCALING`.
        self_collision: barrier rows g = d - r_a - r_b - margin >= 0 that keep
            non-adjacent link capsules apart, among the obstacle pairs
            (docs/limits.md); None: none. A scenario diagram fits the
            capsules to the arm's collision geometry.

    Raises:
        InvalidInputError: ``period`` is not None and not a finite number > 0
            (the other settings: when the controller is built).
    """

    period: float | None = 0.001
    task_dimension: int | None = None
    task_kp: float | None = None
    task_kd: float | None = None
    posture_kp: float | tuple | None = None
    posture_kd: float | tuple | None = None
    posture_reference: tuple[float, ...] | None = None
    slack_weight: float = 1.0e6
    posture_weight: float = 1.0e-4
    regularization: float = 1.0e-8
    barrier_k0: float = 900.0
    barrier_k1: float = 60.0
    influence_distance: float = 0.08
    max_obstacle_rows: int = 16
    position_horizon: float = 0.1
    velocity_horizon: float = 0.02
    position_margin: float = 0.02
    velocity_scale: float = 0.95
    effort_limits: tuple[float, ...] | None = None
    model_joint_damping: bool = True
    stop_kd: float | tuple | None = None
    infeasible_fallback: str = "relax_barriers"
    barrier_relax_length: float = 0.02
    barrier_relax_tolerance: float = 1.0e-3
    relaxed_tolerance: float = 1.0e-6
    eps_abs: float = 1.0e-5
    eps_rel: float = 1.0e-5
    max_iter: int = 4000
    check_termination: int = 5
    adaptive_rho_interval: int = 25
    rho: float = 1.0
    scaling: int = 0
    self_collision: SelfCollisionSettings | None = None

    def __post_init__(self):
        # As the other controllers' configs: a bad period fails where it is written.
        check_optional_period(self.period)


#: The most barrier rows a config may ask for: the QP's matrices and the
#: drift memory are sized by it, and 1000 pairs are far more than any scene
#: needs with the closest kept.
MAX_OBSTACLE_ROWS = 1024
#: The horizons' range [s]: below it 2 / T_p^2 leaves the floats' range (and
#: the QP's), above it the bounds no longer restrain a step.
HORIZON_RANGE = (1.0e-6, 1.0e3)
#: The largest int OSQP takes (its OSQPInt is 32 bits).
OSQP_MAX_INT = 2**31 - 1
#: OSQP's Ruiz scaling converges in a few passes (its default is 10); a huge
#: count would only stall the setup.
MAX_SCALING = 100


def check_qp_config(c: QpControllerConfig, n: int) -> None:
    """Refuses settings the controller of an n-joint arm cannot run with.

    The OSQP settings get OSQP's own rules (its ``validate_settings``),
    checked here once instead of refused by OSQP at every step.

    Args:
        c: the settings.
        n: number of joints of the arm.

    Raises:
        InvalidInputError: naming the setting, what it must be and its value.
    """
    task_dimension(c.task_dimension)
    if c.period is not None:  # None: the scenario's, filled in by the builder
        check_number(c.period, "period", low=0, low_open=True, unit="s")
    check_number(c.slack_weight, "slack_weight", low=0, low_open=True)
    for name in ("position_horizon", "velocity_horizon"):
        check_number(getattr(c, name), name, low=HORIZON_RANGE[0], high=HORIZON_RANGE[1], unit="s")
    for name in (
        "task_kp",
        "task_kd",
        "posture_weight",
        "regularization",
        "barrier_k0",
        "barrier_k1",
        "influence_distance",
        "position_margin",
        "barrier_relax_tolerance",
        "relaxed_tolerance",
    ):
        check_number(getattr(c, name), name, low=0)
    if c.infeasible_fallback not in ("relax_barriers", "damped_stop"):
        raise InvalidInputError(
            "infeasible_fallback must be 'relax_barriers' or 'damped_stop'; "
            f"got {excerpt(c.infeasible_fallback)}"
        )
    check_number(c.barrier_relax_length, "barrier_relax_length", low=0, low_open=True, unit="m")
    check_number(c.velocity_scale, "velocity_scale", low=0, high=1, low_open=True)
    check_number(
        c.max_obstacle_rows, "max_obstacle_rows", low=0, high=MAX_OBSTACLE_ROWS, integer=True
    )
    check_flag(c.model_joint_damping, "model_joint_damping")
    if c.self_collision is not None and not isinstance(c.self_collision, SelfCollisionSettings):
        raise InvalidInputError(
            "self_collision must be None or a SelfCollisionSettings; "
            f"got {excerpt(c.self_collision)}"
        )
    _check_osqp_settings(c)
    for name in ("posture_kp", "posture_kd", "stop_kd", "effort_limits", "posture_reference"):
        value = getattr(c, name)
        if value is not None:
            per_joint(value, 0.0, n, name)  # numbers, n or one, finite
    # A negative stop damping would push the arm it should stop.
    if c.stop_kd is not None:
        check_numbers(c.stop_kd, "stop_kd", low=0, unit="N m s/rad")
    check_joint_settings(
        c,
        ("posture_kp", "posture_kd", "stop_kd", "effort_limits", "posture_reference"),
        n,
        positive=("effort_limits",),
    )


def _check_osqp_settings(c: QpControllerConfig) -> None:
    """OSQP's rules for the settings the config exposes, and ints where it takes ints."""
    check_number(c.eps_abs, "eps_abs", low=0)
    check_number(c.eps_rel, "eps_rel", low=0)
    if c.eps_abs == 0 and c.eps_rel == 0:
        raise InvalidInputError(
            "eps_abs and eps_rel must not both be 0 (OSQP refuses that); got 0 and 0"
        )
    # The least-violation QP runs 4 max_iter: that count must fit OSQP's int too.
    check_number(c.max_iter, "max_iter", low=1, high=OSQP_MAX_INT // 4, integer=True)
    for name in ("check_termination", "adaptive_rho_interval"):
        check_number(getattr(c, name), name, low=0, high=OSQP_MAX_INT, integer=True)
    check_number(c.rho, "rho", low=0, low_open=True)
    check_number(c.scaling, "scaling", low=0, high=MAX_SCALING, integer=True)


def osqp_settings(c: QpControllerConfig, relaxation: bool = False) -> dict:
    """OSQP settings of the task QP, or of the fallback's least-violation QP.

    The least-violation QP runs only on failing steps, on badly scaled data (a
    violation can reach 1e3 m/s^2 on one row and 0 on the next): it gets
    OSQP's own (Ruiz) scaling and four times the iterations.

    Args:
        c: the controller's settings.
        relaxation: the settings of the least-violation QP.

    Returns:
        Keyword arguments of ``osqp.OSQP.setup``.
    """
    settings = dict(
        warm_starting=True,
        polishing=False,
        verbose=False,
        eps_abs=float(c.eps_abs),
        eps_rel=float(c.eps_rel),
        max_iter=int(c.max_iter),
        check_termination=int(c.check_termination),
        adaptive_rho_interval=int(c.adaptive_rho_interval),
        rho=float(c.rho),
        scaling=int(c.scaling),
    )
    if relaxation:  # OSQP's default rho (0.1) and Ruiz scaling
        settings.update(max_iter=4 * int(c.max_iter), rho=0.1, scaling=10)
    return settings
