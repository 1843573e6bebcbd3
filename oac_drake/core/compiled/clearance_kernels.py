"""numba kernels of the capsule bounds that decide which samples of a run are measured.

The loop forms of the numpy bounds in :mod:`oac_drake.measured_clearance`:
per sample, the smallest gap between the arm's bodies and the obstacle
spheres, and every body pair's gap, with no array allocated. A body lies in
its capsule and in its slabs (the first three an oriented box's), so each
gap is the largest of the gaps to them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.self_pair_kernels import closest_parameters


@njit(cache=True)
def place_capsules(frames, link, start, end, axes, starts, ends, placed_axes):
    """Fills the world capsules and slab axes of t placements of the arm.

    ``frames`` (t, n+1, 4, 4) are the chain's link frames, ``link`` (b,) each
    capsule's link (negative: fixed in the world), ``start`` and ``end``
    (b, 3) its segment and ``axes`` (b, s, 3) its slabs' axes (rows) in that
    link's frame; ``starts`` and ``ends`` (t, b, 3) and ``placed_axes``
    (t, b, s, 3) receive them in the world.
    """
    for i in range(frames.shape[0]):
        for b in range(link.shape[0]):
            if link[b] < 0:
                starts[i, b] = start[b]
                ends[i, b] = end[b]
                placed_axes[i, b] = axes[b]
                continue
            X = frames[i, link[b]]
            for r in range(3):
                starts[i, b, r] = (
                    X[r, 0] * start[b, 0] + X[r, 1] * start[b, 1] + X[r, 2] * start[b, 2]
                ) + X[r, 3]
                ends[i, b, r] = (
                    X[r, 0] * end[b, 0] + X[r, 1] * end[b, 1] + X[r, 2] * end[b, 2]
                ) + X[r, 3]
                for k in range(axes.shape[1]):
                    placed_axes[i, b, k, r] = (
                        X[r, 0] * axes[b, k, 0] + X[r, 1] * axes[b, k, 1] + X[r, 2] * axes[b, k, 2]
                    )


@njit(cache=True)
def capsule_sphere_gaps(starts, ends, radius, axes, extent, centers, sphere_radius, gaps):
    """Fills ``gaps`` (t,) with each placement's smallest body-to-sphere gap bound.

    ``starts`` and ``ends`` (t, b, 3) are the capsules' world segments at t
    placements, ``radius`` (b,) their radii, ``axes`` (t, b, s, 3) the
    slabs' world axes (rows, the first three a box's) and ``extent`` (b, s,
    2) their offsets along them from the segment's start, ``centers`` (m, 3)
    and ``sphere_radius`` (m,) the spheres: the largest of the centre's
    distances to the capsule and to the box and its separation from each
    slab, less the radii, the smallest over bodies and spheres.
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
                if value >= smallest:
                    continue  # the slabs can only raise it
                excess_sq = largest = 0.0
                for k in range(axes.shape[2]):
                    p = ox * axes[i, b, k, 0] + oy * axes[i, b, k, 1] + oz * axes[i, b, k, 2]
                    excess = max(extent[b, k, 0] - p, p - extent[b, k, 1], 0.0)
                    if k < 3:
                        excess_sq += excess * excess
                    largest = max(largest, excess)
                value = max(value, max(np.sqrt(excess_sq), largest) - sphere_radius[m])
                if value < smallest:
                    smallest = value
        gaps[i] = smallest


@njit(cache=True)
def _slab_separation(start, axes, extent, other_start, other_end, other_radius):
    """The largest separation of a body's slabs from another capsule, along their axes."""
    separation = -np.inf
    for k in range(axes.shape[0]):
        p0 = p1 = 0.0
        for r in range(3):
            p0 += (other_start[r] - start[r]) * axes[k, r]
            p1 += (other_end[r] - start[r]) * axes[k, r]
        low, high = min(p0, p1) - other_radius, max(p0, p1) + other_radius
        separation = max(separation, extent[k, 0] - high, low - extent[k, 1])
    return separation


@njit(cache=True)
def capsule_pair_gaps(starts, ends, radius, axes, extent, pairs, gaps):
    """Fills ``gaps`` (t, p) with a bound of each body pair's gap at each of t placements.

    ``starts`` and ``ends`` (t, b, 3) are the capsules' world segments,
    ``radius`` (b,) their radii, ``axes`` (t, b, s, 3) and ``extent`` (b, s, 2)
    the slabs, ``pairs`` (p, 2) the body indices paired: the larger of
    :func:`~oac_drake.core.segment_pairs.closest_segment_points`' distance
    less both radii and, along each slab axis of either body, the
    separation of that slab from the other's capsule.
    """
    for i in range(starts.shape[0]):
        for j in range(pairs.shape[0]):
            a, b = pairs[j, 0], pairs[j, 1]
            squared = closest_parameters(starts[i, a], ends[i, a], starts[i, b], ends[i, b])[2]
            value = np.sqrt(squared) - radius[a] - radius[b]
            value = max(
                value,
                _slab_separation(
                    starts[i, a], axes[i, a], extent[a], starts[i, b], ends[i, b], radius[b]
                ),
                _slab_separation(
                    starts[i, b], axes[i, b], extent[b], starts[i, a], ends[i, a], radius[a]
                ),
            )
            gaps[i, j] = value
