"""The speed report of the controllers: OVERSPEED for a joint over its velocity limit."""

from __future__ import annotations

import logging

import numpy as np

from oac_drake.core.compiled.finite_kernels import first_over_speed
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.speed_governor import velocity_bounds
from oac_drake.core.throttled_log import ThrottledWarnings
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.controller_status import ControllerStatus

_OK, _OVERSPEED = int(ControllerStatus.OK), int(ControllerStatus.OVERSPEED)


class SpeedReport:
    """Turns a step's OK into OVERSPEED when a joint is faster than its velocity limit.

    The limits are the model's (a limit of 0 or inf is none); the rates are
    those of the measured state the step was given. The report changes no
    torque and latches nothing; it is logged at most once per simulated
    second, naming the fastest joint and its ratio to its limit.

    Args:
        arm: the controller's arm.
        log: where the warnings go.
        speed_bound: what bounds the controller's joint speeds (e.g. "the
            speed governor"), which the warning says did not hold; None: the
            warning says the controller has no such bound.
    """

    def __init__(self, arm: ArmKinematics, log: logging.Logger, speed_bound: str | None = None):
        self.rates = np.ascontiguousarray(arm.num_joints + arm.velocity_indices, dtype=np.int64)
        # The rule the speed governor's limits follow, which the adaptive kernel compares with.
        self.limits = velocity_bounds(arm.velocity_limits())
        self._names = [joint.name() for joint in arm.joints]
        self._warnings = ThrottledWarnings(log)
        self._first_over = first_over_speed if use_numba() else numpy_first_over_speed
        self._why = (
            "the controller does not bound joint speeds"
            if speed_bound is None
            else f"{speed_bound} did not hold it below the limit"
        )
        if use_numba():  # loads the kernel here, not in a step
            self._first_over(np.zeros(2 * arm.num_joints), self.rates, self.limits)

    def update(self, x: np.ndarray, code: int, t: float, state: np.ndarray, checked: bool) -> None:
        """Writes OVERSPEED at ``x[code]`` in place of OK if a joint is over its limit; logs it.

        Args:
            x: the packed state after the step.
            code: where the status code is in ``x``.
            t: the step's time [s].
            state: the arm's [q; v] the step was given.
            checked: the step compared the speeds itself (a compiled step):
                only its OVERSPEED is logged.
        """
        if checked:
            if int(x[code]) != _OVERSPEED:
                return
        elif int(x[code]) != _OK or self._first_over(state, self.rates, self.limits) < 0:
            return
        x[code] = _OVERSPEED
        ratios = np.abs(state[self.rates]) / self.limits
        joint = int(np.argmax(ratios))
        self._warnings.warn(
            "overspeed",
            t,
            "joint %s at %.2f times its velocity limit (%.3g) at t = %.3f s; %s (status OVERSPEED)",
            self._names[joint],
            ratios[joint],
            self.limits[joint],
            t,
            self._why,
        )

    def reset(self) -> None:
        """Forgets the warnings logged so far (a new run)."""
        self._warnings.reset()


def numpy_first_over_speed(state: np.ndarray, rates: np.ndarray, limits: np.ndarray) -> int:
    """:func:`~oac_drake.core.compiled.finite_kernels.first_over_speed` on the numpy path."""
    over = np.flatnonzero(np.abs(state[rates]) > limits)
    return int(over[0]) if over.size else -1
