"""numba kernels of the constraint evaluation on link volumes (capsules fixed on the links).

The loop form of :func:`~oac_drake.core.evaluation.evaluate_constraints` with
``segments`` given (its ``_evaluate_segments``): the world segments from the
link frames' poses, then the kernels of :mod:`.constraint_kernels` on the
segments, with each link's nearest segment the only candidate per obstacle,
no far-end clipping rule and rows fixed on the owning link.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.constraint_kernels import (
    candidates_in_box,
    critical_values,
    nearest_of_shapes,
    pair_rows,
    segment_frames,
    select_pairs,
)


@njit(cache=True)
def place_segments(poses, segment_link, start_in_frame, end_in_frame, ends):
    """:func:`~oac_drake.core.link_segments.world_segments` into ``ends`` (2s, 3).

    Rows 0..s-1 get the world starts R p + o, rows s..2s-1 the world ends, so
    that ``ends`` is also the point set whose box bounds every critical point.
    """
    s = segment_link.shape[0]
    for i in range(s):
        frame = poses[segment_link[i]]
        for a in range(3):
            ends[i, a] = (
                frame[a, 0] * start_in_frame[i, 0]
                + frame[a, 1] * start_in_frame[i, 1]
                + frame[a, 2] * start_in_frame[i, 2]
            ) + frame[a, 3]
            ends[s + i, a] = (
                frame[a, 0] * end_in_frame[i, 0]
                + frame[a, 1] * end_in_frame[i, 1]
                + frame[a, 2] * end_in_frame[i, 2]
            ) + frame[a, 3]


@njit(cache=True)
def nearest_of_links(g, segment_link, count, out):
    """:func:`~oac_drake.core.link_segments.nearest_per_link` over the candidates, into ``out``.

    Per link (a run of equal ``segment_link``) and candidate, the segments
    whose g exceeds the link's smallest become +inf; ties all stay, and a NaN
    smallest leaves the link's segments as they are. ``out`` may be ``g``.
    """
    s = segment_link.shape[0]
    first = 0
    while first < s:
        end = first + 1
        while end < s and segment_link[end] == segment_link[first]:
            end += 1
        for jj in range(count):
            smallest = g[first, jj]
            for i in range(first + 1, end):
                value = g[i, jj]
                # numpy's minimum keeps the first NaN it meets.
                if not np.isnan(smallest) and (value < smallest or np.isnan(value)):
                    smallest = value
            for i in range(first, end):
                value = g[i, jj]
                out[i, jj] = np.inf if value > smallest else value
        first = end


@njit(cache=True)
def evaluate_segments(
    poses,
    theta_dot,
    prismatic,
    centers,
    velocities,
    soi_radii,
    shape_ids,
    grouped,
    settings,
    layout,
    segment_link,
    ends,
    frames,
    scratch,
    indices,
    rows,
):
    """One whole evaluation on link volumes in one call (one dispatch from Python).

    Args:
        poses: (n+1, 4, 4) world poses of the link frames (the last the tip's).
        theta_dot: (n,) joint rates.
        prismatic: (n,) prismatic-joint mask.
        centers: (k, 3) obstacle centres.
        velocities: (k, 3) their velocities.
        soi_radii: (k,) their SOI radii.
        shape_ids: (k,) their shapes.
        grouped: whether some shape has several spheres.
        settings: (max_rows, influence distance, prune margin widened by the
            largest segment radius or -1 for none, the obstacle count from
            which to prune).
        layout: (s, 6) per segment: start and end in its link's frame.
        segment_link: (s,) int64, the owning link of each segment (sorted).
        ends: (2s, 3): the world starts, then the world ends.
        frames: (s, 6) per segment: length, unit direction (3), radius,
            and +inf (the unclipped length the selection sees).
        scratch: (3, s, capacity): alpha, g, and the candidates' g.
        indices: (3, capacity) int64: all indices, candidates, and (row 2)
            the kept pairs' segments then candidate positions.
        rows: (max_rows, 8 + n): point (3), normal (3), g, dg/dt, J_c (n).

    Returns:
        (kept pairs, active count, violated, smallest g, candidates evaluated,
        whether the candidates are a pruned subset).
    """
    k = centers.shape[0]
    s = segment_link.shape[0]
    max_rows = int(settings[0])
    place_segments(poses, segment_link, layout[:, 0:3], layout[:, 3:6], ends)
    starts = ends[:s]
    lengths = frames[:, 0]
    directions = frames[:, 1:4]
    radius = frames[:, 4]
    alpha, g, g_candidates = scratch[0], scratch[1], scratch[2]
    candidates = indices[0]
    count = k
    pruned = False
    if settings[2] >= 0.0 and k >= settings[3]:
        found = candidates_in_box(ends, centers, soi_radii, settings[2], indices[1])
        if found < k:
            candidates, count, pruned = indices[1], found, True
    segment_frames(starts, ends[s:], directions, lengths)
    smallest = critical_values(
        starts, directions, lengths, radius, centers, soi_radii, candidates, count, alpha, g
    )
    source = g
    if grouped:
        nearest_of_shapes(g, shape_ids, candidates, count, g_candidates)
        source = g_candidates
    nearest_of_links(source, segment_link, count, g_candidates)
    links = indices[2, :max_rows]
    columns = indices[2, max_rows : 2 * max_rows]
    kept, active, violated = select_pairs(
        g_candidates, alpha, frames[:, 5], count, max_rows, settings[1], links, columns
    )
    pair_rows(
        starts,
        directions,
        lengths,
        segment_link,
        radius,
        False,
        alpha,
        links,
        columns,
        kept,
        candidates,
        centers,
        velocities,
        soi_radii,
        poses[:-1, :3, 3],
        poses[:-1, :3, 2],
        prismatic,
        theta_dot,
        rows[:, 0:3],
        rows[:, 3:6],
        rows[:, 8:],
        rows[:, 6],
        rows[:, 7],
    )
    return kept, active, violated, smallest, count, pruned
