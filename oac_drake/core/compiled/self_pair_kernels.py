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


@njit(cache=True)
def _crossing_normal(da, db, min_norm, out):
    """A unit normal to both directions (to ``da`` alone if they are parallel), into ``out``."""
    normal = np.empty(3)
    normal[0] = da[1] * db[2] - da[2] * db[1]
    normal[1] = da[2] * db[0] - da[0] * db[2]
    normal[2] = da[0] * db[1] - da[1] * db[0]
    norm = np.sqrt(normal[0] ** 2 + normal[1] ** 2 + normal[2] ** 2)
    if not norm > min_norm:
        other = (0.0, 0.0, 1.0) if abs(da[2]) < 0.9 else (1.0, 0.0, 0.0)
        normal[0] = da[1] * other[2] - da[2] * other[1]
        normal[1] = da[2] * other[0] - da[0] * other[2]
        normal[2] = da[0] * other[1] - da[1] * other[0]
    length = np.sqrt(normal[0] ** 2 + normal[1] ** 2 + normal[2] ** 2)
    if length > 0:
        for r in range(3):
            out[r] = normal[r] / length
    else:
        out[0], out[1], out[2] = 1.0, 0.0, 0.0


@njit(cache=True)
def _add_projected_row(point, normal, link, origins, axes, prismatic, sign, row):
    """Adds sign * u^T J_p to ``row``, p a point fixed on ``link`` (as core.jacobians does).

    u . (a_j x (p - o_j)) = a_j . (p x u) - u . (a_j x o_j) for a revolute
    joint j <= link, u . a_j for a prismatic one.
    """
    pu0 = point[1] * normal[2] - point[2] * normal[1]
    pu1 = point[2] * normal[0] - point[0] * normal[2]
    pu2 = point[0] * normal[1] - point[1] * normal[0]
    for j in range(link + 1):
        a, o = axes[j], origins[j]
        if prismatic[j]:
            value = normal[0] * a[0] + normal[1] * a[1] + normal[2] * a[2]
        else:
            ao0 = a[1] * o[2] - a[2] * o[1]
            ao1 = a[2] * o[0] - a[0] * o[2]
            ao2 = a[0] * o[1] - a[1] * o[0]
            value = (pu0 * a[0] + pu1 * a[1] + pu2 * a[2]) - (
                normal[0] * ao0 + normal[1] * ao1 + normal[2] * ao2
            )
        row[j] += sign * value


@njit(cache=True)
def self_pair_rows(
    segments, pairs, columns, link_a, link_b, offset, scale, origins, axes, prismatic,
    theta_dot, min_norm, g, error_rate, jacobian, points_b, normals,
):  # fmt: skip
    """The rows of the pairs ``columns``: :meth:`SelfCollisionRows.rows` pair by pair.

    g = scale (d - offset), the normal u from c_a to c_b (any normal to both
    segments where they cross), the row scale u^T (J_b - J_a) with the base
    (link -1) fixed, and dE_c/dt = -row . theta_dot. Outputs (c,), (c,),
    (c, n), (c, 3), (c, 3).
    """
    n = theta_dot.shape[0]
    point_a = np.empty(3)
    for k in range(columns.shape[0]):
        p = columns[k]
        i, j = pairs[p, 0], pairs[p, 1]
        s, t, squared = closest_parameters(
            segments[i, 0], segments[i, 1], segments[j, 0], segments[j, 1]
        )
        for r in range(3):
            point_a[r] = segments[i, 0, r] + s * (segments[i, 1, r] - segments[i, 0, r])
            points_b[k, r] = segments[j, 0, r] + t * (segments[j, 1, r] - segments[j, 0, r])
        distance = np.sqrt(squared)
        if distance <= min_norm:
            _crossing_normal(
                segments[i, 1] - segments[i, 0], segments[j, 1] - segments[j, 0], min_norm,
                normals[k],
            )  # fmt: skip
        else:
            for r in range(3):
                normals[k, r] = (points_b[k, r] - point_a[r]) / distance
        row = jacobian[k]
        row[:] = 0.0
        _add_projected_row(points_b[k], normals[k], link_b[p], origins, axes, prismatic, 1.0, row)
        if link_a[p] >= 0:
            _add_projected_row(point_a, normals[k], link_a[p], origins, axes, prismatic, -1.0, row)
        rate = 0.0
        for c in range(n):
            row[c] *= scale[p]
            rate += row[c] * theta_dot[c]
        error_rate[k] = -rate
        g[k] = scale[p] * (distance - offset[p])
