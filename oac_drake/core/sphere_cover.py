"""Spheres covering a box, cylinder, capsule or sphere, within a stated margin.

The method's constraints are sphere constraints (eq. 15 in docs/method.md), so
a shape becomes a set of spheres whose union contains the shape (the cover is
conservative) and reaches at most ``margin`` beyond it. Every sphere is placed
at the centre ``c`` of a cell of the shape, with the radius ``R`` of the ball
around ``c`` that holds the whole cell; the ball of radius ``depth(c)`` (the
distance from ``c`` to the shape's surface) lies inside the shape, so no point
of the sphere is farther than ``R - depth(c)`` from the shape. Cells are made
fine enough that this bound is at most the margin. Shapes are in their own
frame, with Drake's conventions: a box centred at the origin, a cylinder and a
capsule along z.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from oac_drake.core.validation import check_number
from oac_drake.errors import InvalidInputError, excerpt

#: The kinds of shape a cover is made for.
SHAPE_KINDS = ("sphere", "box", "cylinder", "capsule")
#: The most spheres one cover may have: a finer request is refused.
MAX_COVER_SPHERES = 20_000
#: Below this margin [m] covers grow without bound.
MIN_MARGIN = 1e-4


class SphereCover(NamedTuple):
    """Spheres whose union contains a shape.

    Attributes:
        centers: (m, 3) sphere centres in the shape's frame [m].
        radii: (m,) sphere radii [m].
        excess: a bound on how far any point of the union is from the shape [m].
    """

    centers: np.ndarray
    radii: np.ndarray
    excess: float


def shape_size_count(kind: str) -> int:
    """How many numbers the size of a shape of ``kind`` has.

    sphere: [radius]; box: [x, y, z] full widths; cylinder and capsule:
    [radius, length], the length of the cylindrical part along z.

    Raises:
        InvalidInputError: an unknown kind.
    """
    counts = {"sphere": 1, "box": 3, "cylinder": 2, "capsule": 2}
    if kind not in counts:
        raise InvalidInputError(f"unknown shape kind {kind!r}; allowed: {list(SHAPE_KINDS)}")
    return counts[kind]


def sphere_cover(kind: str, size, margin: float = 0.01) -> SphereCover:
    """The spheres covering a shape, exceeding it by at most ``margin``.

    Args:
        kind: one of :data:`SHAPE_KINDS`.
        size: the shape's size (see :func:`shape_size_count`) [m], each > 0
            (a capsule's length may be 0).
        margin: the largest distance a point of the cover may be from the
            shape [m], >= :data:`MIN_MARGIN`.

    Raises:
        InvalidInputError: an unknown kind, a size of the wrong length or not
            positive, a margin too small, or a cover of more than
            :data:`MAX_COVER_SPHERES` spheres.
    """
    count = shape_size_count(kind)
    size_given = size
    try:
        size = np.asarray(size, dtype=float).ravel()
    except (TypeError, ValueError):
        size = np.full(0, np.nan)  # not numbers: refused below, quoting the value
        given = excerpt(size_given)
    else:
        given = excerpt(size.tolist())
    if size.shape != (count,) or not np.isfinite(size).all():
        raise InvalidInputError(f"a {kind}'s size must be {count} finite numbers; got {given}")
    lengths_may_be_zero = kind == "capsule"
    if np.any(size[:1] <= 0) or np.any(size[1:] < 0 if lengths_may_be_zero else size[1:] <= 0):
        what = "radius" if kind == "sphere" else "size"
        raise InvalidInputError(f"a {kind}'s {what} must be positive; got {size.tolist()}")
    check_number(margin, "the cover margin", low=MIN_MARGIN, unit="m")
    margin = float(margin)
    if kind == "sphere":
        return SphereCover(np.zeros((1, 3)), size.copy(), 0.0)
    if kind == "capsule":
        return _capsule(size[0], size[1] / 2.0, margin)
    if kind == "box":
        return _box(size / 2.0, margin)
    return _cylinder(size[0], size[1] / 2.0, margin)


def _capsule(radius: float, half_length: float, margin: float) -> SphereCover:
    """Spheres of radius ``radius + spacing / 2`` along the axis.

    Every capsule point is within ``radius`` of an axis point, itself within half a spacing
    of a centre.
    """
    intervals = max(1, math.ceil(half_length / margin)) if half_length > 0 else 0
    _check_count(intervals + 1, "capsule")
    z = np.linspace(-half_length, half_length, intervals + 1)
    half_spacing = half_length / intervals if intervals else 0.0
    centers = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    return SphereCover(centers, np.full(z.size, radius + half_spacing), half_spacing)


def _box(half_extents: np.ndarray, margin: float) -> SphereCover:
    """A grid of equal cells, split until they are within the margin.

    A cell's centre is at least its smallest half width deep, so a sphere
    through its corners exceeds the box by at most ``|h| - min(h)``.
    """
    cells = np.ones(3, dtype=int)
    while True:
        half = half_extents / cells
        excess = float(np.linalg.norm(half) - half.min())
        if excess <= margin:
            break
        cells[int(np.argmax(half))] += 1
        _check_count(int(np.prod(cells)), "box")
    axes = [(-1.0 + (2.0 * np.arange(c) + 1.0) / c) * a for c, a in zip(cells, half_extents)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return SphereCover(grid, np.full(len(grid), float(np.linalg.norm(half))), excess)


def _cylinder(radius: float, half_length: float, margin: float) -> SphereCover:
    """Slabs along z, each split into a central disk and rings of sectors.

    A sector cell's farthest points from its centre are its corners (distance
    grows with the angle from the sector's middle and is convex along radii);
    its centre is ``min(radius - r_mid, h)`` deep.
    """
    slabs, rings = 1, 1
    while True:
        h, width = half_length / slabs, radius / rings
        centre_excess = math.hypot(width, h) - min(radius, h)
        ring_limit = math.hypot(width / 2.0, h) - min(width / 2.0, h)
        if centre_excess <= margin and (rings == 1 or ring_limit <= 0.9 * margin):
            break
        split_radius = width > h if centre_excess > margin else width / 2.0 > h
        if split_radius:
            rings += 1
        else:
            slabs += 1
        _check_count(slabs * rings, "cylinder")
    z = (-1.0 + (2.0 * np.arange(slabs) + 1.0) / slabs) * half_length
    planar = [np.zeros((1, 2))]
    planar_radii = [math.hypot(width, h)]
    excess = centre_excess
    for ring in range(1, rings):
        inner, outer = ring * width, (ring + 1) * width
        mid, depth = (inner + outer) / 2.0, min(radius - (inner + outer) / 2.0, h)
        sectors = 3
        while True:
            half_angle = math.pi / sectors
            corners = [
                math.hypot(math.hypot(r * math.cos(half_angle) - mid, r * math.sin(half_angle)), h)
                for r in (inner, outer)
            ]
            bound = max(corners)
            if bound - depth <= margin:
                break
            sectors += 1
            _check_count(slabs * sectors, "cylinder")
        angles = (np.arange(sectors) + 0.5) * (2.0 * math.pi / sectors)
        planar.append(mid * np.column_stack([np.cos(angles), np.sin(angles)]))
        planar_radii.extend([bound] * sectors)
        excess = max(excess, bound - depth)
    xy = np.vstack(planar)
    _check_count(len(xy) * slabs, "cylinder")
    centers = np.column_stack([np.tile(xy, (slabs, 1)), np.repeat(z, len(xy))])
    radii = np.tile(np.asarray(planar_radii), slabs)
    return SphereCover(centers, radii, excess)


def _check_count(count: int, kind: str) -> None:
    if count > MAX_COVER_SPHERES:
        raise InvalidInputError(
            f"covering this {kind} within the margin takes more than {MAX_COVER_SPHERES} "
            "spheres; use a larger cover margin"
        )


def shape_signed_distance(kind: str, size, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of (p, 3) shape-frame points to a shape (< 0 inside).

    Exact for every kind of :data:`SHAPE_KINDS`; used to check covers.
    """
    size = np.asarray(size, dtype=float)
    points = np.asarray(points, dtype=float)
    if kind == "sphere":
        return np.linalg.norm(points, axis=1) - size[0]
    if kind == "capsule":
        z = np.clip(points[:, 2], -size[1] / 2.0, size[1] / 2.0)
        axis = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
        return np.linalg.norm(points - axis, axis=1) - size[0]
    if kind == "box":
        q = np.abs(points) - size / 2.0
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)
    if kind == "cylinder":
        q = np.column_stack(
            [
                np.linalg.norm(points[:, :2], axis=1) - size[0],
                np.abs(points[:, 2]) - size[1] / 2.0,
            ]
        )
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)
    raise InvalidInputError(f"unknown shape kind {kind!r}; allowed: {list(SHAPE_KINDS)}")
