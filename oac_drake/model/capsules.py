"""Capsules that enclose each chain link's collision geometry."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, SceneGraphInspector, Sphere
from pydrake.multibody.tree import BodyIndex

from oac_drake.errors import InvalidModelError
from oac_drake.model.mesh_cache import HULL_VERTEX_GRID

if TYPE_CHECKING:  # arm.py fits capsules with this module
    from oac_drake.model.arm import ArmKinematics

#: Sides of the polygon standing in for a circle; it circumscribes the circle.
CIRCLE_SIDES = 32


@dataclass(frozen=True)
class LinkCapsule:
    """The points within ``radius`` of the segment p0 -> p1, fixed in a body.

    Attributes:
        link: chain index of the link (joint) the capsule moves with; -1 for
            the base.
        body_index: the chain body ``arm.bodies[link]`` (the root body for
            the base); p0 and p1 are in its frame.
        p0: segment start in the body frame [m].
        p1: segment end in the body frame [m].
        radius: [m].
    """

    link: int
    body_index: BodyIndex
    p0: np.ndarray
    p1: np.ndarray
    radius: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of each body-frame point (k, 3) to the segment [m]."""
        return _segment_distance(np.asarray(points, float), self.p0, self.p1)

    def volume(self) -> float:
        """Capsule volume [m^3]."""
        length = float(np.linalg.norm(self.p1 - self.p0))
        return np.pi * self.radius**2 * (length + 4.0 * self.radius / 3.0)


def fit_link_capsules(
    arm: ArmKinematics, inspector: SceneGraphInspector, exact_shapes: bool = False
) -> tuple[LinkCapsule, ...]:
    """One capsule per body with collision geometry, for each link of the chain.

    A link is its chain body and every body welded to it (a hand, a flange);
    each capsule is expressed in the chain body's frame. A capsule encloses
    every vertex of its body's collision shapes (the convex hull of a mesh,
    the corners of a box, the circumscribed polygons of a cylinder's rims),
    so it encloses the shapes themselves; the radius is padded by
    :data:`~oac_drake.model.mesh_cache.HULL_VERTEX_GRID` so that it also
    encloses the source mesh vertices a cached hull rounded. A link without
    collision geometry gets no capsule.

    The enclosure of a capsule shape's circumscribed rims reaches a radius
    past each of its ends. ``exact_shapes``: a body whose one collision shape
    is a capsule or a sphere gets that shape itself.

    Args:
        arm: the chain, in a plant registered with a SceneGraph.
        inspector: that SceneGraph's ``model_inspector()``.
        exact_shapes: see above.

    Raises:
        InvalidModelError: a collision shape of a type this does not fit.
    """
    plant = arm.plant
    context = plant.CreateDefaultContext()
    chain_bodies = {body.index() for body in arm.bodies}
    capsules = []
    for link, chain_body in enumerate(arm.bodies):
        welded = [chain_body] + [
            b
            for b in plant.GetBodiesWeldedTo(chain_body)
            if b.index() not in chain_bodies and b.index() != plant.world_body().index()
        ]
        for body in welded:
            capsule = fit_body_capsule(
                plant, context, inspector, link, chain_body, body, exact_shapes
            )
            if capsule is not None:
                capsules.append(capsule)
    return tuple(capsules)


def fit_base_capsules(
    arm: ArmKinematics, inspector: SceneGraphInspector, exact_shapes: bool = False
) -> tuple[LinkCapsule, ...]:
    """Capsules of the arm's base: its root body and the arm's bodies welded to it.

    As :func:`fit_link_capsules`, for the part before joint 0 (link -1),
    each capsule in the root body's frame: the base can be hit by the arm's
    own links.
    """
    plant = arm.plant
    context = plant.CreateDefaultContext()
    root = arm.joints[0].parent_body()
    bodies = [root] + [
        b
        for b in plant.GetBodiesWeldedTo(root)
        if b.index() != root.index() and b.model_instance() == arm.model_instance
    ]
    capsules = (
        fit_body_capsule(plant, context, inspector, -1, root, body, exact_shapes) for body in bodies
    )
    return tuple(capsule for capsule in capsules if capsule is not None)


def fit_body_capsule(
    plant, context, inspector, link, frame_body, body, exact_shapes=False, points=None
) -> LinkCapsule | None:
    """The capsule enclosing ``body``'s collision shapes, in ``frame_body``'s frame.

    Fitted and padded as :func:`fit_link_capsules` fits one, at the plant
    ``context``'s configuration (which fixes where ``body`` lies in
    ``frame_body``, welded to it); ``link`` is recorded as given. None for a
    body without collision geometry. ``points``: the body's
    :func:`body_points`, when the caller has them already.
    """
    geometries = plant.GetCollisionGeometriesForBody(body)
    if exact_shapes and len(geometries) == 1:
        shape = inspector.GetShape(geometries[0])
        if isinstance(shape, (Capsule, Sphere)):
            half = 0.5 * shape.length() if isinstance(shape, Capsule) else 0.0
            X_CB = plant.CalcRelativeTransform(context, frame_body.body_frame(), body.body_frame())
            X_CG = X_CB.multiply(inspector.GetPoseInFrame(geometries[0]))
            ends = X_CG.multiply(np.array([[0.0, 0.0], [0.0, 0.0], [-half, half]]))
            return LinkCapsule(link, frame_body.index(), ends[:, 0], ends[:, 1], shape.radius())
    if points is None:
        points = body_points(plant, context, inspector, frame_body, body)
    if points is None:
        return None
    p0, p1, radius = fit_capsule(points)
    return LinkCapsule(link, frame_body.index(), p0, p1, radius + HULL_VERTEX_GRID)


def body_points(plant, context, inspector, frame_body, body) -> np.ndarray | None:
    """(k, 3) points in ``frame_body``'s frame whose convex hull holds ``body``'s collision shapes.

    The points :func:`fit_body_capsule` fits to (hull vertices, box corners,
    circumscribed rims); None for a body without collision geometry.
    """
    X_CB = plant.CalcRelativeTransform(context, frame_body.body_frame(), body.body_frame())
    points = [
        X_CB.multiply(inspector.GetPoseInFrame(gid).multiply(_shape_points(inspector, gid)))
        for gid in plant.GetCollisionGeometriesForBody(body)
    ]
    return np.hstack(points).T if points else None


#: Directions of a body's slabs in its box's frame: the box's three axes,
#: then the six edge and four corner diagonals (a 26-sided polytope).
SLAB_DIRECTIONS = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    + [[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]]
    + [[1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1]],
    dtype=float,
)
SLAB_DIRECTIONS /= np.linalg.norm(SLAB_DIRECTIONS, axis=1)[:, None]


def enclosing_slabs(capsule: LinkCapsule, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slabs holding ``points`` (k, 3): unit axes (13, 3) and extents (13, 2) [m].

    The first three axes are an oriented box's: the capsule's axis (the
    points' principal direction for a capsule of length 0) and the points'
    principal directions across it. The other ten are that box's edge and
    corner diagonals (:data:`SLAB_DIRECTIONS`). Row i of the extents is the
    lowest and highest offset of the points along axis i from the capsule's
    p0, padded as the capsule is. A body lies in its capsule and in every
    slab, so the distance to any of them bounds the distance to the body from
    below: the box is the tighter one past the flat ends of a cylinder, the
    diagonals where a mesh's corners are cut off, the capsule around a
    rounded shape.
    """
    points = np.asarray(points, float)
    offsets = points - capsule.p0
    axis = capsule.p1 - capsule.p0
    length = float(np.linalg.norm(axis))
    if length > 0.0:
        first = axis / length
    else:
        first = np.linalg.svd(offsets - offsets.mean(axis=0), full_matrices=True)[2][0]
    across = offsets - np.outer(offsets @ first, first)
    directions = np.linalg.svd(across - across.mean(axis=0), full_matrices=True)[2]
    second = directions[0] - (directions[0] @ first) * first
    if np.linalg.norm(second) < 1e-9:  # the points lie on the axis
        second = np.cross(first, np.eye(3)[int(np.argmin(np.abs(first)))])
    second /= np.linalg.norm(second)
    axes = SLAB_DIRECTIONS @ np.stack([first, second, np.cross(first, second)])
    along = offsets @ axes.T
    extent = np.stack([along.min(axis=0), along.max(axis=0)], axis=1)
    extent += np.array([-HULL_VERTEX_GRID, HULL_VERTEX_GRID])
    return axes, extent


def fit_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A small capsule (p0, p1, radius) enclosing every point of (k, 3) ``points``.

    The axis is the points' principal direction through the centre of their
    cross-section's bounding box; the radius is the largest distance from
    that axis, and the segment is as short as that radius allows.
    """
    points = np.asarray(points, float)
    if len(points) == 1:
        return points[0].copy(), points[0].copy(), 0.0
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    axis, u, w = vt[0], vt[1 % len(vt)], np.cross(vt[0], vt[1 % len(vt)])
    across = np.stack([(points - centroid) @ u, (points - centroid) @ w], axis=1)
    middle = 0.5 * (across.min(axis=0) + across.max(axis=0))
    origin = centroid + middle[0] * u + middle[1] * w
    along = (points - origin) @ axis
    radial = np.linalg.norm(points - origin - np.outer(along, axis), axis=1)
    radius = float(radial.max())
    reach = np.sqrt(np.maximum(radius**2 - radial**2, 0.0))
    start, end = float((along + reach).min()), float((along - reach).max())
    if start > end:  # shorter than wide: a sphere about the axial middle
        start = end = 0.5 * (along.min() + along.max())
    p0, p1 = origin + start * axis, origin + end * axis
    # Round-off in the square roots: grow by what the farthest point lacks.
    radius = max(radius, float(_segment_distance(points, p0, p1).max()))
    return p0, p1, radius * (1.0 + 1e-9)


def _shape_points(inspector, gid) -> np.ndarray:
    """Points (3, k) in the geometry frame whose convex hull contains the shape."""
    shape = inspector.GetShape(gid)
    if isinstance(shape, (Mesh, Convex)):
        hull = shape.GetConvexHull()
        return np.array([hull.vertex(i) for i in range(hull.num_vertices())]).T
    if isinstance(shape, Box):
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1)
        return 0.5 * shape.size()[:, None] * corners
    if isinstance(shape, (Cylinder, Capsule)):
        angles = np.linspace(0.0, 2 * np.pi, CIRCLE_SIDES, endpoint=False)
        rim = shape.radius() / np.cos(np.pi / CIRCLE_SIDES)
        circle = np.stack([rim * np.cos(angles), rim * np.sin(angles)])
        half = 0.5 * shape.length()
        if isinstance(shape, Capsule):
            half += shape.radius()  # the caps lie inside the end cylinders of this height
        ends = [np.vstack([circle, np.full(CIRCLE_SIDES, z)]) for z in (-half, half)]
        return np.hstack(ends)
    if isinstance(shape, Sphere):
        return _shape_points_of_box(2.0 * shape.radius())
    raise InvalidModelError(
        f"collision geometry {inspector.GetName(gid)!r} is a {type(shape).__name__}; "
        "capsules are fitted to meshes, convex meshes, boxes, cylinders, capsules and spheres"
    )


def _shape_points_of_box(edge: float) -> np.ndarray:
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1)
    return 0.5 * edge * corners


def _segment_distance(points: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    direction = p1 - p0
    length_sq = float(direction @ direction)
    if length_sq == 0.0:
        return np.linalg.norm(points - p0, axis=1)
    t = np.clip((points - p0) @ direction / length_sq, 0.0, 1.0)
    return np.linalg.norm(points - p0 - np.outer(t, direction), axis=1)


def fit_fixed_capsules(
    arm: ArmKinematics, inspector: SceneGraphInspector
) -> tuple[tuple[np.ndarray, np.ndarray, float], ...]:
    """(p0, p1, radius) in the world enclosing each of the arm's bodies welded to the world.

    The base of an arm does not move, so its capsule is in the world frame;
    fitted and padded as :func:`fit_link_capsules` fits a link's.
    """
    plant = arm.plant
    context = plant.CreateDefaultContext()
    world = plant.world_body()
    capsules = []
    for body in plant.GetBodiesWeldedTo(world):
        if body.model_instance() != arm.model_instance or body.index() == world.index():
            continue
        X_WB = plant.EvalBodyPoseInWorld(context, body)
        points = [
            X_WB.multiply(inspector.GetPoseInFrame(gid).multiply(_shape_points(inspector, gid)))
            for gid in plant.GetCollisionGeometriesForBody(body)
        ]
        if points:
            p0, p1, radius = fit_capsule(np.hstack(points).T)
            capsules.append((p0, p1, radius + HULL_VERTEX_GRID))
    return tuple(capsules)
