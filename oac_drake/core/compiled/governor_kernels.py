"""The speed governor in numba: the loop form of ``core.speed_governor.governor_torque``.

The property tests hold :func:`govern` to the numpy function.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.damping_kernels import cholesky_into


@njit(cache=True)
def _smoothed(excess, width):
    if excess <= 0.0:
        return 0.0
    if excess < width:
        return excess * excess / (2.0 * width)
    return excess - 0.5 * width


@njit(cache=True)
def _bound(distance, v_max, margin, settings):
    room = max(distance - margin, 0.0)
    braking = np.sqrt(2.0 * (v_max / settings[3]) * room)
    if np.isnan(braking):  # inf - inf: a joint without that limit
        braking = np.inf
    return min(settings[1] * v_max, braking) - max(margin - distance, 0.0) / settings[4]


@njit(cache=True)
def inverse_diagonal(mass, factor, column, out):
    """(M^-1)_jj of the symmetric positive definite ``mass`` into ``out``.

    (M^-1)_jj = |L^-1 e_j|^2 with M = L L^T: ``factor`` (n, n) takes L,
    ``column`` (n) each L^-1 e_j in turn.
    """
    n = mass.shape[0]
    cholesky_into(mass, factor)
    for j in range(n):
        total = 0.0
        for i in range(j, n):
            t = 1.0 if i == j else 0.0
            for k in range(j, i):
                t -= factor[i, k] * column[k]
            column[i] = t / factor[i, i]
            total += column[i] * column[i]
        out[j] = total


@njit(cache=True)
def governor_share(act_g, act_kinds, c, width):
    """``core.speed_governor.governor_share`` of the first c rows (no ``act_kinds``: obstacles)."""
    if c == 0 or width <= 0.0:
        return 1.0
    deepest = np.inf
    for j in range(c):
        if act_kinds.shape[0] == 0 or act_kinds[j] == 0:
            deepest = min(deepest, act_g[j])
    s = min(max(-deepest / width, 0.0), 1.0)
    return 1.0 - s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def govern(q, v, limits, mass, period, settings, work, share, torque):
    """Adds ``share`` of the governor's torque at (q, v) to ``torque`` (n) in place.

    ``limits`` (4, n): v_max, lower, upper, margin (``SpeedGovernor.limits``);
    ``settings`` (5,): ``SpeedGovernor.as_array``; ``work`` (n + 3, n)
    scratch. ``mass`` is read only when a joint is over its bound.
    """
    n = q.shape[0]
    excess = work[n]
    found = False
    for i in range(n):
        v_max = limits[0, i]
        excess[i] = 0.0
        if not np.isfinite(v_max):
            continue
        up = v[i] - _bound(limits[2, i] - q[i], v_max, limits[3, i], settings)
        down = -v[i] - _bound(q[i] - limits[1, i], v_max, limits[3, i], settings)
        width = settings[2] * v_max
        excess[i] = _smoothed(up, width) - _smoothed(down, width)
        found = found or excess[i] != 0.0
    if not found:
        return
    diagonal = work[n + 2]
    inverse_diagonal(mass, work[:n], work[n + 1], diagonal)
    for i in range(n):
        if excess[i] != 0.0:
            torque[i] -= share * (settings[0] / diagonal[i] / period * excess[i])
