"""The drift of the obstacle barriers, by finite differences over one control step.

gdd = J_c qdd + drift, drift = dJ_c/dt v - db/dt with b = J_c v - gdot
(= u^T dX_o); both derivatives are differenced against the previous step's
values of the same pair, matched by its key.
"""

from __future__ import annotations

import numpy as np


def barrier_offsets(jacobian: np.ndarray, v: np.ndarray, g_dot: np.ndarray) -> np.ndarray:
    """Barrier offsets b = J_c v - gdot (= u^T dX_o): the part of gdot the joints do not make.

    Args:
        jacobian: (k, n) J_c.
        v: (n,) joint velocities.
        g_dot: (k,) constraint rates.

    Returns:
        (k,) b.
    """
    return jacobian @ v - g_dot


def finite_difference_drift(
    keys: np.ndarray,
    jacobian: np.ndarray,
    offsets: np.ndarray,
    v: np.ndarray,
    previous_keys: np.ndarray,
    previous_jacobian: np.ndarray,
    previous_offsets: np.ndarray,
    dt: float,
    max_gap: float,
) -> np.ndarray:
    """Drift ~ [(J_c(t) - J_c(t - dt)) v(t) - (b(t) - b(t - dt))] / dt per pair.

    First-order accurate. A pair without a previous value, or a step ``dt``
    outside (0, max_gap], gets drift 0.

    Args:
        keys: (k,) pair keys of this step (see :func:`~oac_drake.core.obstacles.pair_keys`).
        jacobian: (k, n) J_c of this step.
        offsets: (k,) b of this step (:func:`barrier_offsets`).
        v: (n,) joint velocities.
        previous_keys: (K,) keys of the previous step (unused slots: keys no
            pair has, e.g. 0).
        previous_jacobian: (K, n) their J_c.
        previous_offsets: (K,) their b.
        dt: time since the previous step [s].
        max_gap: longest dt still differenced [s].

    Returns:
        (k,) the drift estimates [m/s^2].
    """
    if not (keys.shape[0] and 0.0 < dt <= max_gap):
        return np.zeros(keys.shape[0])
    match = keys[:, None] == previous_keys[None, :]
    found = match.any(axis=1)
    j = match.argmax(axis=1)
    difference = ((jacobian - previous_jacobian[j]) @ v - (offsets - previous_offsets[j])) / dt
    return np.where(found, difference, 0.0)
