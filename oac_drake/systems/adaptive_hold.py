"""The adaptive controller's joint-space hold, after an abort or a fault.

The hold brakes the arm and keeps it at the configuration where it was
latched: a PD about that configuration on top of a bias torque, and an
integral of the hold error that moves the bias to what the arm needs there.
The PD acts through the nominal model's mass matrix at the measured
configuration, M(q) (P e - D v), with per-joint rates P = kp / M_jj and
D = kd / M_jj of the arm's typical inertia M_jj, so that every mode of the
arm brakes at the joints' rates (:mod:`~oac_drake.systems.joint_stop`: a
diagonal kd chattered between the effort limits where two joint axes line up).

The bias starts from the nominal model's gravity torque at the hold
configuration, not from the adaptive rows' bias J_y^T d at the latch: that
one is whatever the rows needed to move the arm along its task and around
its obstacles at that instant (on a 7-joint arm some 5 N m on a vertical
joint, which gravity does not load), and a PD spring of the arm's hold
stiffness lets it carry the arm 0.1-1 m on (docs/design.md, "The hold").
The integral takes what the model gets wrong (a payload, friction), so the
hold ends where it was latched whatever the model's error. It starts once
the arm has braked: while it brakes from speed its error is the braking's,
not a load's, and integrating that winds the bias up (a sweep trial that
aborted at full speed swung back 0.15 m past its hold configuration). And it
integrates only on joints whose torque is inside the effort limits, so it
cannot wind up against them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.core.validation import per_joint
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.arm_gains import chain_mass_matrix
from oac_drake.systems.default_gains import hold_gains
from oac_drake.systems.joint_stop import damping_rates, joint_rates

#: The hold's integral time [s]: its default integral gain is kp / this.
#: A joint with inertia M under kp, kd = 2 sqrt(kp M) and ki = kp / T is
#: stable for T > 1 / (2 w), w = sqrt(kp / M) (Routh); the hold's gains put
#: w at 10 rad/s or more, so 0.5 s keeps a margin of ten.
HOLD_INTEGRAL_TIME = 0.5

#: The speed [rad/s or m/s] below which every joint must be for the arm to
#: count as at rest, which ends the braking at once: above the sweep's
#: velocity noise (20 mrad/s) by 2.5 of its deviations.
HOLD_REST_SPEED = 0.05

#: The braking lasts at most this many times the slowest joint's 1 / w
#: (kd / (2 kp), critical damping): a critically damped joint braked from
#: speed is at its furthest at 1 / w. Without a bound, a load the model
#: missed could keep the arm creeping above :data:`HOLD_REST_SPEED` and the
#: integral waiting (an overdamped mode of two joints did for 0.55 s); a
#: short one lets the integral wind up on an arm braked from full speed.
#: docs/design.md ("The hold") has the trade measured.
HOLD_BRAKING_TIMES = 4.0


class HoldGains(NamedTuple):
    """The hold's gains, per joint (chain order).

    Attributes:
        stiffness_rate: P = kp / M_jj [1/s^2].
        damping_rate: D = kd / M_jj [1/s], at most
            :data:`~oac_drake.systems.joint_stop.MAX_DAMPING_STEP` / period.
        integral_step: ki times the period [N m / rad].
        braking_steps: the control periods the braking lasts at most.
    """

    stiffness_rate: np.ndarray
    damping_rate: np.ndarray
    integral_step: np.ndarray
    braking_steps: int


def checked_hold_gains(config, model: ArmKinematics, period: float) -> HoldGains:
    """The hold's gains from ``config``'s hold_kp, hold_kd, hold_ki on ``model``.

    None takes the arm's defaults
    (:func:`~oac_drake.systems.default_gains.hold_gains`, ki = kp /
    :data:`HOLD_INTEGRAL_TIME`); kp and kd are turned into rates with the
    arm's typical inertia (:meth:`~oac_drake.model.arm.ArmKinematics.joint_inertias`).
    The braking steps: :data:`HOLD_BRAKING_TIMES` times the slowest joint's
    D / (2 P), in control periods.

    Raises:
        InvalidInputError: a gain that is not a scalar or n finite values >= 0.
    """
    n = model.num_joints
    default_kp, default_kd = hold_gains(model, period)
    kp = per_joint(config.hold_kp, default_kp, n, "hold_kp")
    kd = per_joint(config.hold_kd, default_kd, n, "hold_kd")
    ki = per_joint(config.hold_ki, kp / HOLD_INTEGRAL_TIME, n, "hold_ki")
    for name, gain in (("hold_kp", kp), ("hold_kd", kd), ("hold_ki", ki)):
        if (gain < 0.0).any():
            raise InvalidInputError(f"{name} must be >= 0 on every joint; got {gain.tolist()}")
    stiffness, damping = joint_rates(kp, model), damping_rates(kd, model, period)
    stiff = stiffness > 0.0
    braking = HOLD_BRAKING_TIMES * np.max(damping[stiff] / (2.0 * stiffness[stiff]), initial=0.0)
    return HoldGains(stiffness, damping, ki * period, round(braking / period))


def capture_hold(
    holding: np.ndarray, hold_q: np.ndarray, hold_bias: np.ndarray, q, gravity
) -> None:
    """Latches the hold in place: its target q where measured (else the last one).

    Args:
        holding: the (1,) slice, set to 1 (braking, its first step).
        hold_q: the (n,) target slice, overwritten where q is finite.
        hold_bias: the (n,) bias slice: set to ``gravity(hold_q)`` when the
            target is finite everywhere; otherwise the adaptive bias it holds
            is kept, or zeroed if any of it is not finite.
        q: (n,) the measured configuration, chain order.
        gravity: the nominal model's holding torque at a configuration
            (chain order), a callable of (n,) to (n,).
    """
    holding[0] = 1.0
    if not np.isfinite(q).all():
        hold_q[:] = np.where(np.isfinite(q), q, hold_q)
    else:
        hold_q[:] = q
    if np.isfinite(hold_q).all():
        torque = gravity(hold_q)
        if np.isfinite(torque).all():
            hold_bias[:] = torque
            return
    if not np.isfinite(hold_bias).all():
        hold_bias[:] = 0.0


def hold_mass(model: ArmKinematics, context, q, hold_q) -> np.ndarray:
    """The nominal model's (n, n) mass matrix at ``q``, chain order.

    A joint not measured takes the hold's target, or 0 if it has none yet
    (the matrix must be finite for the damping of the others).
    """
    at = np.where(np.isfinite(q), q, np.where(np.isfinite(hold_q), hold_q, 0.0))
    return chain_mass_matrix(model, context, at)


def hold_torque(holding, hold_q, hold_bias, q, v, mass, gains: HoldGains, effort) -> np.ndarray:
    """The torque bias + M (P (q_hold - q) - D v), clipped to the effort limits.

    Once the arm has braked (every joint slower than :data:`HOLD_REST_SPEED`,
    or the braking steps over; counted in ``holding``), advances the hold's
    integral in place: ``hold_bias`` += ki dt (q_hold - q) on the joints
    whose torque was not clipped, kept within the limits. A joint never
    measured yet is only damped, and is held where it is first measured
    (``hold_q`` is updated in place); non-finite measurements count as the
    target (q) or as rest (v).

    Args:
        holding: the (1,) slice: the steps since the latch while braking
            (1 at the latch), then braking steps + 1.
        hold_q: the (n,) target slice of the state.
        hold_bias: the (n,) bias slice of the state.
        q: (n,) the measured positions, chain order.
        v: (n,) the measured velocities, chain order.
        mass: (n, n) the nominal model's mass matrix at q (non-finite
            entries of q taken from the target).
        gains: from :func:`checked_hold_gains`.
        effort: (n,) the torque limits (inf where not clipped).
    """
    stiffness, damping, ki_dt, delay = gains
    if not np.isfinite(hold_q).all():  # non-finite since initialization
        hold_q[:] = np.where(np.isfinite(hold_q), hold_q, q)
    q = np.where(np.isfinite(q), q, hold_q)
    v = np.where(np.isfinite(v), v, 0.0)
    error = np.where(np.isfinite(hold_q), hold_q - q, 0.0)
    torque = hold_bias + mass @ (stiffness * error - damping * v)
    torque = np.where(np.isfinite(torque), torque, 0.0)
    if holding[0] <= delay:  # braking: steps since the latch
        holding[0] = delay + 1.0 if np.all(np.abs(v) < HOLD_REST_SPEED) else holding[0] + 1.0
    if holding[0] > delay:
        clipped = np.abs(torque) >= effort
        hold_bias += np.where(clipped, 0.0, ki_dt * error)
        np.clip(hold_bias, -effort, effort, out=hold_bias)
    return np.clip(torque, -effort, effort)
