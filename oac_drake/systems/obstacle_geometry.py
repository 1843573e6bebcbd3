"""Registers obstacles with SceneGraph as their real shapes and moves their frames."""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryId,
    GeometryInstance,
    GeometrySet,
    IllustrationProperties,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    RenderLabel,
    Rgba,
    SceneGraph,
    Shape,
    SourceId,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.validation import as_positive
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.scenarios.obstacle_config import ObstacleConfig

#: Where an obstacle that is absent at the current time is drawn (out of sight).
PARKED = np.array([0.0, 0.0, -100.0])
SOLID = [0.2, 0.3, 0.9, 1.0]
TRANSLUCENT = [0.2, 0.6, 1.0, 0.15]


def drake_shape(obstacle: ObstacleConfig) -> Shape:
    """The Drake shape of a scenario obstacle."""
    if obstacle.kind == "box":
        return Box(*obstacle.size)
    if obstacle.kind == "cylinder":
        return Cylinder(*obstacle.size)
    if obstacle.kind == "capsule":
        return Capsule(*obstacle.size)
    return Sphere(obstacle.physical_radius)


def drake_soi_shape(obstacle: ObstacleConfig) -> Shape:
    """The shape drawn for a scenario obstacle's SOI.

    A sphere's SOI sphere; a shape's, the shape grown by its ``soi_margin``:
    the union of its covering spheres' SOIs reaches that far everywhere (and
    up to the cover's margin farther between the spheres). A grown box keeps
    its corners square where the SOI's are rounded.
    """
    if obstacle.kind == "sphere":
        return Sphere(obstacle.sphere_soi_radius)
    margin = float(obstacle.soi_margin or 0.0)
    size = np.asarray(obstacle.size, dtype=float)
    if obstacle.kind == "box":
        return Box(*(size + 2.0 * margin))
    if obstacle.kind == "cylinder":
        return Cylinder(size[0] + margin, size[1] + 2.0 * margin)
    return Capsule(size[0] + margin, size[1])


class ObstacleGeometry(LeafSystem):
    """A SceneGraph geometry source for the obstacles, as their real shapes.

    .. pydrake_system::

        name: ObstacleGeometry
        input_ports:
        - obstacles
        output_ports:
        - geometry_pose

    Each obstacle is drawn solid, a sphere's SOI translucent. Given the
    scenario's obstacles, each shape also has the proximity role (so
    :class:`~oac_drake.systems.clearance_monitor.ClearanceMonitor` and
    :class:`~oac_drake.systems.scene_graph_obstacles.SceneGraphObstacles` see
    it; it is filtered against every other geometry, so it exerts no contact
    force) and the perception role (a depth camera sees it). A shape's pose
    is its first covering sphere's centre less that sphere's offset; absent
    obstacles are parked at :data:`PARKED`.
    """

    def __init__(
        self,
        scene_graph: SceneGraph,
        physical_radii: Sequence[float] | np.ndarray | None = None,
        soi_radii: Sequence[float] | np.ndarray | None = None,
        *,
        obstacles: Sequence[ObstacleConfig] | None = None,
        sphere_offsets: np.ndarray | None = None,
        source_name: str | None = None,
    ):
        """Registers one frame per obstacle and its geometry.

        Args:
            scene_graph: where to register.
            physical_radii: spheres only: the radii drawn (without ``obstacles``).
            soi_radii: spheres only: the SOI radii drawn (without ``obstacles``),
                one per physical radius.
            obstacles: the scenario's obstacles, any kind; replaces the radii.
            sphere_offsets: (m, 3) the covering spheres' offsets from their
                shape's centre (``ObstacleSource.sphere_offsets``); zeros if None.
            source_name: the geometry source's name, unique in ``scene_graph``.
                None: "obstacles", or "obstacles_2", "obstacles_3", ... when
                taken, so that one SceneGraph can hold several groups.

        Raises:
            InvalidInputError: radii that are not two 1-D arrays of one length
                of finite values > 0, or a ``source_name`` already registered.
        """
        super().__init__()
        # Checked before anything is registered: a refusal leaves the SceneGraph as it was.
        name = _free_source_name(scene_graph, source_name)
        if obstacles is None:
            physical, soi_radii = _sphere_radii(physical_radii, soi_radii)
            obstacles = [
                ObstacleConfig(center=[0.0, 0.0, 0.0], radius=r, soi_radius=soi)
                for r, soi in zip(physical, soi_radii)
            ]
            proximity = False
        else:
            proximity = True
        self._source_id = scene_graph.RegisterSource(name)
        self._frames = []
        self._rotations = []
        self._geometry_ids: list[GeometryId] = []
        for j, obstacle in enumerate(obstacles):
            frame = scene_graph.RegisterFrame(self._source_id, GeometryFrame(f"obstacle_{j}"))
            body = GeometryInstance(RigidTransform(), drake_shape(obstacle), f"obstacle_{j}")
            body.set_illustration_properties(_illustration(SOLID))
            if proximity:
                body.set_proximity_properties(ProximityProperties())
                perception = PerceptionProperties()
                perception.AddProperty("phong", "diffuse", Rgba(*SOLID))
                perception.AddProperty("label", "id", RenderLabel(j + 1))
                body.set_perception_properties(perception)
            self._geometry_ids.append(scene_graph.RegisterGeometry(self._source_id, frame, body))
            soi = GeometryInstance(RigidTransform(), drake_soi_shape(obstacle), f"obstacle_{j}_soi")
            soi.set_illustration_properties(_illustration(TRANSLUCENT))
            scene_graph.RegisterGeometry(self._source_id, frame, soi)
            self._frames.append(frame)
            self._rotations.append(RotationMatrix(obstacle.rotation))
        # The filter holds for the geometry registered by now; the first calc
        # checks that nothing registered later can touch the obstacles.
        self._scene_graph = scene_graph if proximity and self._geometry_ids else None
        if proximity and self._geometry_ids:
            everything = GeometrySet(scene_graph.model_inspector().GetAllGeometryIds())
            scene_graph.collision_filter_manager().Apply(
                CollisionFilterDeclaration().ExcludeBetween(
                    GeometrySet(self._geometry_ids), everything
                )
            )
        counts = [len(o.cover().radii) for o in obstacles] if proximity else [1] * len(obstacles)
        self._first_sphere = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
        m = int(np.sum(counts))
        offsets = np.zeros((m, 3)) if sphere_offsets is None else np.asarray(sphere_offsets)
        self._anchor = offsets[self._first_sphere] if m else np.zeros((0, 3))
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        # One transform per frame, reused: only its translation changes.
        self._transforms = [RigidTransform(R, PARKED.copy()) for R in self._rotations]  # type: ignore[arg-type]  # pydrake stub
        self._laid_out: tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None = None
        # (obstacle set, pose vector) of the last calc
        self._drawn: tuple[ObstacleSet | None, FramePoseVector | None] = (None, None)
        # The poses depend on the obstacles alone: with a source whose
        # obstacles never change, they are drawn once, not once per step.
        self._pose_port = self.DeclareAbstractOutputPort(
            "geometry_pose",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc,
            prerequisites_of_calc={self.input_port_ticket(self._obstacles_port.get_index())},
        )

    @property
    def source_id(self) -> SourceId:
        """The geometry source the obstacles are registered under."""
        return self._source_id

    @property
    def geometry_ids(self) -> list[GeometryId]:
        """The geometry of obstacle j's shape, for j in list order."""
        return list(self._geometry_ids)

    def _layout(self, obstacles: ObstacleSet) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_first_rows` of the set, kept while its shape ids are the same array.

        A moving source's sets share one read-only ``shape_ids`` array, so the
        layout is worked out once, not once per step.
        """
        shapes = obstacles.shape_ids
        if self._laid_out is None or self._laid_out[0] is not shapes:
            self._laid_out = (shapes, _first_rows(shapes, len(self._frames)))
        return self._laid_out[1]

    def get_obstacles_input_port(self) -> InputPort:
        """The obstacles to draw (an ObstacleSet)."""
        return self._obstacles_port

    def get_geometry_pose_output_port(self) -> OutputPort:
        """The frames' poses, for SceneGraph's source pose port."""
        return self._pose_port

    def _check_later_geometry(self) -> None:
        """Refuses proximity geometry registered after this system and not filtered against it.

        SceneGraph's filters hold for the geometry there is when they are
        declared; a link added later would touch an obstacle, and the plant
        stop at the first contact with geometry it does not know.
        """
        inspector = cast(SceneGraph, self._scene_graph).model_inspector()
        ours = set(self._geometry_ids)
        for other in inspector.GetAllGeometryIds():
            if other in ours or inspector.GetProximityProperties(other) is None:
                continue
            if not all(inspector.CollisionFiltered(mine, other) for mine in ours):
                raise InvalidInputError(
                    f"geometry {inspector.GetName(other)!r} was registered after the "
                    "ObstacleGeometry, so its obstacles are not filtered against it and "
                    "would push on it: build the ObstacleGeometry after plant.Finalize() "
                    "and every other geometry"
                )
        self._scene_graph = None  # checked: every later calc skips it

    def _calc(self, context, output) -> None:
        if self._scene_graph is not None:
            self._check_later_geometry()
        obstacles = cast(ObstacleSet, self._obstacles_port.Eval(context))
        poses = cast(FramePoseVector, output.get_mutable_value())
        # Static obstacles arrive as the same set every step: if this output
        # already holds that set's poses, it is still right. The memo keeps
        # both objects alive, so "is" cannot match a recycled object.
        if self._drawn[0] is obstacles and self._drawn[1] is poses:
            return
        frames, rows = self._layout(obstacles)
        places = np.tile(PARKED, (len(self._frames), 1))
        places[frames] = obstacles.centers[rows] - self._anchor[frames]
        poses.clear()
        for frame, transform, place in zip(self._frames, self._transforms, places):
            transform.set_translation(place)
            poses.set_value(frame, transform)
        self._drawn = (obstacles, poses)


def _free_source_name(scene_graph: SceneGraph, name: str | None) -> str:
    """``name``, refused if taken; for None the first free of "obstacles", "obstacles_2", ..."""
    inspector = scene_graph.model_inspector()
    taken = {inspector.GetName(source) for source in inspector.GetAllSourceIds()}
    if name is not None:
        if not isinstance(name, str) or name in taken:
            raise InvalidInputError(
                f"source_name must be a name not yet registered with the SceneGraph "
                f"(taken: {sorted(taken)}), or None to pick one; got {excerpt(name)}"
            )
        return name
    if "obstacles" not in taken:
        return "obstacles"
    return next(f"obstacles_{i}" for i in range(2, len(taken) + 3) if f"obstacles_{i}" not in taken)


def _sphere_radii(physical_radii, soi_radii) -> tuple[list[float], list[float]]:
    """The radii of spheres given without ``obstacles``, checked: one SOI per physical radius."""
    # > 0 as in ObstacleSet; Drake's Sphere aborts the process on a negative radius.
    physical = as_positive(
        () if physical_radii is None else physical_radii, "physical_radii", (None,)
    )
    soi = as_positive(() if soi_radii is None else soi_radii, "soi_radii", (None,))
    if len(physical) != len(soi):
        # zip would drop the obstacles without a partner.
        raise InvalidInputError(
            f"physical_radii and soi_radii must have one entry per obstacle; got "
            f"{len(physical)} physical and {len(soi)} SOI radii"
        )
    return [float(r) for r in physical], [float(r) for r in soi]


def _first_rows(shape_ids: np.ndarray, frame_count: int) -> tuple[np.ndarray, np.ndarray]:
    """The frames (shapes) present and the row of each one's first covering sphere."""
    shapes = np.asarray(shape_ids)
    first = np.ones(shapes.size, dtype=bool)
    first[1:] = shapes[1:] != shapes[:-1]
    rows = np.flatnonzero(first & (shapes >= 0) & (shapes < frame_count))
    return shapes[rows].astype(np.intp), rows


def _illustration(rgba) -> IllustrationProperties:
    return MakePhongIllustrationProperties(rgba)
