"""Lower bounds of arm clearances from enclosing volumes: capsules, boxes and spheres.

Each arm body lies in its capsule and in slabs along 13 axes, the first
three an oriented box's (:class:`~oac_drake.measured_clearance.ArmCapsules`),
an obstacle in its covering spheres; a gap between the volumes that is not negative bounds the
distance between what they hold from below. numpy, with the numba kernels
of :mod:`oac_drake.core.compiled.clearance_kernels` tested against it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from oac_drake.core.compiled.clearance_kernels import capsule_pair_gaps, capsule_sphere_gaps
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.segment_pairs import closest_segment_points

#: Taken off every bound [m]. SceneGraph solves some shape pairs iteratively,
#: to about a micrometre: a capsule pair of the shipped arm measures 3.3e-7 m
#: above its analytic gap, and an error the other way must not put a bound
#: above SceneGraph's value.
BOUND_SLACK = 1e-6
#: Samples per batch of the vectorized bounds (bounds memory: batch x bodies x spheres).
BATCH = 256


def obstacle_bounds(
    starts: np.ndarray,
    ends: np.ndarray,
    radius: np.ndarray,
    axes: np.ndarray,
    extent: np.ndarray,
    obstacle_sets: Sequence[ObstacleSet],
) -> np.ndarray:
    """(T,) a lower bound of each sample's smallest arm-obstacle clearance, where it is >= 0.

    The smallest over bodies and spheres of the largest of the centre's
    distances to the capsule and to the box and its separation from each
    slab (``axes``, ``extent``: ``ArmCapsules``, the axes placed as by
    ``world_capsules``), less the radii: the obstacles' physical ones; +inf
    without obstacles.
    """
    bounds = np.full(len(obstacle_sets), np.inf)
    if not radius.size:
        return bounds
    # Consecutive samples sharing one ObstacleSet (fixed obstacles) share a batch.
    begin = 0
    while begin < len(obstacle_sets):
        obstacles = obstacle_sets[begin]
        stop = begin + 1
        while (
            stop < len(obstacle_sets) and stop - begin < BATCH and obstacle_sets[stop] is obstacles
        ):
            stop += 1
        if obstacles.count:
            batch = slice(begin, stop)
            if use_numba():
                gaps = np.empty(stop - begin)
                capsule_sphere_gaps(
                    starts[batch],
                    ends[batch],
                    radius,
                    axes[batch],
                    extent,
                    obstacles.centers,
                    obstacles.physical_radii,
                    gaps,
                )
            else:
                gaps = _sphere_gaps(
                    starts[batch], ends[batch], radius, axes[batch], extent, obstacles
                )
                gaps = np.min(gaps, axis=(1, 2))
            bounds[begin:stop] = gaps - BOUND_SLACK
        begin = stop
    return bounds


def _slab_gaps(extent: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The separation of the intervals ``extent`` (..., 2) and [low, high] on one axis."""
    return np.maximum(extent[..., 0] - high, low - extent[..., 1])


def _sphere_gaps(
    starts: np.ndarray,
    ends: np.ndarray,
    radius: np.ndarray,
    axes: np.ndarray,
    extent: np.ndarray,
    obstacles: ObstacleSet,
) -> np.ndarray:
    """(t, b, m) the body-sphere gap bounds of t samples of b bodies and m spheres.

    numpy; ``capsule_sphere_gaps``' reference.
    """
    direction = ends - starts
    length_sq = np.maximum(np.einsum("tbi,tbi->tb", direction, direction), 1e-300)
    offsets = obstacles.centers[None, None, :, :] - starts[:, :, None, :]
    along = np.einsum("tbmi,tbi->tbm", offsets, direction) / length_sq[..., None]
    np.clip(along, 0.0, 1.0, out=along)
    gaps = offsets - along[..., None] * direction[:, :, None, :]
    sphere = obstacles.physical_radii
    capsule = np.sqrt(np.einsum("tbmi,tbmi->tbm", gaps, gaps)) - sphere - radius[None, :, None]
    # The centre's excess over each slab: the box's three combine into the
    # distance to the box, every slab's is a separation on its own.
    projected = np.einsum("tbmi,tbki->tbmk", offsets, axes)
    low, high = extent[None, :, None, :, 0], extent[None, :, None, :, 1]
    excess = np.maximum(np.maximum(low - projected, projected - high), 0.0)
    box = np.sqrt(np.einsum("tbmk,tbmk->tbm", excess[..., :3], excess[..., :3]))
    return np.maximum(capsule, np.maximum(box, excess.max(axis=3)) - sphere)


def pair_bounds(
    starts: np.ndarray,
    ends: np.ndarray,
    radius: np.ndarray,
    axes: np.ndarray,
    extent: np.ndarray,
    pairs: np.ndarray,
) -> np.ndarray:
    """(T, p) a lower bound of each body pair's gap per sample; ``pairs`` (p, 2) capsule rows."""
    samples = starts.shape[0]
    if not len(pairs):
        return np.zeros((samples, 0))
    if use_numba():
        gaps = np.empty((samples, len(pairs)))
        capsule_pair_gaps(starts, ends, radius, axes, extent, pairs, gaps)
    else:
        gaps = _pair_gaps(starts, ends, radius, axes, extent, pairs)
    return gaps - BOUND_SLACK


def _pair_gaps(
    starts: np.ndarray,
    ends: np.ndarray,
    radius: np.ndarray,
    axes: np.ndarray,
    extent: np.ndarray,
    pairs: np.ndarray,
) -> np.ndarray:
    """(T, p) each body pair's gap bound (numpy; ``capsule_pair_gaps``' reference).

    The larger of the capsules' surface gap and, along each slab axis of
    either body, the separation of that slab from the other's capsule.
    """
    a, b = pairs[:, 0], pairs[:, 1]
    closest = closest_segment_points(
        starts[:, a].reshape(-1, 3),
        ends[:, a].reshape(-1, 3),
        starts[:, b].reshape(-1, 3),
        ends[:, b].reshape(-1, 3),
    )
    gaps = closest.distances.reshape(starts.shape[0], len(pairs)) - radius[a] - radius[b]
    for own, other in ((a, b), (b, a)):
        u, origin = axes[:, own], starts[:, own]  # (t, p, 13, 3), (t, p, 3)
        p0 = np.einsum("tpi,tpki->tpk", starts[:, other] - origin, u)
        p1 = np.einsum("tpi,tpki->tpk", ends[:, other] - origin, u)
        reach = radius[other][None, :, None]
        low, high = np.minimum(p0, p1) - reach, np.maximum(p0, p1) + reach
        gaps = np.maximum(gaps, _slab_gaps(extent[own][None], low, high).max(axis=2))
    return gaps
