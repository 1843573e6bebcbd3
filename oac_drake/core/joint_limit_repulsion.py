"""FIRST repulsion from the joint limits (Khatib, 1986), on the joints' own inertia.

Khatib treats a joint limit like an obstacle: the distance of joint i to its
limit, rho = q_i - q_min,i (or q_max,i - q_i), gets the same FIRST potential
as a critical point (:func:`~oac_drake.core.operational_space.first_repulsion`,
rad instead of m), and its row is the unit vector e_i (or -e_i). The joint's
inertia along that row is lambda_i = 1 / (M^-1)_ii, so that the repulsion
alone accelerates the joint away from its limit by exactly f, the same rule
as for an obstacle row. Joints without a limit (infinite ones) feel nothing.
"""

from __future__ import annotations

import numpy as np

from oac_drake.core.operational_space import FirstParameters, first_repulsion


def joint_limit_torques(
    q: np.ndarray,
    v: np.ndarray,
    limits: np.ndarray,
    mass_inverse: np.ndarray,
    parameters: FirstParameters,
) -> np.ndarray:
    """The joint torques pushing each joint away from its nearer limits [N m].

    Args:
        q: (n,) joint positions [rad or m].
        v: (n,) joint velocities.
        limits: (2, n) lower and upper position limits (+-inf: none).
        mass_inverse: (n, n) M^-1.
        parameters: the FIRST shape, distances in joint units.

    Returns:
        (n,) lambda_i (f_lower,i - f_upper,i).
    """
    n = q.shape[0]
    rho = np.concatenate([q - limits[0], limits[1] - q])
    rate = np.concatenate([v, -v])
    force = first_repulsion(rho, rate, parameters)
    inertia = 1.0 / np.diagonal(mass_inverse)
    return inertia * (force[:n] - force[n:])
