"""Weights of constraint rows across the activation zone outside an SOI.

See docs/smooth_avoidance.md: a pair within ``zone`` of its SOI enters the
adaptive controller's torque with a weight that rises smoothly from 0 at the
zone's outer edge to 1 at the SOI boundary, so that the torque changes with
the state and not with the pair's arrival in the active set.
"""

from __future__ import annotations

import numpy as np


def zone_weights(g: np.ndarray, zone: float) -> np.ndarray:
    """W = s^2 (3 - 2 s), s = clip(1 - g / zone, 0, 1), for ``zone`` > 0.

    0 at g >= zone, 1 at g <= 0, with zero slope at both ends.
    """
    s = np.clip(1.0 - g / zone, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def zone_rows(
    g: np.ndarray, error: np.ndarray, error_rate: np.ndarray, zone: float
) -> tuple[np.ndarray, np.ndarray]:
    """The error and rate a constraint row tracks, inside the zone or the SOI.

    The error is the patent's max(0, -g) (eq. 12). The rate keeps the approach
    speed max(0, -dg/dt) everywhere: a damper on a link coming closer. A
    receding link's rate min(0, -dg/dt) is weighed in with the depth inside
    the SOI, by the smoothstep of clip(-g / zone, 0, 1): 0 at the SOI boundary,
    the patent's full -dg/dt (eq. 22) from ``zone`` deep. Damping of a
    receding link that stopped at the boundary would step the force there by
    the damping times the exit speed; weighed so, the rate is continuous in g.

    Args:
        g: (c,) constraint values.
        error: (c,) E_c = -g of the rows (21).
        error_rate: (c,) dE_c/dt = -dg/dt (22).
        zone: the activation zone's width [m], > 0.

    Returns:
        (error, rate) of the rows, each (c,).
    """
    depth = np.clip(-g / zone, 0.0, 1.0)
    receding = depth * depth * (3.0 - 2.0 * depth)
    rate = np.maximum(error_rate, 0.0) + receding * np.minimum(error_rate, 0.0)
    return np.maximum(error, 0.0), rate
