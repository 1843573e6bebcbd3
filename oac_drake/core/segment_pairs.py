"""Closest points of pairs of segments, in closed form and vectorized.

For segments A(s) = a0 + s (a1 - a0) and B(t) = b0 + t (b1 - b0), s, t in
[0, 1], the squared distance is a convex quadratic on the unit square. Its
minimum is the unconstrained stationary point when that lies inside the
square, and otherwise lies on one of the four edges, where fixing one
parameter leaves the clipped projection of a point on a segment. All five
candidates are formed in closed form for every pair at once and the nearest
is kept. Parallel segments (no unique stationary point) have a minimum on an
edge, so their interior candidate is left out; a segment of zero length is a
point, and its edge candidates coincide.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: A squared length below this is a point; a relative sin^2 of the angle
#: between the segments below this is parallel.
DEGENERATE = 1e-18


class SegmentPairs(NamedTuple):
    """The closest points of c segment pairs.

    Attributes:
        s: (c,) parameter of the closest point on each first segment, in [0, 1].
        t: (c,) parameter on each second segment.
        points_a: (c, 3) closest points on the first segments.
        points_b: (c, 3) closest points on the second segments.
        distances: (c,) |points_b - points_a|.
    """

    s: np.ndarray
    t: np.ndarray
    points_a: np.ndarray
    points_b: np.ndarray
    distances: np.ndarray


def closest_segment_points(
    a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
) -> SegmentPairs:
    """The closest points of the segments a0 -> a1 and b0 -> b1, pair by pair.

    Args:
        a0: (c, 3) starts of the first segments.
        a1: (c, 3) ends of the first segments.
        b0: (c, 3) starts of the second segments.
        b1: (c, 3) ends of the second segments.
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    vectors = np.stack((d1, d2, r), axis=1)
    gram = vectors @ vectors.transpose(0, 2, 1)  # every dot product in one product
    a, b, c, e, f = gram[:, 0, 0], gram[:, 0, 1], gram[:, 0, 2], gram[:, 1, 1], gram[:, 1, 2]
    safe_a = np.where(a <= DEGENERATE, 1.0, a)
    safe_e = np.where(e <= DEGENERATE, 1.0, e)
    denominator = a * e - b * b
    parallel = denominator <= DEGENERATE * np.maximum(a * e, DEGENERATE)
    safe_denominator = np.where(parallel, 1.0, denominator)
    # Candidates (c, 5): the stationary point, then the edges s = 0, s = 1, t = 0, t = 1.
    s = np.empty((a.size, 5))
    t = np.empty((a.size, 5))
    s[:, 0] = (b * f - c * e) / safe_denominator
    t[:, 0] = (a * f - b * c) / safe_denominator
    s[:, 1:3] = (0.0, 1.0)
    t[:, 1] = f / safe_e
    t[:, 2] = (b + f) / safe_e
    s[:, 3] = -c / safe_a
    s[:, 4] = (b - c) / safe_a
    t[:, 3:5] = (0.0, 1.0)
    inside = ~parallel & (s[:, 0] >= 0.0) & (s[:, 0] <= 1.0) & (t[:, 0] >= 0.0) & (t[:, 0] <= 1.0)
    np.minimum(np.maximum(s, 0.0, out=s), 1.0, out=s)
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
    gaps = (r[:, None, :] + s[:, :, None] * d1[:, None, :]) - t[:, :, None] * d2[:, None, :]
    squared = np.add.reduce(gaps * gaps, axis=2)
    squared[:, 0] = np.where(inside, squared[:, 0], np.inf)
    best = np.argmin(squared, axis=1)
    rows = np.arange(a.size)
    s_best, t_best = s[rows, best], t[rows, best]
    points_a = a0 + s_best[:, None] * d1
    points_b = b0 + t_best[:, None] * d2
    distances = np.sqrt(squared[rows, best])
    return SegmentPairs(s_best, t_best, points_a, points_b, distances)
