"""numba kernels of the capsule bounds that decide which samples of a run are measured.

The loop forms of the numpy bounds in :mod:`oac_drake.measured_clearance`:
per sample, the smallest gap between the arm's capsules and the obstacle
spheres, and every capsule pair's gap, with no array allocated.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.self_pair_kernels import closest_parameters


@njit(cache=True)
def capsule_sphere_gaps(starts, ends, radius, centers, sphere_radius, gaps):
    """Fills ``gaps`` (t,) with each placement's smallest capsule-to-sphere surface gap.

    ``starts`` and ``ends`` (t, b, 3) are the capsules' world segments at t
    placements, ``radius`` (b,) their radii, ``centers`` (m, 3) and
    ``sphere_radius`` (m,) the spheres: |centre - segment| less both radii,
    the smallest over capsules and spheres.
    """
    for i in range(starts.shape[0]):
        smallest = np.inf
        for b in range(starts.shape[1]):
            x0, y0, z0 = starts[i, b, 0], starts[i, b, 1], starts[i, b, 2]
            dx, dy, dz = ends[i, b, 0] - x0, ends[i, b, 1] - y0, ends[i, b, 2] - z0
            length_sq = max(dx * dx + dy * dy + dz * dz, 1e-300)
            for m in range(centers.shape[0]):
                ox, oy, oz = centers[m, 0] - x0, centers[m, 1] - y0, centers[m, 2] - z0
                along = min(max((ox * dx + oy * dy + oz * dz) / length_sq, 0.0), 1.0)
                gx, gy, gz = ox - along * dx, oy - along * dy, oz - along * dz
                squared = gx * gx + gy * gy + gz * gz
                value = np.sqrt(squared) - radius[b] - sphere_radius[m]
                if value < smallest:
                    smallest = value
        gaps[i] = smallest


@njit(cache=True)
def capsule_pair_gaps(starts, ends, radius, pairs, gaps):
    """Fills ``gaps`` (t, p) with each capsule pair's surface gap at each of t placements.

    ``starts`` and ``ends`` (t, b, 3) are the capsules' world segments,
    ``radius`` (b,) their radii, ``pairs`` (p, 2) the capsule indices paired:
    :func:`~oac_drake.core.segment_pairs.closest_segment_points`' distance
    less both radii, pair by pair.
    """
    for i in range(starts.shape[0]):
        for j in range(pairs.shape[0]):
            a, b = pairs[j, 0], pairs[j, 1]
            squared = closest_parameters(starts[i, a], ends[i, a], starts[i, b], ends[i, b])[2]
            gaps[i, j] = np.sqrt(squared) - radius[a] - radius[b]
