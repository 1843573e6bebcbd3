"""Link volumes as capsules fixed on the chain's links (the critical-point geometry).

A chain whose links are the segments between consecutive joint origins needs
nothing of this module. A real arm's links are offset from those segments (the
Panda's elbow by 8 cm), so its link volumes are described by capsules: a
segment fixed in a link's body and a radius, zero or more per link. Each step
the segments are placed in the world from the poses of the chain's joint frames
(:meth:`~oac_drake.core.forward_kinematics.SerialChainKinematics.poses`), and the
critical points are taken on them with g = d_c - r_link - r_o (docs/robots.md,
"Link volumes in the critical points").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.errors import InvalidInputError


class LinkSegments(NamedTuple):
    """Capsules fixed on the links of a chain, as flat per-segment arrays.

    Segments are sorted by link. The endpoints are given twice: in the chain
    body's frame (``arm.bodies[link]``, where they were fitted) and in the
    link's kinematic frame (the frame M'_link whose world pose is
    ``forward.poses(q)[link]``), which is what the per-step path uses.

    Attributes:
        link: (s,) owning chain link of each segment (0-based, non-decreasing).
        start_in_body: (s, 3) segment start in the link body's frame [m].
        end_in_body: (s, 3) segment end in the link body's frame [m].
        radius: (s,) capsule radius r_link [m], >= 0.
        start_in_frame: (s, 3) segment start in the link's kinematic frame [m].
        end_in_frame: (s, 3) segment end in the link's kinematic frame [m].
    """

    link: np.ndarray
    start_in_body: np.ndarray
    end_in_body: np.ndarray
    radius: np.ndarray
    start_in_frame: np.ndarray
    end_in_frame: np.ndarray

    @property
    def count(self) -> int:  # type: ignore[override]  # tuple.count; the name is the API
        """s, the number of segments."""
        return int(self.link.size)


class WorldSegments(NamedTuple):
    """Link segments placed in the world for one configuration.

    Attributes:
        starts: (s, 3) world segment starts.
        ends: (s, 3) world segment ends.
        radius: (s,) capsule radii r_link.
        links: (s,) owning chain link of each segment.
    """

    starts: np.ndarray
    ends: np.ndarray
    radius: np.ndarray
    links: np.ndarray


def make_link_segments(
    link: np.ndarray,
    start_in_body: np.ndarray,
    end_in_body: np.ndarray,
    radius: np.ndarray,
    frame_from_body: np.ndarray,
) -> LinkSegments:
    """Checks the segments, sorts them by link and expresses them in the link frames.

    Args:
        link: (s,) owning chain link of each segment.
        start_in_body: (s, 3) starts in the link bodies' frames.
        end_in_body: (s, 3) ends in the link bodies' frames.
        radius: (s,) radii, >= 0.
        frame_from_body: (n, 4, 4) pose of each chain body in its link's
            kinematic frame.

    Raises:
        InvalidInputError: shapes disagree, an entry is not finite, a radius is
            negative or a link index is out of [0, n).
    """
    n = frame_from_body.shape[0]
    link = np.asarray(link)
    s = link.shape[0] if link.ndim == 1 else -1
    starts = np.asarray(start_in_body, float)
    ends = np.asarray(end_in_body, float)
    radius = np.asarray(radius, float)
    if s < 0 or starts.shape != (s, 3) or ends.shape != (s, 3) or radius.shape != (s,):
        raise InvalidInputError(
            "link segments need link (s,), start and end (s, 3) and radius (s,); got shapes "
            f"{link.shape}, {starts.shape}, {ends.shape}, {radius.shape}"
        )
    if s and (not np.issubdtype(link.dtype, np.integer) or link.min() < 0 or link.max() >= n):
        raise InvalidInputError(f"segment links must be integers in [0, {n}); got {link.tolist()}")
    if not (np.isfinite(starts).all() and np.isfinite(ends).all() and np.isfinite(radius).all()):
        raise InvalidInputError("link segment endpoints and radii must be finite")
    if (radius < 0).any():
        raise InvalidInputError(f"link segment radii must be >= 0; got {radius.tolist()}")
    order = np.argsort(link, kind="stable")
    link, starts, ends, radius = (
        link[order].astype(np.intp),
        starts[order],
        ends[order],
        radius[order],
    )
    rotation, offset = frame_from_body[link, :3, :3], frame_from_body[link, :3, 3]
    in_frame = [np.einsum("sij,sj->si", rotation, p) + offset for p in (starts, ends)]
    arrays = LinkSegments(link, starts, ends, radius, in_frame[0], in_frame[1])
    for array in arrays:
        array.setflags(write=False)
    return arrays


def world_segments(segments: LinkSegments, poses: np.ndarray) -> WorldSegments:
    """The segments in the world, given the (n + 1, 4, 4) poses of the link frames.

    Vectorized over segments: two batched matrix products per step.
    """
    frames = poses[segments.link]
    rotations, origins = frames[:, :3, :3], frames[:, :3, 3]
    starts = np.matmul(rotations, segments.start_in_frame[:, :, None])[..., 0] + origins
    ends = np.matmul(rotations, segments.end_in_frame[:, :, None])[..., 0] + origins
    return WorldSegments(starts, ends, segments.radius, segments.link)


def chain_segments(chain_points: np.ndarray) -> WorldSegments:
    """The segments X_i X_{i+1} of a chain, radius 0: what a chain without capsules uses."""
    n = chain_points.shape[0] - 1
    return WorldSegments(chain_points[:-1], chain_points[1:], np.zeros(n), np.arange(n))


def nearest_per_link(g: np.ndarray, links: np.ndarray) -> np.ndarray:
    """``g`` (s, k) with +inf but in each link's nearest segment to each obstacle.

    A link with several capsules (a hand and its fingers) is one body: one
    constraint row per link and obstacle, as for a chain, not one per capsule
    (their rows would be nearly parallel, and use up the r rows). ``links``
    is sorted; a NaN leaves the link's segments as they are (unknown counts
    as active).
    """
    if links.size < 2 or not (links[1:] == links[:-1]).any():
        return g
    first = np.flatnonzero(np.concatenate(([True], links[1:] != links[:-1])))
    nearest = np.minimum.reduceat(g, first, axis=0)
    counts = np.diff(np.append(first, links.size))
    return np.where(g > np.repeat(nearest, counts, axis=0), np.inf, g)
