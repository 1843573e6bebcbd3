"""numba kernel of the clusters' tracks: a fading-memory alpha-beta filter per cluster id.

Each cluster id keeps a filtered position and velocity from frame to frame.
A frame predicts them at constant velocity over the period and corrects
them by the centroid's residual with gains alpha = 1 - m^2 and
beta = (1 - m)^2, where m in [0, 1) is the filter's memory: the critically
damped alpha-beta filter, which is the recursive form of a straight-line
least-squares fit to the centroids with weights m^age (Morrison's
fading-memory polynomial filter). It follows a constant velocity without
lag and a step of velocity without overshoot; m = 0 is the raw difference
of two centroids over the period. Its reference is the state-space filter
of ``tests/test_cloud_kernels.py``, which the kernel agrees with to 1e-12.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The longest memory of a cluster's track (76 frames to follow a step of speed to 10 %).
MAX_VELOCITY_MEMORY = 0.95


@njit(cache=True)
def track_clusters(centroids, matched, positions, velocities, period, memory):  # pragma: no cover
    """This frame's filtered position and velocity of every cluster.

    Args:
        centroids: (c, 3) this frame's cluster centroids.
        matched: (c,) the last frame's cluster each one continues, or -1 for
            a new cluster, which starts at its centroid, at rest.
        positions: (p, 3) the last frame's filtered positions.
        velocities: (p, 3) its filtered velocities.
        period: the time between frames.
        memory: the filter's memory m, in [0, 1).

    Returns:
        positions (c, 3) and velocities (c, 3). The clusters of the last frame
        that no centroid continues leave nothing: their tracks end.
    """
    alpha = 1.0 - memory * memory
    rate = (1.0 - memory) * (1.0 - memory) / period  # beta / period
    count = centroids.shape[0]
    filtered = np.empty((count, 3))
    rates = np.zeros((count, 3))
    for c in range(count):
        j = matched[c]
        for a in range(3):
            if j < 0:
                filtered[c, a] = centroids[c, a]
            else:
                predicted = positions[j, a] + period * velocities[j, a]
                residual = centroids[c, a] - predicted
                filtered[c, a] = predicted + alpha * residual
                rates[c, a] = velocities[j, a] + rate * residual
    return filtered, rates
