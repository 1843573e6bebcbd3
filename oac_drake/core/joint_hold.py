"""The joint-space hold and stop of the controllers, in numpy (the reference of their kernel).

A hold keeps the arm at the configuration where it was latched: a PD
through the arm's mass matrix, M(q) (P e - D v), about that configuration,
on top of a bias torque that integrates the hold error once the arm has
braked (docs/design.md, "The hold"). A stop only brakes: gravity minus
M(q) D v. Both take per-joint rates P = kp / M_jj and D = kd / M_jj of the
arm's typical inertia, which brake every mode of the arm at the joints'
rates, where a diagonal kd v does not (a light mode, such as two joint axes
lined up, rings under it and chatters between the effort limits). The
mass matrix and the gravity torque come from the arm model
(:mod:`oac_drake.systems.joint_stop`, :mod:`oac_drake.systems.adaptive_hold`);
here they are inputs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: The hold's integral time [s]: its default integral gain is kp / this.
#: Through the mass matrix every mode of the arm sees the rates P, D and
#: I = P / T, and s^3 + D s^2 + P s + I is stable for D > 1 / T (Routh); D
#: is 2 sqrt(P), 20 /s or more, for the arm's derived gains, so 0.5 s keeps
#: a margin of ten. (A diagonal integral would not: on a light mode its
#: gain over the mode's inertia is a hundred times larger.)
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


#: The largest damping rate times the period: with the torque applied a
#: period after its sample, D dt < 1 bounds a stable damper.
MAX_DAMPING_STEP = 0.5


class HoldGains(NamedTuple):
    """The hold's gains, per joint (chain order).

    Attributes:
        stiffness_rate: P = kp / M_jj [1/s^2].
        damping_rate: D = kd / M_jj [1/s], at most
            :data:`MAX_DAMPING_STEP` / period.
        integral_step: I = ki / M_jj times the period [1/s].
        braking_steps: the control periods the braking lasts at most.
    """

    stiffness_rate: np.ndarray
    damping_rate: np.ndarray
    integral_step: np.ndarray
    braking_steps: int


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


def hold_torque(holding, hold_q, hold_bias, q, v, mass, gains: HoldGains, effort) -> np.ndarray:
    """The torque bias + M (P (q_hold - q) - D v), clipped to the effort limits.

    Once the arm has braked (every joint slower than :data:`HOLD_REST_SPEED`,
    or the braking steps over; counted in ``holding``), advances the hold's
    integral in place: ``hold_bias`` += M I dt (q_hold - q) on the joints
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
        gains: from :func:`~oac_drake.systems.adaptive_hold.checked_hold_gains`.
        effort: (n,) the torque limits (inf where not clipped).
    """
    stiffness, damping, ki_dt, delay = gains
    if not np.isfinite(hold_q).all():  # non-finite since initialization
        hold_q[:] = np.where(np.isfinite(hold_q), hold_q, q)
    q = np.where(np.isfinite(q), q, hold_q)
    v = np.where(np.isfinite(v), v, 0.0)
    error = np.zeros_like(v)
    np.subtract(hold_q, q, out=error, where=np.isfinite(hold_q))  # no inf - inf
    torque = hold_bias + mass @ (stiffness * error - damping * v)
    torque = np.where(np.isfinite(torque), torque, 0.0)
    if holding[0] <= delay:  # braking: steps since the latch
        holding[0] = delay + 1.0 if np.all(np.abs(v) < HOLD_REST_SPEED) else holding[0] + 1.0
    if holding[0] > delay:
        clipped = np.abs(torque) >= effort
        hold_bias += np.where(clipped, 0.0, mass @ (ki_dt * error))
        np.clip(hold_bias, -effort, effort, out=hold_bias)
    return np.clip(torque, -effort, effort)


def damped_stop_torque(gravity_torque, mass, rates, v, effort) -> np.ndarray:
    """The torque gravity_torque - M D v, non-finite entries 0, clipped to the effort limits.

    Args:
        gravity_torque: (n,) the torque holding the arm's weight.
        mass: (n, n) the mass matrix at the measured configuration.
        rates: (n,) the damping rates D [1/s].
        v: (n,) the joint velocities (finite).
        effort: (n,) the torque limits (inf where not clipped).
    """
    torque = gravity_torque - mass @ (rates * v)
    torque = np.where(np.isfinite(torque), torque, 0.0)
    return np.clip(torque, -effort, effort)
