"""Pruning obstacles that cannot be near any link, before the exact pass."""

from __future__ import annotations

import numpy as np


def candidate_obstacles(
    chain_points: np.ndarray,
    centers_by_axis: np.ndarray,
    soi_radii: np.ndarray,
    margin: float,
) -> np.ndarray:
    """Indices of obstacles that may have g < margin for some link.

    Every critical point lies in the axis-aligned box of the chain points, so
    an obstacle with d_c < r_o + margin has its centre inside that box grown
    by r_o + margin on every side. Obstacles outside it have g >= margin for
    every link and are skipped: the exact pass then costs in proportion to
    the obstacles near the arm.

    Args:
        chain_points: (n+1, 3) chain points.
        centers_by_axis: (3, k) obstacle centres, one row per axis
            (``ObstacleSet.centers_by_axis``): contiguous rows keep the
            comparisons on small, cache-friendly arrays.
        soi_radii: (k,) SOI radii.
        margin: the g below which pairs must be kept [m], >= 0.

    Returns:
        Sorted indices into the obstacles.
    """
    low = chain_points.min(axis=0)
    high = chain_points.max(axis=0)
    middle = 0.5 * (low + high)
    half = 0.5 * (high - low)
    # A box grown by the largest SOI first, then each survivor's own SOI.
    grow = float(soi_radii.max()) + margin
    near = np.abs(centers_by_axis[0] - middle[0]) <= half[0] + grow
    near &= np.abs(centers_by_axis[1] - middle[1]) <= half[1] + grow
    near &= np.abs(centers_by_axis[2] - middle[2]) <= half[2] + grow
    candidates = np.flatnonzero(near)
    offsets = np.abs(centers_by_axis[:, candidates].T - middle)
    inside = offsets <= half[None, :] + (soi_radii[candidates] + margin)[:, None]
    return candidates[inside[:, 0] & inside[:, 1] & inside[:, 2]]
