"""Critical points of link segments to spherical obstacles (eqs. 17-19 in docs/method.md)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from oac_drake.core.validation import as_array
from oac_drake.errors import InvalidInputError

# Segments shorter than this are treated as points: their direction is undefined
# and alpha is pinned to 0, so coincident joint origins never divide by zero.
MIN_SEGMENT_LENGTH = 1e-12


class CriticalPoints(NamedTuple):
    """Result of :func:`critical_points` for n links and k obstacles.

    Attributes:
        alpha: (n, k) distance of each critical point from the link's first joint.
        points: (n, k, 3) critical points X_c in the chain's frame.
        distances: (n, k) distances d_c from critical point to obstacle centre.
        directions: (n, 3) unit link directions e_i (zero for zero-length links).
        lengths: (n,) link lengths l_i.
    """

    alpha: np.ndarray
    points: np.ndarray
    distances: np.ndarray
    directions: np.ndarray
    lengths: np.ndarray


def critical_points(X: ArrayLike, X_o: ArrayLike) -> CriticalPoints:
    """Closest point of every link segment to every obstacle centre.

    Link i is the segment from chain point X[i] to X[i+1]. For obstacle j,

        alpha_ij = clip(e_i . (X_o,j - X_i), 0, l_i)          (17)
        X_c,ij   = X_i + alpha_ij e_i                          (18)
        d_c,ij   = |X_c,ij - X_o,j|                            (19)

    All n*k pairs are computed at once with array operations.

    Args:
        X: (n+1, 3) chain points X_1..X_{n+1} (joint origins, then the tip).
        X_o: (k, 3) obstacle centres.

    Raises:
        InvalidInputError: for wrong shapes, fewer than two chain points, or
            non-finite entries.
    """
    X = as_array(X, "X (chain points)", (None, 3))
    if X.shape[0] < 2:
        raise InvalidInputError(
            f"X (chain points) needs at least 2 rows (one link); got {X.shape[0]}"
        )
    X_o = as_array(X_o, "X_o (obstacle centres)", (None, 3))
    return critical_points_unchecked(X, X_o)


def critical_points_unchecked(X: np.ndarray, X_o: np.ndarray) -> CriticalPoints:
    """:func:`critical_points` without argument checks, for the per-step path."""
    return segment_critical_points(X[:-1], X[1:], X_o)


def segment_critical_points(
    starts: np.ndarray, ends: np.ndarray, X_o: np.ndarray
) -> CriticalPoints:
    """Eqs. 17-19 for arbitrary segments: starts (s, 3) -> ends (s, 3), no checks.

    The critical-point core: a chain's links are the segments X[:-1] -> X[1:];
    a link volume's capsules (:mod:`oac_drake.core.link_segments`) give their
    own. ``alpha`` is measured from each segment's start.
    """
    segments = ends - starts
    # add.reduce: np.einsum and ndarray.sum cost more per call on arrays this small.
    lengths = np.sqrt(np.add.reduce(segments * segments, axis=1))
    # A zero-length segment has a zero "direction", so alpha = 0 and X_c = X_i.
    directions = segments / np.maximum(lengths, MIN_SEGMENT_LENGTH)[:, None]
    offsets = X_o[None, :, :] - starts[:, None, :]
    alpha = np.matmul(offsets, directions[:, :, None])[..., 0]
    alpha = np.minimum(np.maximum(alpha, 0.0), lengths[:, None])
    points = starts[:, None, :] + alpha[:, :, None] * directions[:, None, :]
    gaps = points - X_o[None, :, :]
    distances = np.sqrt(np.add.reduce(gaps * gaps, axis=2))
    return CriticalPoints(alpha, points, distances, directions, lengths)
