"""numba kernels of the self-collision rows' candidate values (core.self_collision_rows).

The loop form of :meth:`~oac_drake.core.self_collision_rows.SelfCollisionRows.values`
and of the closest points its rows start from: the capsules' world segments
from the link frames' poses, the bounding-sphere broadphase, and the closed
form of :func:`~oac_drake.core.segment_pairs.closest_segment_points` pair by
pair (the same five candidates, the nearest kept), with no array allocated.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.segment_pairs import DEGENERATE


@njit(cache=True)
def place_capsules(poses, frames, on_base, ends, middles, segments, centres):
    """World segment ends (k, 2, 3) and bounding-sphere centres (k, 3) of the capsules.

    ``ends`` (k, 4, 2) homogeneous ends and ``middles`` (k, 4) homogeneous
    middles in their link's joint frame ``frames[i]``; a base capsule's
    (``on_base``) are already in the world.
    """
    for i in range(frames.shape[0]):
        for e in range(2):
            for r in range(3):
                if on_base[i]:
                    segments[i, e, r] = ends[i, r, e]
                else:
                    pose = poses[frames[i]]
                    segments[i, e, r] = (
                        pose[r, 0] * ends[i, 0, e]
                        + pose[r, 1] * ends[i, 1, e]
                        + pose[r, 2] * ends[i, 2, e]
                        + pose[r, 3]
                    )
        for r in range(3):
            if on_base[i]:
                centres[i, r] = middles[i, r]
            else:
                pose = poses[frames[i]]
                centres[i, r] = (
                    pose[r, 0] * middles[i, 0]
                    + pose[r, 1] * middles[i, 1]
                    + pose[r, 2] * middles[i, 2]
                    + pose[r, 3]
                )


@njit(cache=True)
def closest_parameters(a0, a1, b0, b1):
    """(s, t, squared distance) of the closest points of a0 -> a1 and b0 -> b1."""
    a = b = c = e = f = 0.0
    for r in range(3):
        d1, d2, w = a1[r] - a0[r], b1[r] - b0[r], a0[r] - b0[r]
        a += d1 * d1
        b += d1 * d2
        c += d1 * w
        e += d2 * d2
        f += d2 * w
    safe_a = 1.0 if a <= DEGENERATE else a
    safe_e = 1.0 if e <= DEGENERATE else e
    denominator = a * e - b * b
    parallel = denominator <= DEGENERATE * max(a * e, DEGENERATE)
    best_s = best_t = 0.0
    best = np.inf
    for k in range(5):
        if k == 0:
            if parallel:
                continue
            s = (b * f - c * e) / denominator
            t = (a * f - b * c) / denominator
            if s < 0.0 or s > 1.0 or t < 0.0 or t > 1.0:
                continue
        elif k == 1:
            s, t = 0.0, f / safe_e
        elif k == 2:
            s, t = 1.0, (b + f) / safe_e
        elif k == 3:
            s, t = -c / safe_a, 0.0
        else:
            s, t = (b - c) / safe_a, 1.0
        s = min(max(s, 0.0), 1.0)
        t = min(max(t, 0.0), 1.0)
        squared = 0.0
        for r in range(3):
            gap = (a0[r] - b0[r]) + s * (a1[r] - a0[r]) - t * (b1[r] - b0[r])
            squared += gap * gap
        if squared < best:
            best, best_s, best_t = squared, s, t
    return best_s, best_t, best


@njit(cache=True)
def self_pair_values(segments, centres, pairs, link_b, offset, scale, prune, g):
    """Fills ``g`` (n, P) with +inf and each unpruned pair's scaled value in its distal link's row.

    ``prune`` (P,): a pair whose bounding-sphere centres are at least this
    far apart is left at +inf; an empty array prunes none.
    """
    g[:] = np.inf
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        if prune.shape[0]:
            gap = 0.0
            for r in range(3):
                step = centres[i, r] - centres[j, r]
                gap += step * step
            if not gap < prune[p] * prune[p]:
                continue
        _, _, squared = closest_parameters(
            segments[i, 0], segments[i, 1], segments[j, 0], segments[j, 1]
        )
        g[link_b[p], p] = scale[p] * (np.sqrt(squared) - offset[p])


@njit(cache=True)
def self_pair_points(segments, pairs, columns, points_a, points_b, distances):
    """The closest points (c, 3) and distances (c,) of the pairs ``columns``."""
    for k in range(columns.shape[0]):
        i, j = pairs[columns[k], 0], pairs[columns[k], 1]
        s, t, squared = closest_parameters(
            segments[i, 0], segments[i, 1], segments[j, 0], segments[j, 1]
        )
        for r in range(3):
            points_a[k, r] = segments[i, 0, r] + s * (segments[i, 1, r] - segments[i, 0, r])
            points_b[k, r] = segments[j, 0, r] + t * (segments[j, 1, r] - segments[j, 0, r])
        distances[k] = np.sqrt(squared)
