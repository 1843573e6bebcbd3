"""Registers obstacles with SceneGraph and moves their frames, for drawing."""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.geometry import (
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    IllustrationProperties,
    MakePhongIllustrationProperties,
    SceneGraph,
    SourceId,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort

from oac_drake.core.obstacles import ObstacleSet

#: Where an obstacle that is absent at the current time is drawn (out of sight).
PARKED = np.array([0.0, 0.0, -100.0])


class ObstacleGeometry(LeafSystem):
    """A SceneGraph geometry source drawing each obstacle and its SOI.

    .. pydrake_system::

        name: ObstacleGeometry
        input_ports:
        - obstacles
        output_ports:
        - geometry_pose

    The physical sphere is drawn solid and the SOI translucent, with the
    illustration role only: they exert no contact force. Absent obstacles are
    parked at :data:`PARKED`.
    """

    def __init__(
        self,
        scene_graph: SceneGraph,
        physical_radii: Sequence[float] | np.ndarray,
        soi_radii: Sequence[float] | np.ndarray,
    ):
        super().__init__()
        self._source_id = scene_graph.RegisterSource("obstacles")
        self._frames = []
        for j, (radius, soi) in enumerate(zip(physical_radii, soi_radii)):
            frame = scene_graph.RegisterFrame(self._source_id, GeometryFrame(f"obstacle_{j}"))
            for name, r, rgba in (
                (f"obstacle_{j}", radius, [0.2, 0.3, 0.9, 1.0]),
                (f"obstacle_{j}_soi", soi, [0.2, 0.6, 1.0, 0.15]),
            ):
                geometry = GeometryInstance(RigidTransform(), Sphere(r), name)
                properties: IllustrationProperties = MakePhongIllustrationProperties(
                    rgba  # type: ignore[arg-type]  # pydrake stub
                )
                geometry.set_illustration_properties(properties)
                scene_graph.RegisterGeometry(self._source_id, frame, geometry)
            self._frames.append(frame)
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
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
        return self._source_id

    def get_obstacles_input_port(self) -> InputPort:
        return self._obstacles_port

    def get_geometry_pose_output_port(self) -> OutputPort:
        return self._pose_port

    def _calc(self, context, output) -> None:
        obstacles = cast(ObstacleSet, self._obstacles_port.Eval(context))
        poses = cast(FramePoseVector, output.get_mutable_value())
        # Static obstacles arrive as the same set every step: if this output
        # already holds that set's poses, it is still right. The memo keeps
        # both objects alive, so "is" cannot match a recycled object.
        if self._drawn[0] is obstacles and self._drawn[1] is poses:
            return
        centers = {int(i): c for i, c in zip(obstacles.ids, obstacles.centers)}
        poses.clear()
        for j, frame in enumerate(self._frames):
            poses.set_value(frame, RigidTransform(centers.get(j, PARKED)))
        self._drawn = (obstacles, poses)
