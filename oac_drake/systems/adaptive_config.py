"""Settings of the adaptive configuration controller and their arm-dependent defaults."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from oac_drake.core.active_set import check_policy
from oac_drake.core.adaptive_law import AdaptiveGains
from oac_drake.core.joint_limit_rows import JointLimitRows, check_braking
from oac_drake.core.self_collision_rows import SelfCollisionSettings
from oac_drake.core.speed_governor import SpeedGovernor
from oac_drake.core.validation import (
    check_flag,
    check_number,
    check_numbers,
    check_optional_period,
    task_dimension,
)
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.default_gains import joint_limit_row_scales, posture_gains
from oac_drake.systems.posture_joints import arm_posture_joints, default_posture_joints

#: Control period of a controller whose config leaves it to the builder [s].
DEFAULT_PERIOD = 0.001


#: The rows whose dampers ``posture_damping_step`` bounds (``damping_step_rows``).
DAMPING_STEP_ROWS = ("posture", "all")


@dataclass(frozen=True)
class AdaptiveControllerConfig:
    """Settings of :class:`AdaptiveController`.

    Attributes:
        task_dimension: m = 3 (end-effector position) or 6 (full pose).
            None: the scenario's in a scenario diagram, 3 for a controller
            built alone; a scenario diagram refuses another value than its
            scenario's.
        task: gains of the end-effector rows (stiff). None: the arm's
            defaults (:func:`~oac_drake.systems.default_gains.task_gains`,
            and for the orientation rows of m = 6
            :func:`~oac_drake.systems.default_gains.orientation_gains`).
        posture: gains of the posture rows (soft; per row allowed, in the
            order of ``posture_joints``). None: :func:`default_posture_gains`
            for the arm.
        constraint: gains of the obstacle-constraint rows (stiff). None: the
            arm's defaults
            (:func:`~oac_drake.systems.default_gains.constraint_gains`).
        posture_joints: chain indices of the joints whose angles fill the r
            redundant rows, highest priority first. Active constraints displace
            them from the end of this list. None: a default for 7 joints.
        posture_reference: target angles of those joints, within their
            position limits; the initial configuration if None.
        period: control period [s]. None: the scenario's control period
            when a builder adds the controller, :data:`DEFAULT_PERIOD` when
            it is constructed directly.
        hold_kp, hold_kd, hold_ki: joint-space gains (>= 0) of the hold
            used after an abort or a fault (:mod:`~oac_drake.core.joint_hold`;
            per joint, chain order, or scalars). None: the arm's defaults
            (:func:`~oac_drake.systems.default_gains.hold_gains`; ki = kp /
            :data:`~oac_drake.core.joint_hold.HOLD_INTEGRAL_TIME`);
            hold_ki = 0: no integral, the hold rests on the model's gravity.
        saturate: clip torques to the actuators' effort limits.
        overload_policy: what more than r active pairs do. None (default):
            what the constraint system's flags say (its policy, with its
            rows), and "abort" when it passes more than r pairs unflagged (a
            constraint system with more rows than this controller);
            "abort" or "closest" to decide here whatever the flags say.
        resume_posture_in_place: when a constraint gives a posture row back,
            that posture task's target becomes the joint's current angle
            (its integrals are the stored ones). False: it resumes its old
            target, which pulls the link back toward the obstacle.
        obstacle_constraints: False leaves the controller's
            ``active_constraints`` input unconnected in a scenario diagram
            (the "none" baseline: the same controller, blind to obstacles).
        activation_zone: width [m] of the zone outside each SOI across which
            a pair's constraint row is weighed in (0 at the zone's outer edge,
            1 at the SOI boundary) while the posture row it displaces is
            weighed out, with a damper on the approach speed throughout. 0:
            the patent's switch at the boundary (eq. 12), which steps the
            torque each time a link crosses it. Only pairs inside their SOI
            count for the overload policy: a pair only within the zone never
            aborts the task or reports OVERLOADED.
        zone_lead: T [s]: an obstacle pair's zone is widened by T times its
            approach speed, up to ``widest_zone``, so that a fast link meets
            its approach damper from farther out and over a longer way
            (docs/smooth_avoidance.md). 0: every zone is ``activation_zone``.
        widest_zone: the widest a zone gets [m] (the constraint system's
            influence distance: ``AdaptiveController.activation_zone``); a
            value below ``activation_zone`` counts as ``activation_zone``.
        start_ramp: [s] over which the constraint rows' rates come in from
            the controller's initialization (the time in its state's
            ``start_time`` slot), so that a pair already moving in the zone
            does not meet the full approach damper in the first step. 0, or
            an activation zone of 0: no ramp.
        speed_governor: bounds each joint's speed below its velocity limit
            and brakes it before its position limits
            (:class:`~oac_drake.core.speed_governor.SpeedGovernor`, its
            settings); None: no governor.
        joint_limit_constraints: keep the joints off their position limits
            with constraint rows g = theta - theta_min - margin >= 0 and
            g = theta_max - theta - margin >= 0 in the same active set as the
            obstacle pairs (docs/limits.md). Like obstacle rows, they reach
            the controller only with ``obstacle_constraints``, and through
            its constraint system's ``extra_rows``
            (:func:`~oac_drake.systems.arm_limit_sources.adaptive_arm_limit_sources`;
            a scenario diagram wires them). Off by default (a scenario's
            ``arm_limit_rows`` turns them on): docs/limits.md says what they cost.
        joint_limit_margin: the joint-limit rows' influence margin [rad, or m
            for a prismatic joint] (scalar or per joint, chain order); None:
            3 % of each joint's range, within [0.01, 0.2] and at most a
            quarter of it (:func:`~oac_drake.core.joint_limit_rows.default_joint_limit_margins`).
        joint_limit_braking: (start, full) [s]: a joint turning toward a
            limit has its row weighed in by its time to reach the limit as
            well as by its distance, from ``start`` seconds before it would
            reach it to ``full`` seconds before, so that a fast joint is
            braked early and over that time rather than within the zone's
            few millimetres (``braking`` of
            :class:`~oac_drake.core.joint_limit_rows.JointLimitRows`,
            docs/limits.md). None, or an activation zone of 0: by distance
            only.
        self_collision: keep non-adjacent link capsules apart with constraint
            rows g = d - r_a - r_b - margin >= 0 in the same active set
            (docs/limits.md); None: no self-collision rows. The capsules are
            fitted to the arm's collision geometry, by a scenario diagram or
            by ``adaptive_arm_limit_sources`` with the arm's SceneGraph.
        start_torque: the torque the controller takes over at its start, as
            the bias d(0) of its rows (:mod:`~oac_drake.systems.adaptive_start`):
            "gravity" (default) the torque that holds the arm model at rest
            at the start configuration, "zero" the patent's d(0) = 0, or n
            joint torques [N m] in chain order (e.g. measured at switch-on).
        posture_damping_step: the most of a joint velocity that the posture
            rows' dampers may take out in one control period on the arm's
            lightest mode at the measured configuration: period *
            lambda_max(M(q)^-1 D) <= this, D the posture rows' damping, M the
            arm model's mass matrix (:mod:`~oac_drake.core.discrete_damping`).
            A damper sampled once a period diverges past 2, and past 1 if
            its torque acts a period late (a loop with a period of delay
            between the state read and the torque applied, as on many real
            arms' drives); where the arm is light (an elbow stretched
            straight) the shipped arm's posture damping would pass either.
            The default, 1, holds with up to a period of delay; with L
            periods the limit is 2 sin(pi / (4 L + 2)) (0.618 for L = 2).
            In [0, 2); 0 leaves the damping as adapted, and the step reads
            no model.
        damping_step_rows: which rows' dampers that bound holds:
            "posture" (the posture rows', joint dampers) or "all" (every
            row's together, task and constraint rows included: J_y^T
            diag(w K_v) J_y against M). With a period of delay the rows'
            dampers add up past the bound where the posture rows' alone do
            not (docs/method.md, "A period of delay"); "all" keeps that
            loop stable, at some smoothness where a row swaps in.
        swap_transfer_time: [s] over which a torque step is faded out
            where the kept rows change pairs in one step (one pair's row
            gives way to another's: a candidate passing the r-th closest
            under the cap, or a pair moving to the next link at a joint).
            The new rows start from fresh integrals and other Jacobians, so
            the law's torque jumps; the step keeps the previous torque, and
            the difference fades linearly to zero over this time, after the
            law (its integrals do not see it): a bumpless transfer. One
            starts only while no pair is inside its SOI (then the rows'
            answer is not held back; one under way fades out), so never
            without an activation zone, where every active pair is inside.
            0 passes the jump on.

    Raises:
        InvalidInputError: ``period`` is not None and not a finite number > 0,
            or another setting of the wrong type or out of its range (those
            that depend on the arm: when the controller is built).
    """

    task_dimension: int | None = None
    task: AdaptiveGains | None = None
    posture: AdaptiveGains | None = None
    constraint: AdaptiveGains | None = None
    posture_joints: tuple[int, ...] | None = None
    posture_reference: tuple[float, ...] | None = None
    period: float | None = None
    hold_kp: float | tuple | None = None
    hold_kd: float | tuple | None = None
    hold_ki: float | tuple | None = None
    saturate: bool = True
    overload_policy: str | None = None
    resume_posture_in_place: bool = True
    obstacle_constraints: bool = True
    activation_zone: float = 0.03
    zone_lead: float = 0.1
    widest_zone: float = 0.09
    start_ramp: float = 0.05
    speed_governor: SpeedGovernor | None = SpeedGovernor()
    joint_limit_constraints: bool = False
    joint_limit_margin: float | tuple | None = None
    joint_limit_braking: tuple[float, float] | None = (0.2, 0.05)
    self_collision: SelfCollisionSettings | None = None
    start_torque: str | tuple = "gravity"
    posture_damping_step: float = 1.0
    damping_step_rows: str = "posture"
    swap_transfer_time: float = 0.02

    def __post_init__(self):
        check_optional_period(self.period)
        for name in ("hold_kp", "hold_kd", "hold_ki"):
            # Length and rate are checked against the arm (adaptive_hold); "1"
            # or True would pass numpy's float conversion there.
            if getattr(self, name) is not None:
                check_numbers(getattr(self, name), name, low=0.0)
        for name in ("task", "posture", "constraint"):
            gains = getattr(self, name)
            if gains is not None and not isinstance(gains, AdaptiveGains):
                raise InvalidInputError(
                    f"{name} must be None (the arm's defaults) or an AdaptiveGains; "
                    f"got {excerpt(gains)}"
                )
        for name in (
            "saturate",
            "resume_posture_in_place",
            "obstacle_constraints",
            "joint_limit_constraints",
        ):
            check_flag(getattr(self, name), name)
        if self.self_collision is not None and not isinstance(
            self.self_collision, SelfCollisionSettings
        ):
            raise InvalidInputError(
                "self_collision must be None or a SelfCollisionSettings; "
                f"got {excerpt(self.self_collision)}"
            )
        step = self.posture_damping_step
        if not (
            isinstance(step, (int, float))
            and not isinstance(step, bool)
            and math.isfinite(step)
            and 0.0 <= step < 2.0
        ):
            raise InvalidInputError(
                f"posture_damping_step must be a number in [0, 2) (0: no bound); got {step!r}"
            )
        if self.damping_step_rows not in DAMPING_STEP_ROWS:
            raise InvalidInputError(
                f"damping_step_rows must be one of {list(DAMPING_STEP_ROWS)}; "
                f"got {excerpt(self.damping_step_rows)}"
            )
        zone = self.activation_zone
        if not (isinstance(zone, (int, float)) and math.isfinite(zone) and zone >= 0.0):
            raise InvalidInputError(
                f"activation_zone must be a finite distance >= 0 [m]; got {zone!r}"
            )
        check_number(self.zone_lead, "zone_lead", low=0.0, unit="s")
        check_number(self.widest_zone, "widest_zone", low=0.0, unit="m")
        check_number(self.start_ramp, "start_ramp", low=0.0, unit="s")
        check_number(self.swap_transfer_time, "swap_transfer_time", low=0.0, unit="s")
        governor = self.speed_governor
        if governor is not None and not isinstance(governor, SpeedGovernor):
            raise InvalidInputError(
                f"speed_governor must be a SpeedGovernor or None; got {excerpt(governor)}"
            )
        braking = self.joint_limit_braking
        if braking is not None:
            try:
                check_braking((1.0, *braking))
            except (InvalidInputError, TypeError):
                raise InvalidInputError(
                    "joint_limit_braking must be None or (start, full) [s] with "
                    f"0 < full < start; got {braking!r}"
                ) from None


def default_posture_gains(
    arm: ArmKinematics, joints, task_dimension: int = 3, period: float = DEFAULT_PERIOD
) -> AdaptiveGains:
    """Gains of the posture rows of ``joints`` (in that order) on ``arm``.

    Soft rows with a slowly adapting bias: the shipped arm's table, or gains
    derived from the arm's self-motion inertia and gravity
    (:func:`~oac_drake.systems.default_gains.posture_gains`).
    """
    return posture_gains(arm, joints, task_dimension, period)


def checked_posture_joints(
    config: AdaptiveControllerConfig, n: int, arm: ArmKinematics | None = None, samples=None
) -> tuple[int, ...]:
    """The posture joints ``config`` gives an arm of ``n`` joints, checked.

    Where ``config`` names none: :func:`~oac_drake.systems.posture_joints.arm_posture_joints`
    of ``arm`` (over its ``samples``, taken if None), or without an arm
    :func:`default_posture_joints`.

    Raises:
        InvalidInputError: a task dimension other than 3 or 6, no redundancy,
            an unknown overload policy, posture joints that are not r = n - m
            distinct joint indices, or a posture reference that is not r
            numbers.
    """
    m = task_dimension(config.task_dimension)
    if n <= m:
        raise InvalidInputError(
            f"the arm has {n} joints: no redundancy for a task of dimension {m}"
        )
    if config.overload_policy is not None:
        check_policy(config.overload_policy)
    r = n - m
    joints = config.posture_joints
    if joints is not None and (
        not isinstance(joints, (list, tuple, range, np.ndarray))
        or (isinstance(joints, np.ndarray) and joints.ndim != 1)
        or not all(isinstance(j, numbers.Integral) and not isinstance(j, bool) for j in joints)
    ):
        raise InvalidInputError(
            f"posture_joints must be None or a list of {r} joint indices; got {excerpt(joints)}"
        )
    posture = tuple(int(j) for j in joints) if joints is not None else ()
    if not posture:
        posture = (
            default_posture_joints(n, m) if arm is None else arm_posture_joints(arm, m, samples)
        )
    if len(posture) != r or len(set(posture)) != r or not all(0 <= j < n for j in posture):
        raise InvalidInputError(
            f"posture_joints must list {r} distinct joint indices in [0, {n}); got {posture}"
        )
    reference = config.posture_reference
    if reference is not None and (
        not isinstance(reference, (list, tuple, np.ndarray))
        or (isinstance(reference, np.ndarray) and reference.ndim != 1)
        or len(reference) != r
        or not all(isinstance(q, numbers.Real) and not isinstance(q, bool) for q in reference)
        or not np.isfinite(np.asarray(reference, dtype=float)).all()
    ):
        raise InvalidInputError(
            f"posture_reference must be None or {r} finite angles, one per posture joint "
            f"{posture}; got {excerpt(reference)}"
        )
    return posture


def check_arm_settings(
    config: AdaptiveControllerConfig, arm: ArmKinematics, posture: tuple[int, ...]
) -> None:
    """Refuses the settings ``arm`` cannot take, when the controller is built.

    ``posture`` is the controller's posture joints (:func:`checked_posture_joints`).

    A posture reference outside its posture joints' position limits: a
    target the joint cannot reach is pulled at for the whole run, and drags
    the task off with status OK (146 mm rms at 1e6 rad on the shipped arm).
    With ``joint_limit_constraints``, a margin the arm's joints cannot take
    (the rows themselves are the constraint system's: they are checked here
    too, so that a bad margin is refused whoever wires them).

    Raises:
        InvalidInputError: naming the joint, the value and its limits; or what
            :class:`JointLimitRows` refuses.
    """
    if config.joint_limit_constraints:
        joint_limit_rows(config, arm)
    if config.posture_reference is None:
        return
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    for joint, value in zip(posture, config.posture_reference):
        if value < lower[joint] or value > upper[joint]:  # NaN is neither
            raise InvalidInputError(
                f"posture_reference for joint {joint} ({arm.joints[joint].name()}) is "
                f"{float(value):.6g}, outside its position limits [{lower[joint]:.4g}, "
                f"{upper[joint]:.4g}]"
            )


def joint_limit_rows(
    config: AdaptiveControllerConfig, arm: ArmKinematics, nominal: ArmKinematics | None = None
) -> JointLimitRows | None:
    """The joint-limit rows ``config`` asks for on ``arm``, or None when they are off.

    The rows are scaled to the constraint gains by the inertia of the joints
    of ``nominal`` (``arm`` if None): the arm the controller's gains come from
    (:func:`~oac_drake.systems.default_gains.joint_limit_row_scales`).

    Raises:
        InvalidInputError: a margin that is negative, not finite, or wider
            than half a joint's range.
    """
    if not config.joint_limit_constraints:
        return None
    braking = None
    if config.joint_limit_braking is not None and config.activation_zone > 0.0:
        braking = (config.activation_zone, *config.joint_limit_braking)
    rows = JointLimitRows(
        arm.lower_position_limits(),
        arm.upper_position_limits(),
        config.joint_limit_margin,
        joint_limit_row_scales(nominal or arm),
        braking,
    )
    rows.built_for = arm.signature()
    return rows


def zone_lead(config: AdaptiveControllerConfig) -> tuple[float, float]:
    """(T, widest): the zones' widening by approach speed; none without a zone."""
    if config.activation_zone <= 0.0 or config.zone_lead <= 0.0:
        return (0.0, 0.0)
    return (float(config.zone_lead), max(float(config.widest_zone), config.activation_zone))


def governor_arrays(
    config: AdaptiveControllerConfig, arm: ArmKinematics
) -> tuple[np.ndarray, np.ndarray]:
    """The speed governor's per-joint limits (4, n) and settings (5,) on ``arm``.

    The defaults' when the governor is off: the compiled step takes them either way.
    """
    governor = config.speed_governor or SpeedGovernor()
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    return governor.limits(lower, upper, arm.velocity_limits()), governor.as_array()
