"""numba kernels of the adaptive law, the joint torque and its anti-windup, one row at a time."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def law_update(signals, integrals, initial, k, h, has_h, weights, forces, gains, integrands):
    """:func:`~oac_drake.core.adaptive_law.adaptive_forces_of_signals`, into the buffers.

    Row i: q = W_p E + W_v dE; integrands = q * signals; gains = initial +
    k * integrals (+ h * integrands); F = sum(gains * signals).
    """
    for i in range(signals.shape[0]):
        q = weights[i, 0] * signals[i, 1] + weights[i, 1] * signals[i, 2]
        total = 0.0
        for t in range(6):
            integrand = q * signals[i, t]
            integrands[i, t] = integrand
            current = initial[i, t] + k[i, t] * integrals[i, t]
            if has_h:
                current += h[i, t] * integrand
            gains[i, t] = current
            total += current * signals[i, t]
        forces[i] = total


@njit(cache=True)
def joint_torque(forces, gains, weight, jacobian, torque, bias):
    """T = J_y^T (w F) and the bias torque J_y^T (w d), into ``torque`` and ``bias``."""
    rows, n = jacobian.shape
    for j in range(n):
        torque[j] = 0.0
        bias[j] = 0.0
    for i in range(rows):
        f = forces[i] * weight[i]
        d = gains[i, 0] * weight[i]
        for j in range(n):
            torque[j] += f * jacobian[i, j]
            bias[j] += d * jacobian[i, j]


@njit(cache=True)
def windup_steps(steps, jacobian, integrands, torque, limits):
    """:func:`~oac_drake.core.anti_windup.without_windup`: steps zeroed on rows that wind up."""
    rows, n = jacobian.shape
    for i in range(rows):
        q = integrands[i, 0]
        for j in range(n):
            if abs(torque[j]) >= limits[j] and jacobian[i, j] * (q * np.sign(torque[j])) > 0.0:
                steps[i] = 0.0
                break
