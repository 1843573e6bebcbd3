"""numba kernels of the capsule bounds that decide which samples of a run are measured.

The loop forms of the numpy bounds in :mod:`oac_drake.measured_clearance`:
per sample, the smallest gap between the arm's bodies and the obstacle
spheres, and every body pair's gap, with no array allocated. A body lies in
its capsule and in the slab of its extent along the capsule's axis, so each
gap is the larger of the capsule gap and the separation along those axes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.self_pair_kernels import closest_parameters


@njit(cache=True)
def _axis(start, end):
    """The unit axis of start -> end, zero for a segment of length 0."""
    dx, dy, dz = end[0] - start[0], end[1] - start[1], end[2] - start[2]
    length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-300)
    return dx / length, dy / length, dz / length


@njit(cache=True)
def _slab_gap(extent, low, high):
    """The separation of two intervals along one axis: ``extent`` and [low, high]."""
    return max(extent[0] - high, low - extent[1])


@njit(cache=True)
def capsule_sphere_gaps(starts, ends, radius, extent, centers, sphere_radius, gaps):
    """Fills ``gaps`` (t,) with each placement's smallest body-to-sphere gap bound.

    ``starts`` and ``ends`` (t, b, 3) are the capsules' world segments at t
    placements, ``radius`` (b,) their radii, ``extent`` (b, 2) each body's
    extent along its capsule's axis from the start, ``centers`` (m, 3) and
    ``sphere_radius`` (m,) the spheres: the larger of |centre - segment| less
    both radii and the slab separation, the smallest over bodies and spheres.
    """
    for i in range(starts.shape[0]):
        smallest = np.inf
        for b in range(starts.shape[1]):
            x0, y0, z0 = starts[i, b, 0], starts[i, b, 1], starts[i, b, 2]
            dx, dy, dz = ends[i, b, 0] - x0, ends[i, b, 1] - y0, ends[i, b, 2] - z0
            length_sq = max(dx * dx + dy * dy + dz * dz, 1e-300)
            ux, uy, uz = _axis(starts[i, b], ends[i, b])
            for m in range(centers.shape[0]):
                ox, oy, oz = centers[m, 0] - x0, centers[m, 1] - y0, centers[m, 2] - z0
                along = min(max((ox * dx + oy * dy + oz * dz) / length_sq, 0.0), 1.0)
                gx, gy, gz = ox - along * dx, oy - along * dy, oz - along * dz
                squared = gx * gx + gy * gy + gz * gz
                value = np.sqrt(squared) - radius[b] - sphere_radius[m]
                offset = ox * ux + oy * uy + oz * uz
                low, high = offset - sphere_radius[m], offset + sphere_radius[m]
                value = max(value, _slab_gap(extent[b], low, high))
                if value < smallest:
                    smallest = value
        gaps[i] = smallest


@njit(cache=True)
def _projected(start, axis, point):
    return (
        (point[0] - start[0]) * axis[0]
        + (point[1] - start[1]) * axis[1]
        + (point[2] - start[2]) * axis[2]
    )


@njit(cache=True)
def capsule_pair_gaps(starts, ends, radius, extent, pairs, gaps):
    """Fills ``gaps`` (t, p) with a bound of each body pair's gap at each of t placements.

    ``starts`` and ``ends`` (t, b, 3) are the capsules' world segments,
    ``radius`` (b,) their radii, ``extent`` (b, 2) each body's extent along
    its capsule's axis, ``pairs`` (p, 2) the capsule indices paired: the
    larger of :func:`~oac_drake.core.segment_pairs.closest_segment_points`'
    distance less both radii and each body's slab separation from the
    other's capsule.
    """
    for i in range(starts.shape[0]):
        for j in range(pairs.shape[0]):
            a, b = pairs[j, 0], pairs[j, 1]
            squared = closest_parameters(starts[i, a], ends[i, a], starts[i, b], ends[i, b])[2]
            value = np.sqrt(squared) - radius[a] - radius[b]
            for own, other in ((a, b), (b, a)):
                axis = _axis(starts[i, own], ends[i, own])
                p0 = _projected(starts[i, own], axis, starts[i, other])
                p1 = _projected(starts[i, own], axis, ends[i, other])
                low, high = min(p0, p1) - radius[other], max(p0, p1) + radius[other]
                value = max(value, _slab_gap(extent[own], low, high))
            gaps[i, j] = value
