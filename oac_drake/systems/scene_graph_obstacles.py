"""Obstacles read from SceneGraph: the geometry a user names, as covering spheres."""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometryId,
    GeometrySet,
    Mesh,
    QueryObject,
    Role,
    SceneGraph,
    SceneGraphInspector,
    Sphere,
)
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.sphere_cover import SphereCover, sphere_cover
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.arm_geometry import arm_geometry_ids

_log = logging.getLogger(__name__)

#: The fastest a scene's obstacle is taken to move [m/s], the bound a scenario
#: file's velocities have: a sphere whose centre jumps faster between two
#: updates appeared, vanished or was placed, and its velocity reads 0.
JUMP_SPEED = 100.0


def shape_cover(inspector: SceneGraphInspector, geometry_id: GeometryId, margin: float):
    """(centres (m, 3) in the geometry's frame G, radii (m,)) covering its shape.

    Spheres, boxes, cylinders and capsules are covered within ``margin``; an
    ellipsoid, a mesh or a convex shape is covered as its bounding box in G
    (a mesh's convex hull), which contains it but may reach farther than the
    margin beyond it.

    Raises:
        InvalidInputError: a shape of another type (a half space has no cover).
    """
    shape = inspector.GetShape(geometry_id)
    offset = np.zeros(3)
    if isinstance(shape, Sphere):
        cover = sphere_cover("sphere", [shape.radius()], margin)
    elif isinstance(shape, Box):
        cover = sphere_cover("box", [shape.width(), shape.depth(), shape.height()], margin)
    elif isinstance(shape, Cylinder):
        cover = sphere_cover("cylinder", [shape.radius(), shape.length()], margin)
    elif isinstance(shape, Capsule):
        cover = sphere_cover("capsule", [shape.radius(), shape.length()], margin)
    elif isinstance(shape, Ellipsoid):
        cover = sphere_cover("box", [2 * shape.a(), 2 * shape.b(), 2 * shape.c()], margin)
    elif isinstance(shape, (Mesh, Convex)):
        hull = shape.GetConvexHull()
        vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        offset = (low + high) / 2.0
        cover = sphere_cover("box", np.maximum(high - low, 1e-6), margin)
    else:
        raise InvalidInputError(
            f"geometry {inspector.GetName(geometry_id)!r} is a {type(shape).__name__}; "
            "SceneGraphObstacles covers spheres, boxes, cylinders, capsules, ellipsoids, "
            "meshes and convex shapes: leave it out of geometry_ids (a ground half space: "
            "proximity_geometry_except(scene_graph, [*arm_geometry_ids(arm), ground_id]))"
        )
    return SphereCover(cover.centers + offset, cover.radii, cover.excess)


def proximity_geometry_except(
    scene_graph: SceneGraph, excluded: Iterable[GeometryId]
) -> list[GeometryId]:
    """Every geometry with the proximity role but the ``excluded``.

    E.g. ``excluded=arm_geometry_ids(arm)`` (``oac_drake.model``): the arm's
    own links, and a tool or gripper welded to them, are not obstacles to it.
    Geometry registered for illustration alone has no proximity role and is
    not an obstacle.
    """
    inspector = scene_graph.model_inspector()
    every = inspector.GetGeometryIds(
        GeometrySet(inspector.GetAllGeometryIds()),
        Role.kProximity,
    )
    skip = set(excluded)
    return sorted((gid for gid in every if gid not in skip), key=lambda gid: gid.get_value())


class SceneGraphObstacles(LeafSystem):
    """The obstacle set of SceneGraph geometry, following it as it moves.

    .. pydrake_system::

        name: SceneGraphObstacles
        input_ports:
        - query_object
        output_ports:
        - obstacles

    Each named geometry is covered by spheres once, at construction, from the
    inspector's shape (:func:`shape_cover`); every ``period`` the covers are
    posed from the query object's frame poses, and the velocities are the
    change since the previous update over the period (zero at the first).
    Geometry i has shape id i; its spheres' SOI reaches ``soi_margin``
    beyond them. The output is the set of the last update (held between).
    """

    def __init__(
        self,
        scene_graph: SceneGraph,
        geometry_ids: Sequence[GeometryId],
        period: float,
        soi_margin: float | Sequence[float] = 0.1,
        cover_margin: float = 0.01,
        arm: ArmKinematics | None = None,
    ):
        """Covers the geometry and declares the update.

        Args:
            scene_graph: the SceneGraph whose geometry is read (already
                registered: its inspector is read here).
            geometry_ids: the geometry that is obstacle, e.g.
                :func:`proximity_geometry_except` of the arm's.
            period: update period [s], e.g. the control period.
            soi_margin: how far each sphere's SOI reaches beyond it [m]; one
                value, or one per geometry.
            cover_margin: how far a cover may reach beyond its shape [m].
            arm: the arm the obstacles are for: geometry of its own
                (:func:`~oac_drake.model.arm_geometry.arm_geometry_ids`) is
                refused. None: not checked.

        Raises:
            InvalidInputError: a period or margin not > 0, a ``soi_margin`` list
                not one value per geometry, an id that is not the SceneGraph's
                geometry, an id given twice, the arm's own geometry, or an
                unsupported shape.
        """
        super().__init__()
        if not (np.isfinite(period) and period > 0):
            raise InvalidInputError(f"period must be a finite number > 0; got {period!r}")
        if isinstance(geometry_ids, GeometryId) or not isinstance(geometry_ids, Iterable):
            raise InvalidInputError(
                f"geometry_ids takes a sequence of GeometryId; got {excerpt(geometry_ids)}"
            )
        geometry_ids = list(geometry_ids)
        try:
            given = np.asarray(soi_margin, dtype=float)
        except (TypeError, ValueError):
            given = np.full(0, np.nan)  # refused below
        if given.ndim > 1 or given.size not in (1, len(geometry_ids)):
            raise InvalidInputError(
                f"soi_margin takes one value, or one per geometry ({len(geometry_ids)}); "
                f"got {excerpt(soi_margin)}"
            )
        margins = np.broadcast_to(given.reshape(-1), (len(geometry_ids),))
        if not (np.isfinite(margins).all() and (margins > 0).all()):
            raise InvalidInputError(f"soi_margin must be > 0; got {soi_margin!r}")
        inspector = scene_graph.model_inspector()
        known = set(inspector.GetAllGeometryIds())
        for gid in geometry_ids:
            if gid not in known:
                raise InvalidInputError(
                    f"geometry_ids holds {excerpt(gid)}, which is not a geometry of this "
                    "SceneGraph: give the ids of its registered geometry (e.g. "
                    "proximity_geometry_except(scene_graph, arm_geometry_ids(arm)))"
                )
        twice = sorted(inspector.GetName(g) for g, k in Counter(geometry_ids).items() if k > 1)
        if twice:
            raise InvalidInputError(
                f"geometry_ids names {twice} more than once: each would take rows of its own"
            )
        own = set(arm_geometry_ids(arm)) if arm is not None else set()
        if own.intersection(geometry_ids):
            names = sorted(inspector.GetName(g) for g in own.intersection(geometry_ids))
            raise InvalidInputError(
                f"geometry_ids holds the arm's own geometry {names}: its links, and a tool "
                "welded to them, are not obstacles to it; leave them out "
                "(proximity_geometry_except(scene_graph, arm_geometry_ids(arm)))"
            )
        if not geometry_ids:
            _log.warning(
                "SceneGraphObstacles over no geometry: the controllers see no obstacle "
                "(geometry with the illustration role alone is none: give obstacles "
                "proximity properties)"
            )
        frames: list = []
        frame_of_sphere, centers, radii, soi, shape_ids = [], [], [], [], []
        for i, gid in enumerate(geometry_ids):
            cover = shape_cover(inspector, gid, cover_margin)
            X_FG = inspector.GetPoseInFrame(gid)
            if not np.isfinite(X_FG.GetAsMatrix34()).all():
                raise InvalidInputError(
                    f"geometry {inspector.GetName(gid)!r} is posed in its frame at a "
                    "non-finite pose"
                )
            frame = inspector.GetFrameId(gid)
            if frame not in frames:
                frames.append(frame)
            frame_of_sphere.append(np.full(len(cover.radii), frames.index(frame)))
            centers.append(X_FG.multiply(cover.centers.T).T)
            radii.append(cover.radii)
            soi.append(cover.radii + margins[i])
            shape_ids.append(np.full(len(cover.radii), i))
        self._frames = frames
        self._period = float(period)
        k = len(geometry_ids)
        self._frame_of_sphere = np.concatenate(frame_of_sphere) if k else np.zeros(0, int)
        self._centers_in_frame = np.vstack(centers) if k else np.zeros((0, 3))
        m = self._centers_in_frame.shape[0]
        self._template = ObstacleSet(
            self._centers_in_frame.copy(),
            None,
            np.concatenate(soi) if k else np.zeros(0),
            np.concatenate(radii) if k else None,
            np.arange(m),
            np.concatenate(shape_ids) if k else None,
        )
        # The last set made and the frame poses it was made from (a memo,
        # checked against the context's own set before it is used).
        self._last: tuple[ObstacleSet, bytes] | None = None
        self._query_port = self.DeclareAbstractInputPort("query_object", Value[QueryObject]())
        self._state_index = self.DeclareAbstractState(Value[object](self._template))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self._obstacles_port = self.DeclareStateOutputPort("obstacles", self._state_index)

    @property
    def num_spheres(self) -> int:
        """m, the spheres covering all the geometry."""
        return self._centers_in_frame.shape[0]

    def get_query_object_input_port(self) -> InputPort:
        """SceneGraph's query object."""
        return self._query_port

    def get_obstacles_output_port(self) -> OutputPort:
        """The ObstacleSet of the last update."""
        return self._obstacles_port

    def centers(self, query: QueryObject) -> np.ndarray:
        """(m, 3) world centres of the covering spheres in ``query``'s poses."""
        return self._posed(*self._frame_poses(query))

    def _frame_poses(self, query: QueryObject) -> tuple[np.ndarray, np.ndarray]:
        poses = [query.GetPoseInWorld(frame) for frame in self._frames]
        rotations = np.array([X.rotation().matrix() for X in poses]).reshape(-1, 3, 3)
        translations = np.array([X.translation() for X in poses]).reshape(-1, 3)
        return rotations, translations

    def _posed(self, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
        f = self._frame_of_sphere
        return np.einsum("sij,sj->si", rotations[f], self._centers_in_frame) + translations[f]

    def _set(self, context, state, initial: bool) -> None:
        rotations, translations = self._frame_poses(
            cast(QueryObject, self._query_port.Eval(context))
        )
        key = rotations.tobytes() + translations.tobytes()
        previous = cast(ObstacleSet, context.get_abstract_state(self._state_index).get_value())
        last = self._last
        if not initial and last and last[0] is previous and last[1] == key and previous.static:
            # The same poses as for the set held, which stands still: the
            # update would write that set again (the state starts as it is).
            return
        centers = self._posed(rotations, translations)
        if not np.isfinite(centers).all():
            raise InvalidInputError(
                "SceneGraphObstacles: the query object poses the named geometry at a "
                "non-finite position"
            )
        if initial:
            velocities = np.zeros_like(centers)
        else:
            velocities = (centers - previous.centers) / self._period
            # A jump no obstacle makes in one period is one appearing, vanishing
            # (ObstacleGeometry parks an absent one 100 m away) or placed anew.
            velocities[np.linalg.norm(velocities, axis=1) > JUMP_SPEED] = 0.0
        centers.flags.writeable = False
        velocities.flags.writeable = False
        obstacles = self._template._in_motion(centers, velocities)
        self._last = (obstacles, key)
        state.get_mutable_abstract_state(self._state_index).set_value(obstacles)

    def _initialize(self, context, state) -> None:
        self._set(context, state, initial=True)

    def _update(self, context, state) -> None:
        self._set(context, state, initial=False)
