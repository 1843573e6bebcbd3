"""numba kernels of the constraint module: broadphase, critical points, active set, rows.

Each kernel is the loop form of a numpy function of :mod:`oac_drake.core`
(named in its docstring), which stays the reference: the kernels compute the
same quantities in the same order of operations where it matters, and the
property tests hold them to 1e-12. Outputs go to buffers the caller owns,
but for :func:`active_arrays`, whose arrays leave the step.

Links are given as segment arrays (``starts``, ``ends``, ``segment_radius``,
one row per segment), so capsule links (a radius, several segments per link)
take the same kernels; a chain of line links passes X[:-1], X[1:] and zeros.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# The numpy reference's constants, repeated because a kernel cannot read a
# Python module's globals after the module changes (numba freezes them).
MIN_SEGMENT_LENGTH = 1e-12  # core.critical_points
MIN_DIRECTION_NORM = 1e-9  # core.constraint_rows
FAR_END_TOLERANCE = 1e-12  # core.active_set


@njit(cache=True)
def candidates_in_box(points, centers, soi_radii, margin, out):
    """:func:`~oac_drake.core.broadphase.candidate_obstacles`: indices into ``out``, count returned.

    An obstacle is a candidate when its centre is within soi + margin of the
    axis-aligned box of ``points`` on every axis (the numpy function's test).
    """
    low = np.empty(3)
    high = np.empty(3)
    for a in range(3):
        low[a] = points[0, a]
        high[a] = points[0, a]
    for i in range(1, points.shape[0]):
        for a in range(3):
            low[a] = min(low[a], points[i, a])
            high[a] = max(high[a], points[i, a])
    middle = 0.5 * (low + high)
    half = 0.5 * (high - low)
    count = 0
    for j in range(centers.shape[0]):
        grow = soi_radii[j] + margin
        if (
            abs(centers[j, 0] - middle[0]) <= half[0] + grow
            and abs(centers[j, 1] - middle[1]) <= half[1] + grow
            and abs(centers[j, 2] - middle[2]) <= half[2] + grow
        ):
            out[count] = j
            count += 1
    return count


@njit(cache=True)
def segment_frames(starts, ends, directions, lengths):
    """Unit directions e_i and lengths l_i of the segments (eqs. 17-18)."""
    for i in range(starts.shape[0]):
        d0 = ends[i, 0] - starts[i, 0]
        d1 = ends[i, 1] - starts[i, 1]
        d2 = ends[i, 2] - starts[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        lengths[i] = length
        scale = max(length, MIN_SEGMENT_LENGTH)
        directions[i, 0] = d0 / scale
        directions[i, 1] = d1 / scale
        directions[i, 2] = d2 / scale


@njit(cache=True)
def critical_values(
    starts, directions, lengths, segment_radius, centers, soi_radii, candidates, count, alpha, g
):
    """:func:`~oac_drake.core.critical_points.segment_critical_points` and g (15).

    For segment i and candidate obstacle ``candidates[jj]`` (jj < count):
    alpha (17), the distance (18-19), and g = (d - segment_radius[i]) - r_o
    (the numpy path's order; d - 0 is d, so line links get d - r_o exactly),
    into ``alpha[i, jj]`` and ``g[i, jj]``. Returns the smallest g (+inf if none,
    NaN if any is NaN).
    """
    smallest = np.inf
    for i in range(starts.shape[0]):
        s0, s1, s2 = starts[i, 0], starts[i, 1], starts[i, 2]
        e0, e1, e2 = directions[i, 0], directions[i, 1], directions[i, 2]
        length = lengths[i]
        radius = segment_radius[i]
        for jj in range(count):
            j = candidates[jj]
            c0, c1, c2 = centers[j, 0], centers[j, 1], centers[j, 2]
            a = (c0 - s0) * e0 + (c1 - s1) * e1 + (c2 - s2) * e2
            a = min(max(a, 0.0), length)
            x0 = s0 + a * e0 - c0
            x1 = s1 + a * e1 - c1
            x2 = s2 + a * e2 - c2
            value = (np.sqrt(x0 * x0 + x1 * x1 + x2 * x2) - radius) - soi_radii[j]
            alpha[i, jj] = a
            g[i, jj] = value
            if value < smallest or np.isnan(value):  # a NaN stays, as in numpy's min
                smallest = value
    return smallest


@njit(cache=True)
def nearest_of_shapes(g, shape_ids, candidates, count, out):
    """:func:`~oac_drake.core.obstacles.nearest_per_shape` over the candidates, into ``out``.

    Per segment and run of candidates of one shape, the first smallest g is
    kept and the others set to +inf.
    """
    for i in range(g.shape[0]):
        jj = 0
        while jj < count:
            shape = shape_ids[candidates[jj]]
            end = jj
            best = jj
            while end < count and shape_ids[candidates[end]] == shape:
                if g[i, end] < g[i, best]:
                    best = end
                out[i, end] = np.inf
                end += 1
            # numpy's minimum.reduceat propagates a NaN: a NaN run keeps its first NaN.
            for t in range(jj, end):
                if np.isnan(g[i, t]):
                    best = t
                    break
            out[i, best] = g[i, best]
            jj = end


@njit(cache=True)
def _before(value, other):
    """Sort order of :func:`select_active`: ascending, NaN last (numpy's argsort)."""
    if np.isnan(value):
        return False
    return np.isnan(other) or value < other


@njit(cache=True)
def select_pairs(g, alpha, lengths, count, max_rows, influence, links, columns):
    """:func:`~oac_drake.core.active_set.select_active` over (segment, candidate) pairs.

    Writes the kept pairs (closest first, at most ``max_rows``, stable on
    ties) into ``links`` and ``columns`` (candidate positions) and returns
    (kept, active count, violated).
    """
    n = g.shape[0]
    kept = 0
    active = 0
    violated = 0
    for i in range(n):
        for jj in range(count):
            value = g[i, jj]
            if value >= influence:
                continue
            if i < n - 1 and not alpha[i, jj] < lengths[i] - FAR_END_TOLERANCE:
                continue  # on the joint it shares with the next link
            active += 1
            if not value >= 0.0:
                violated += 1
            # Insert after every kept pair that sorts before or ties (stable).
            slot = kept
            while slot > 0 and _before(value, g[links[slot - 1], columns[slot - 1]]):
                slot -= 1
            if slot >= max_rows:
                continue
            last = min(kept, max_rows - 1)
            for t in range(last, slot, -1):
                links[t] = links[t - 1]
                columns[t] = columns[t - 1]
            links[slot] = i
            columns[slot] = jj
            kept = min(kept + 1, max_rows)
    if influence <= 0.0:
        violated = active
    return kept, active, violated


@njit(cache=True)
def _normal_to(e0, e1, e2):
    """A unit normal to a direction (core.constraint_rows._normal_to)."""
    if abs(e2) < 0.9:
        h0, h1, h2 = 0.0, 0.0, 1.0
    else:
        h0, h1, h2 = 1.0, 0.0, 0.0
    n0 = e1 * h2 - e2 * h1
    n1 = e2 * h0 - e0 * h2
    n2 = e0 * h1 - e1 * h0
    norm = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if norm > 0.0:
        return n0 / norm, n1 / norm, n2 / norm
    return 1.0, 0.0, 0.0


@njit(cache=True)
def pair_rows(
    starts,
    directions,
    lengths,
    segment_link,
    segment_radius,
    slides,
    alpha,
    links,
    columns,
    kept,
    candidates,
    centers,
    velocities,
    soi_radii,
    joint_origins,
    joint_axes,
    prismatic,
    theta_dot,
    points,
    normals,
    jacobian,
    g,
    g_dot,
):
    """Rows of the kept pairs (eqs. 15, 21-24): points, normals, J_c, g and dg/dt.

    :func:`~oac_drake.core.constraint_rows.normals_from`,
    :func:`~oac_drake.core.jacobians.projected_jacobians` and
    ``rows_from_jacobian``, row by row. ``segment_link`` maps a segment to the
    link (joint) that moves it; g = (d - segment_radius) - r_o. With ``slides``
    (a chain's line links) a prismatic joint i+1 slides link i's far end, and
    with it the critical point; a capsule is fixed in its link's body.
    """
    n = joint_axes.shape[0]
    for row in range(kept):
        i = links[row]
        link = segment_link[i]
        j = candidates[columns[row]]
        a = alpha[i, columns[row]]
        p0 = starts[i, 0] + a * directions[i, 0]
        p1 = starts[i, 1] + a * directions[i, 1]
        p2 = starts[i, 2] + a * directions[i, 2]
        x0, x1, x2 = p0 - centers[j, 0], p1 - centers[j, 1], p2 - centers[j, 2]
        distance = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if distance <= MIN_DIRECTION_NORM:
            u0, u1, u2 = _normal_to(directions[i, 0], directions[i, 1], directions[i, 2])
        else:
            scale = max(distance, MIN_DIRECTION_NORM)
            u0, u1, u2 = x0 / scale, x1 / scale, x2 / scale
        points[row, 0], points[row, 1], points[row, 2] = p0, p1, p2
        normals[row, 0], normals[row, 1], normals[row, 2] = u0, u1, u2
        # a_j . (p x u) - u . (a_j x o_j), as the numpy reference forms it.
        w0 = p1 * u2 - p2 * u1
        w1 = p2 * u0 - p0 * u2
        w2 = p0 * u1 - p1 * u0
        rate = 0.0
        for k in range(n):
            if k > link:
                jacobian[row, k] = 0.0
                continue
            b0, b1, b2 = joint_axes[k, 0], joint_axes[k, 1], joint_axes[k, 2]
            if prismatic[k]:
                value = u0 * b0 + u1 * b1 + u2 * b2
            else:
                o0, o1, o2 = joint_origins[k, 0], joint_origins[k, 1], joint_origins[k, 2]
                c0 = b1 * o2 - b2 * o1
                c1 = b2 * o0 - b0 * o2
                c2 = b0 * o1 - b1 * o0
                value = (w0 * b0 + w1 * b1 + w2 * b2) - (u0 * c0 + u1 * c1 + u2 * c2)
            jacobian[row, k] = value
        if slides and link + 1 < n and prismatic[link + 1]:
            # The far end slides with joint link+1: the point moves by (alpha / l) a.
            fraction = a / max(lengths[i], MIN_SEGMENT_LENGTH)
            b = joint_axes[link + 1]
            jacobian[row, link + 1] += fraction * (u0 * b[0] + u1 * b[1] + u2 * b[2])
        for k in range(n):
            rate += jacobian[row, k] * theta_dot[k]
        rate -= u0 * velocities[j, 0] + u1 * velocities[j, 1] + u2 * velocities[j, 2]
        g[row] = (distance - segment_radius[i]) - soi_radii[j]
        g_dot[row] = rate


@njit(cache=True)
def evaluate_chain(
    chain_points,
    joint_axes,
    theta_dot,
    prismatic,
    centers,
    velocities,
    soi_radii,
    shape_ids,
    grouped,
    settings,
    frames,
    segment_link,
    scratch,
    indices,
    rows,
):
    """One whole evaluation of a chain of line links in one call (one dispatch from Python).

    The kernels above in the order of
    :func:`~oac_drake.core.evaluation.evaluate_constraints`.

    Args:
        chain_points: (n+1, 3) chain points.
        joint_axes: (n, 3) world joint axes.
        theta_dot: (n,) joint rates.
        prismatic: (n,) prismatic-joint mask.
        centers: (k, 3) obstacle centres.
        velocities: (k, 3) their velocities.
        soi_radii: (k,) their SOI radii.
        shape_ids: (k,) their shapes.
        grouped: whether some shape has several spheres.
        settings: (max_rows, influence distance, prune margin or -1 for none,
            the obstacle count from which to prune).
        frames: (n, 5) per segment: length, unit direction (3), radius.
        segment_link: (n,) int64, the link that moves each segment.
        scratch: (3, n, capacity): alpha, g, and g per shape.
        indices: (3, capacity) int64: all indices, candidates, and (row 2)
            the kept pairs' segments then candidate positions.
        rows: (max_rows, 8 + n): point (3), normal (3), g, dg/dt, J_c (n).

    Returns:
        (kept pairs, active count, violated, smallest g, candidates evaluated,
        whether the candidates are a pruned subset).
    """
    k = centers.shape[0]
    max_rows = int(settings[0])
    starts = chain_points[:-1]
    lengths = frames[:, 0]
    directions = frames[:, 1:4]
    alpha, g, g_shapes = scratch[0], scratch[1], scratch[2]
    candidates = indices[0]
    count = k
    pruned = False
    if settings[2] >= 0.0 and k >= settings[3]:
        found = candidates_in_box(chain_points, centers, soi_radii, settings[2], indices[1])
        if found < k:
            candidates, count, pruned = indices[1], found, True
    segment_frames(starts, chain_points[1:], directions, lengths)
    smallest = critical_values(
        starts, directions, lengths, frames[:, 4], centers, soi_radii, candidates, count, alpha, g
    )
    select_g = g
    if grouped:
        nearest_of_shapes(g, shape_ids, candidates, count, g_shapes)
        select_g = g_shapes
    links = indices[2, :max_rows]
    columns = indices[2, max_rows : 2 * max_rows]
    kept, active, violated = select_pairs(
        select_g, alpha, lengths, count, max_rows, settings[1], links, columns
    )
    pair_rows(
        starts,
        directions,
        lengths,
        segment_link,
        frames[:, 4],
        True,
        alpha,
        links,
        columns,
        kept,
        candidates,
        centers,
        velocities,
        soi_radii,
        starts,
        joint_axes,
        prismatic,
        theta_dot,
        rows[:, 0:3],
        rows[:, 3:6],
        rows[:, 8:],
        rows[:, 6],
        rows[:, 7],
    )
    return kept, active, violated, smallest, count, pruned


@njit(cache=True)
def active_arrays(
    rows, indices, segment_link, shape_ids, kept, max_rows, pruned, scalars, jacobian, ids, vectors
):
    """The kept pairs' fields of ``ActiveConstraints``, into the given blocks.

    From :func:`evaluate_chain`'s ``rows`` and ``indices``: E_c, dE_c/dt and
    g into ``scalars`` (3, kept), J_c into ``jacobian`` (kept, n), the link
    and the obstacle's shape of each row into ``ids`` (2, kept) int64, the
    critical points and the normals into ``vectors`` (2, kept, 3). The caller
    makes the blocks each call (the fields leave the step): numba handing
    new arrays back costs more than that.
    """
    n = rows.shape[1] - 8
    candidates = indices[1] if pruned else indices[0]
    for row in range(kept):
        scalars[2, row] = rows[row, 6]
        scalars[0, row] = -rows[row, 6]
        scalars[1, row] = -rows[row, 7]
        for j in range(n):
            jacobian[row, j] = rows[row, 8 + j]
        for a in range(3):
            vectors[0, row, a] = rows[row, a]
            vectors[1, row, a] = rows[row, 3 + a]
        ids[0, row] = segment_link[indices[2, row]]
        ids[1, row] = shape_ids[candidates[indices[2, max_rows + row]]]
