"""The adaptive controller's hold after an abort or a fault: its gains and its model terms.

The hold itself, the bias, the PD through the mass matrix and the integral,
is :mod:`oac_drake.core.joint_hold` (and its kernel). Its bias starts from
the nominal model's gravity torque at the hold configuration, not from the
adaptive rows' bias J_y^T d at the latch: that one is whatever the rows
needed to move the arm along its task and around its obstacles at that
instant (on a 7-joint arm some 5 N m on a vertical joint, which gravity
does not load), and a spring of the arm's hold stiffness lets it carry the
arm 0.1-1 m on (docs/design.md, "The hold"). The mass matrix is the
controller's (``ChainMassMatrix``), shared with its posture-damping bound.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from oac_drake.core.compiled.hold_kernels import hold_torque_into
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.joint_hold import (
    HOLD_BRAKING_TIMES,
    HOLD_INTEGRAL_TIME,
    HOLD_REST_SPEED,
    HoldGains,
    capture_hold,
    hold_torque,
)
from oac_drake.core.validation import per_joint
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.adaptive_start import gravity_holding_torque
from oac_drake.systems.default_gains import hold_gains
from oac_drake.systems.joint_stop import damping_rates

#: The most braking steps: a count the kernel's int and the float state hold
#: exactly (25 days at 1 ms). A softer hold brakes until the arm is at rest.
MAX_BRAKING_STEPS = 2**31 - 1


def checked_hold_gains(config, model: ArmKinematics, period: float) -> HoldGains:
    """The hold's gains from ``config``'s hold_kp, hold_kd, hold_ki on ``model``.

    None takes the arm's defaults
    (:func:`~oac_drake.systems.default_gains.hold_gains`, ki = kp /
    :data:`~oac_drake.core.joint_hold.HOLD_INTEGRAL_TIME`); kp and kd are
    turned into rates with the arm's typical inertia
    (:meth:`~oac_drake.model.arm.ArmKinematics.joint_inertias`). The braking
    steps: :data:`~oac_drake.core.joint_hold.HOLD_BRAKING_TIMES` times the
    slowest joint's D / (2 P), in control periods.

    Raises:
        InvalidInputError: a gain that is not a scalar or n finite values >= 0,
            or one too large for a finite rate.
    """
    n = model.num_joints
    default_kp, default_kd = hold_gains(model, period)
    inertia = model.joint_inertias()
    # kp's default ki, kp / HOLD_INTEGRAL_TIME, must have a finite rate too.
    kp = _checked_gain(
        config.hold_kp, default_kp, n, "hold_kp", min(HOLD_INTEGRAL_TIME, 1.0) * inertia
    )
    kd = _checked_gain(config.hold_kd, default_kd, n, "hold_kd", inertia)
    ki = _checked_gain(config.hold_ki, kp / HOLD_INTEGRAL_TIME, n, "hold_ki", inertia)
    stiffness, damping = kp / inertia, damping_rates(kd, inertia, period)
    stiff = stiffness > 0.0
    with np.errstate(over="ignore"):  # a tiny kp: braking without end, capped below
        braking = HOLD_BRAKING_TIMES * np.max(
            damping[stiff] / (2.0 * stiffness[stiff]), initial=0.0
        )
    steps = min(braking / period, MAX_BRAKING_STEPS)
    return HoldGains(stiffness, damping, ki / inertia * period, round(steps))


def _checked_gain(value, default, n: int, name: str, inertia: np.ndarray) -> np.ndarray:
    """A hold gain as n values >= 0 whose rates (gain / ``inertia``) are finite."""
    gain = per_joint(value, default, n, name)
    if (gain < 0.0).any():
        raise InvalidInputError(f"{name} must be >= 0 on every joint; got {gain.tolist()}")
    with np.errstate(over="ignore"):
        finite = np.isfinite(gain / inertia).all()
    if not finite:  # from the float range's end: no hold can use it
        raise InvalidInputError(
            f"{name} must be small enough for a finite rate {name} / M_jj on "
            f"every joint; got {excerpt(value if value is not None else gain.tolist())}"
        )
    return gain


class HoldLaw:
    """The hold of one adaptive controller: its gains, the model's terms and the kernel choice.

    Holds no state of a run: the hold's target, bias and braking count are
    slices of the controller's packed state, passed in.
    """

    def __init__(self, config, model: ArmKinematics, period: float, effort: np.ndarray, mass_at):
        """``mass_at``: the model's mass matrix at a finite q (n,), chain order."""
        self.gains = checked_hold_gains(config, model, period)
        self._model, self._effort = model, effort
        self._limits = (-effort, effort)
        self._mass_at = mass_at
        self._kernel = use_numba()
        self._work = np.empty((2, model.num_joints))  # scratch, overwritten every call
        if self._kernel:
            self._warm_up(model.num_joints)

    def _warm_up(self, n: int) -> None:
        """Loads (or compiles) the kernel now, not in the step that first holds the arm.

        With the model's own mass matrix, so that the argument types are the
        step's (Drake's matrices are column-major, a block of a larger plant's
        strided).
        """
        mass = self._mass_at(np.zeros(n))
        hold_torque_into(
            np.ones(1), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), mass, *self.gains,
            self._effort, HOLD_REST_SPEED, self._work, np.empty(n),
        )  # fmt: skip

    def capture(self, holding: np.ndarray, hold_q: np.ndarray, hold_bias: np.ndarray, q) -> None:
        """Latches the hold (:func:`~oac_drake.core.joint_hold.capture_hold`) on the model."""
        capture_hold(holding, hold_q, hold_bias, q, partial(gravity_holding_torque, self._model))

    def torque(self, holding, hold_q, hold_bias, q, v) -> np.ndarray:
        """One step of the hold (:func:`~oac_drake.core.joint_hold.hold_torque`): the torque.

        A hold latched before every joint was measured (a FAULT on the first
        state) could not start from gravity: its bias becomes the model's
        gravity torque at the step that has seen every joint.
        """
        unseen = not np.isfinite(hold_q).all()
        at = q
        if not np.isfinite(q).all():  # the matrix must be finite for the joints measured
            at = np.where(np.isfinite(q), q, np.where(np.isfinite(hold_q), hold_q, 0.0))
        mass = self._mass_at(at)
        if not self._kernel:
            out = hold_torque(holding, hold_q, hold_bias, q, v, mass, self.gains, self._effort)
        else:
            out = np.empty_like(q)
            hold_torque_into(
                holding, hold_q, hold_bias, q, v, mass, *self.gains, self._effort,
                HOLD_REST_SPEED, self._work, out,
            )  # fmt: skip
        if unseen and np.isfinite(hold_q).all():
            hold_bias[:] = np.clip(gravity_holding_torque(self._model, hold_q), *self._limits)
        return out
