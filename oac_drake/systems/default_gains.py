"""Default gains of the controllers, for any arm.

The shipped arm (recognised by its model file, :func:`is_shipped_arm`) keeps
the tables it was tuned with, at the period they were tuned at
(:data:`SHIPPED_TUNING_PERIOD`). Any other arm, or the shipped one at another
period, gets gains derived from its own
mass matrix, gravity and effort limits (:mod:`oac_drake.systems.arm_gains`,
reasoning in docs/robots.md). A derived gain is a starting point that keeps
the loop stable on that arm, not a tuning: a user's arm deserves its own.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from oac_drake.core.adaptive_law import AdaptiveGains
from oac_drake.model.arm import ArmKinematics, is_shipped_arm
from oac_drake.systems.arm_gains import (
    SHIPPED_TASK_MASS,
    ArmSample,
    TrackerGains,
    derived_hold_gains,
    derived_tracker_gains,
    derived_tracking_kp,
    sample_arm,
    task_mass,
    task_row_scale,
)
from oac_drake.systems.posture_derivation import derived_posture_gains

#: Hold after an abort (adaptive) and damped stop (QP), shipped 7-joint arm.
SHIPPED_HOLD_KP = (200.0, 200.0, 100.0, 100.0, 20.0, 20.0, 5.0)
SHIPPED_HOLD_KD = (40.0, 40.0, 20.0, 20.0, 2.0, 2.0, 0.5)
#: Initial posture gains (kp0, kv0) of the adaptive controller, by joint. The
#: damping is heavy on purpose: it damps the self-motion that a constraint row
#: leaves unseen when it takes a posture row's place (docs/smooth_avoidance.md).
#: Every kv0 stays under the discrete bound 2 M_jj / period of the joint's own
#: inertia (joint 2: 32 against 50 N m s/rad; joint 6: 0.78 against 1.6).
SHIPPED_POSTURE = {6: (4.0, 0.78), 4: (20.0, 6.0), 5: (20.0, 6.0), 2: (60.0, 32.0)}
#: Bias adaptation rate and rate weight of the adaptive posture rows.
POSTURE_K_BIAS = 400.0
POSTURE_WV = 0.05
#: Joint-tracking acceleration gains of the shipped arm's "potential" pipeline
#: [1/s^2], lower towards the wrist.
SHIPPED_TRACKING_KP = (900.0, 900.0, 400.0, 400.0, 100.0, 100.0, 30.0)
#: The QP's and khatib's task (kp, kd) and posture (kp, kd) acceleration gains,
#: the potential task and centering gains and diffik's position and posture
#: gains, as tuned on the shipped arm.
SHIPPED_TASK_KP, SHIPPED_TASK_KD = 900.0, 60.0
SHIPPED_POSTURE_KP, SHIPPED_POSTURE_KD = 25.0, 10.0
SHIPPED_TASK_VELOCITY_GAIN, SHIPPED_CENTERING_GAIN = 20.0, 1.0
#: Diffik's joint tracking on the shipped arm [1/s^2], every joint.
SHIPPED_DIFFIK_KP = 900.0
#: Config fields each tracker's gains fill when left None, by TrackerGains field.
_TRACKER_FIELDS = {
    "task_kp": "task_kp",
    "task_kd": "task_kd",
    "posture_kp": "posture_kp",
    "posture_kd": "posture_kd",
    "task_gain": "task_velocity_gain",
    "position_gain": "task_velocity_gain",
    "centering_gain": "centering_gain",
    "posture_gain": "centering_gain",
}


def shipped_task_gains() -> AdaptiveGains:
    """The adaptive task rows' gains as tuned on the shipped arm."""
    return AdaptiveGains(
        kp0=10000.0,
        kv0=400.0,
        k=(4.0e4, 0.0, 0.0, 0.0, 0.0, 2.0e3),
        h=(0.0,) * 6,
        wp=1.0,
        wv=0.05,
    )


def shipped_constraint_gains() -> AdaptiveGains:
    """The adaptive obstacle-constraint rows' gains as tuned on the shipped arm."""
    return AdaptiveGains(
        kp0=40000.0, kv0=2000.0, k=(2.0e5, 0.0, 0.0, 0.0, 0.0, 0.0), wp=1.0, wv=0.02
    )


#: The control period [s] the shipped arm's tables were tuned at. At another
#: its rows' gains are derived as any arm's are: the tables' dampers, sampled
#: every 4 ms, pass their discrete bound and the loop rings.
SHIPPED_TUNING_PERIOD = 0.001


def shipped_tables(arm: ArmKinematics, period: float) -> bool:
    """Whether ``arm`` at control ``period`` [s] takes the shipped arm's hand-tuned tables."""
    return is_shipped_arm(arm) and abs(period - SHIPPED_TUNING_PERIOD) <= 1e-12


def gains_task_mass(arm: ArmKinematics, samples: list[ArmSample]) -> float:
    """The task mass m [kg] the task and constraint gains are a bandwidth on.

    The shipped arm's :data:`~oac_drake.systems.arm_gains.SHIPPED_TASK_MASS`
    (its gains were tuned on it); another arm's typical tip task mass over
    ``samples`` (:func:`~oac_drake.systems.arm_gains.task_mass`).
    """
    return SHIPPED_TASK_MASS if is_shipped_arm(arm) else task_mass(samples)[0]


def _one_gain(value: float | tuple) -> float:
    """A gain that every task row shares, as a number (the task tables give one)."""
    if isinstance(value, tuple):
        raise TypeError(f"a task gain is one number for all task rows; got {value!r}")
    return float(value)


def _scaled(gains: AdaptiveGains, arm: ArmKinematics, period: float, samples) -> AdaptiveGains:
    """``gains`` scaled to the arm by :func:`~oac_drake.systems.arm_gains.task_row_scale`."""
    kp0, kv0 = _one_gain(gains.kp0), _one_gain(gains.kv0)
    scale = task_row_scale(arm, period, kp0, kv0, samples)
    return AdaptiveGains(
        kp0=kp0 * scale.stiffness,
        kv0=kv0 * scale.damping,
        k=tuple(float(k) * scale.stiffness for k in gains.k),
        h=gains.h,
        wp=gains.wp,
        wv=gains.wv,
    )


def task_gains(
    arm: ArmKinematics, period: float, samples: list[ArmSample] | None = None
) -> AdaptiveGains:
    """The adaptive task rows' gains: the shipped arm's, scaled to the arm's task mass."""
    if shipped_tables(arm, period):
        return shipped_task_gains()
    return _scaled(shipped_task_gains(), arm, period, samples)


def orientation_gains(
    arm: ArmKinematics, period: float, samples: list[ArmSample] | None = None
) -> AdaptiveGains:
    """The gains of the orientation rows of a full-pose task (m = 6) [N m/rad, ...].

    The task rows' gains, scaled from the task mass they were set for to the
    tip's rotational inertia Lambda_w = (J_w M^-1 J_w^T)^-1 (the median of its
    eigenvalues' geometric mean over the samples): the same bandwidth for the
    rotation as for the position. On the smallest eigenvalue seen, kv0 is
    kept at most half the discrete bound 2 Lambda_w / period, and kp0 at
    most kv0 / period (see :func:`~oac_drake.systems.arm_gains.task_row_scale`).
    """
    samples = samples or sample_arm(arm)
    position = task_gains(arm, period, samples)
    mass = gains_task_mass(arm, samples)
    typical, smallest = [], np.inf
    for sample in samples:
        axes = arm.forward.chain_points(sample.q)[1]
        J_w = np.where(arm.prismatic[:, None], 0.0, axes).T
        mobility = np.linalg.eigvalsh(J_w @ np.linalg.solve(sample.mass, J_w.T))
        if mobility.min() <= 1e-9 * mobility.max():  # a singular pose: no rotational inertia
            continue
        eigenvalues = 1.0 / mobility
        typical.append(float(np.exp(np.mean(np.log(eigenvalues)))))
        smallest = min(smallest, float(eigenvalues.min()))
    scale = float(np.median(typical)) / mass
    kp0, kv0 = _one_gain(position.kp0), _one_gain(position.kv0)
    damping = min(scale, smallest / period / kv0)
    stiffness = min(scale, damping * kv0 / (period * kp0))  # as task_row_scale's
    return AdaptiveGains(
        kp0=kp0 * stiffness,
        kv0=kv0 * damping,
        k=tuple(float(k) * stiffness for k in position.k),
        h=position.h,
        wp=position.wp,
        wv=position.wv,
    )


def constraint_gains(
    arm: ArmKinematics, period: float, samples: list[ArmSample] | None = None
) -> AdaptiveGains:
    """The adaptive constraint rows' gains, scaled as the task rows' are.

    A constraint row pushes a point of the arm as a task row pushes the tip,
    through the same arm, so the same mass ratio and effort bound apply.
    """
    if shipped_tables(arm, period):
        return shipped_constraint_gains()
    return _scaled(shipped_constraint_gains(), arm, period, samples)


def hold_gains(arm: ArmKinematics, period: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per joint (chain order) of a joint-space hold or stop."""
    if shipped_tables(arm, period):
        return np.array(SHIPPED_HOLD_KP), np.array(SHIPPED_HOLD_KD)
    return derived_hold_gains(arm, period)


def posture_gains(
    arm: ArmKinematics,
    joints,
    task_dimension: int = 3,
    period: float = 0.001,
    samples: list[ArmSample] | None = None,
) -> AdaptiveGains:
    """Gains of the adaptive controller's posture rows of ``joints``, in that order.

    Soft rows with a slowly adapting bias; on the shipped arm its table, on
    another arm :func:`~oac_drake.systems.posture_derivation.derived_posture_gains`.
    """
    if shipped_tables(arm, period) and all(j in SHIPPED_POSTURE for j in joints):
        kp0 = tuple(SHIPPED_POSTURE[j][0] for j in joints)
        kv0 = tuple(SHIPPED_POSTURE[j][1] for j in joints)
        k_bias: float | tuple = POSTURE_K_BIAS
    else:
        derived = derived_posture_gains(
            arm, joints, task_dimension, period, POSTURE_K_BIAS, POSTURE_WV, samples
        )
        kp0, kv0, k_bias = derived.kp0, derived.kv0, derived.k_bias
    zeros = (0.0,) * len(joints)
    k = (k_bias, zeros, zeros, zeros, zeros, zeros) if isinstance(k_bias, tuple) else None
    return AdaptiveGains(
        kp0=kp0,
        kv0=kv0,
        k=k if k is not None else (POSTURE_K_BIAS, 0.0, 0.0, 0.0, 0.0, 0.0),
        wp=1.0,
        wv=POSTURE_WV,
    )


def tracking_kp(arm: ArmKinematics) -> np.ndarray:
    """Joint-tracking acceleration gains [1/s^2] of the velocity-command pipelines."""
    if is_shipped_arm(arm):
        return np.array(SHIPPED_TRACKING_KP)
    return derived_tracking_kp(arm)


def arm_samples(
    arm: ArmKinematics, period: float = SHIPPED_TUNING_PERIOD
) -> list[ArmSample] | None:
    """The samples the derivations share, or None where the shipped arm's tables are used."""
    return None if shipped_tables(arm, period) else sample_arm(arm)


def joint_limit_row_scales(
    arm: ArmKinematics, samples: list[ArmSample] | None = None
) -> np.ndarray:
    """The lever rho_i [m per rad] that puts joint i's limit rows on the constraint gains' scale.

    The constraint rows' gains are a bandwidth on the task mass m (the shipped
    arm's :data:`~oac_drake.systems.arm_gains.SHIPPED_TASK_MASS`, another
    arm's own). A joint-limit row pushes one joint, of inertia I_i =
    1 / (M^-1)_ii (the smallest over the samples); measured as the travel of
    a point at rho_i = sqrt(I_i / m) from the axis, the same gains give the
    joint the same bandwidth (joint stiffness rho_i^2 K = I_i K / m), where
    the same gains in radians would be 100 times too stiff for a wrist.
    """
    samples = samples or sample_arm(arm)
    mass = gains_task_mass(arm, samples)
    inertia = np.min([1.0 / np.diag(np.linalg.inv(s.mass)) for s in samples], axis=0)
    return np.sqrt(inertia / mass)


def task_gain_table(
    task: AdaptiveGains | None,
    arm: ArmKinematics,
    m: int,
    period: float,
    samples: list[ArmSample] | None = None,
) -> np.ndarray:
    """The (m, ...) gain rows of the task: ``task`` as given, or the arm's defaults.

    The defaults are :func:`task_gains` on every row, and for a full pose
    (m = 6) :func:`orientation_gains` on the three rotation rows.
    """
    table = (task or task_gains(arm, period, samples)).as_rows(m)
    if m == 6 and task is None:
        table[3:] = orientation_gains(arm, period, samples).as_rows(3)
    return table


def tracker_gains(arm: ArmKinematics) -> TrackerGains:
    """Task and posture gains of the qp, khatib, potential and diffik trackers.

    The shipped arm's tuned values on the shipped arm; on another arm those
    bandwidths bounded by its actuators
    (:func:`~oac_drake.systems.arm_gains.derived_tracker_gains`).
    """
    n = arm.num_joints
    shipped = TrackerGains(
        SHIPPED_TASK_KP,
        SHIPPED_TASK_KD,
        (SHIPPED_POSTURE_KP,) * n,
        (SHIPPED_POSTURE_KD,) * n,
        SHIPPED_TASK_VELOCITY_GAIN,
        SHIPPED_CENTERING_GAIN,
    )
    if is_shipped_arm(arm):
        return shipped
    return derived_tracker_gains(arm, shipped)


def with_arm_gains(config, arm: ArmKinematics):
    """``config`` (a dataclass) with its task and posture gains left None filled in for ``arm``.

    The fields are those of :data:`_TRACKER_FIELDS` the config has; diffik's
    joint-tracking ``kp`` left None becomes the shipped arm's 900 on the
    shipped arm and :func:`tracking_kp` on another. Gains given explicitly
    are kept.
    """
    names = {f.name for f in dataclasses.fields(config)}
    missing = [name for name in _TRACKER_FIELDS if name in names and getattr(config, name) is None]
    changes: dict = {}
    if missing:
        gains = tracker_gains(arm)._asdict()
        changes = {name: gains[_TRACKER_FIELDS[name]] for name in missing}
    if "kp" in names and config.kp is None:
        shipped = is_shipped_arm(arm)
        changes["kp"] = SHIPPED_DIFFIK_KP if shipped else tuple(float(v) for v in tracking_kp(arm))
    return dataclasses.replace(config, **changes) if changes else config
