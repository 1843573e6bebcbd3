"""Meshcat overlay: active constraints and the end-effector reference, drawn and recorded."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem, OutputPort

from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError

if TYPE_CHECKING:
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
    from oac_drake.systems.trajectory_source import (
        MinimumJerkReference,
        MinimumJerkTrajectorySource,
    )

#: Meshcat path under which the overlay draws (its own subtree).
PREFIX = "/oac_overlay"

#: Default publish period [s]: 32 Hz, half the default MeshcatVisualizer rate.
PUBLISH_PERIOD = 1.0 / 32.0

#: Critical-point markers (and their segments) kept in the pool.
MAX_MARKERS = 8

#: Shortest segment drawn [m]; a zero scale would make the transform singular.
_MIN_LENGTH = 1e-6

POINT_RGBA = Rgba(0.85, 0.05, 0.45, 1.0)
SEGMENT_RGBA = Rgba(0.85, 0.05, 0.45, 1.0)
PATH_RGBA = Rgba(0.1, 0.65, 0.2, 1.0)
REFERENCE_RGBA = Rgba(0.1, 0.65, 0.2, 1.0)


def _draw_on_top(meshcat: Meshcat, path: str) -> None:
    """Renders the object at ``path`` over everything.

    Critical points lie on the link axes, inside the drawn links.
    """
    meshcat.SetProperty(f"{path}/<object>", "material.depthTest", False)
    meshcat.SetProperty(f"{path}/<object>", "renderOrder", 10.0)


class ConstraintOverlay(LeafSystem):
    """Draws the active constraints and the reference path in Meshcat.

    .. pydrake_system::

        name: ConstraintOverlay
        input_ports:
        - active_constraints
        - obstacles
        - ee_reference

    For each active constraint (closest first, up to ``max_markers``) a sphere
    marks its critical point and a rod joins it to its obstacle's centre
    (matched by id); a sphere marks the reference X_d (the first 3 values of
    ``ee_reference``) and a line the whole reference path. Markers are a fixed
    pool moved at each publish, so a Meshcat recording captures them (see
    docs/design.md). ``active_constraints`` may be left unconnected.
    """

    def __init__(
        self,
        meshcat: Meshcat,
        reference_at: Callable[[float], np.ndarray] | None = None,
        end_time: float | None = None,
        *,
        reference_size: int = 9,
        max_markers: int = MAX_MARKERS,
        publish_period: float = PUBLISH_PERIOD,
        path_samples: int = 400,
        prefix: str = PREFIX,
        marker_radius: float = 0.015,
        segment_radius: float = 0.004,
    ):
        """Creates the marker pool and the reference path in Meshcat, and declares the ports.

        Args:
            meshcat: a ``pydrake.geometry.Meshcat``.
            reference_at: callable t -> reference vector (first 3 values X_d),
                sampled over [0, ``end_time``] for the path; None draws no path.
            end_time: end of the sampled path [s] (required with ``reference_at``).
            reference_size: size of the ``ee_reference`` port (9 for m = 3).
            max_markers: size of the marker pool.
            publish_period: periodic publish period [s].
            path_samples: points on the reference path line.
            prefix: the Meshcat path of the overlay; deleted at construction.
            marker_radius: radius of the critical-point spheres [m].
            segment_radius: radius of the rods to the obstacle centres [m].
        """
        super().__init__()
        if max_markers < 0:
            raise InvalidInputError(f"max_markers must be >= 0; got {max_markers}")
        if not publish_period > 0:
            raise InvalidInputError(f"publish_period must be > 0; got {publish_period}")
        if reference_size < 3:
            raise InvalidInputError(f"reference_size must be >= 3; got {reference_size}")
        self._meshcat = meshcat
        self._prefix = prefix.rstrip("/")
        self._slots = [f"{self._prefix}/constraints/{i}" for i in range(int(max_markers))]
        self._reference_path = f"{self._prefix}/reference"
        self._visible = [False] * len(self._slots)

        meshcat.Delete(self._prefix)
        for slot in self._slots:
            meshcat.SetObject(f"{slot}/point", Sphere(marker_radius), POINT_RGBA)
            # A unit-length rod along z from the slot origin; "scale" on
            # "segment" stretches it to the distance to the obstacle centre.
            meshcat.SetObject(f"{slot}/segment/rod", Cylinder(segment_radius, 1.0), SEGMENT_RGBA)
            meshcat.SetTransform(
                f"{slot}/segment/rod",
                RigidTransform([0.0, 0.0, 0.5]),  # type: ignore[call-overload]  # pydrake stub
            )
            for part in ("point", "segment/rod"):
                _draw_on_top(meshcat, f"{slot}/{part}")
            meshcat.SetProperty(slot, "visible", False)
        meshcat.SetObject(self._reference_path, Sphere(0.8 * marker_radius), REFERENCE_RGBA)
        _draw_on_top(meshcat, self._reference_path)
        self.path_vertices: np.ndarray | None = None
        if reference_at is not None:
            if end_time is None or not np.isfinite(end_time):
                raise InvalidInputError("end_time (finite) is required with reference_at")
            times = np.linspace(0.0, float(end_time), max(2, int(path_samples)))
            self.path_vertices = np.array([np.asarray(reference_at(t))[:3] for t in times]).T
            line = f"{self._prefix}/reference_path"
            meshcat.SetLine(line, self.path_vertices, 2.0, PATH_RGBA)  # type: ignore[arg-type]  # pydrake stub
            _draw_on_top(meshcat, line)

        self._active_port = self.DeclareAbstractInputPort(
            "active_constraints", Value[object](ActiveConstraints.none(0))
        )
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        self._reference_port = self.DeclareVectorInputPort("ee_reference", int(reference_size))
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._on_periodic)
        self.DeclareForcedPublishEvent(self._on_forced)
        self.DeclareInitializationPublishEvent(self._on_initialize)

    @property
    def slot_paths(self) -> list[str]:
        """The Meshcat paths of the marker pool, in slot order."""
        return list(self._slots)

    def get_active_constraints_input_port(self) -> InputPort:
        return self._active_port

    def get_obstacles_input_port(self) -> InputPort:
        return self._obstacles_port

    def get_ee_reference_input_port(self) -> InputPort:
        return self._reference_port

    # Handlers return None (success) as Drake's Python event callbacks allow.
    def _on_initialize(self, context):
        self._draw(context, everything=True)

    def _on_periodic(self, context):
        self._draw(context, everything=False)

    def _on_forced(self, context):
        self._draw(context, everything=True)

    def _draw(self, context, everything: bool) -> None:
        """Moves the markers to the current constraints.

        Visibility is sent when it changes, and for every slot when
        ``everything`` (initialization, forced publish), so a recording has a
        key for every slot from its first frame on.
        """
        meshcat = self._meshcat
        t = float(context.get_time())
        active = (
            cast(ActiveConstraints, self._active_port.Eval(context))
            if self._active_port.HasValue(context)
            else None
        )
        obstacles = (
            cast(ObstacleSet, self._obstacles_port.Eval(context))
            if self._obstacles_port.HasValue(context)
            else None
        )
        centers: dict[int, np.ndarray] = {}
        if obstacles is not None:
            centers = {int(i): c for i, c in zip(obstacles.ids, obstacles.centers)}
        shown = 0
        if active is not None:
            for row in range(len(active.obstacle_ids)):
                if shown == len(self._slots):
                    break
                center = centers.get(int(active.obstacle_ids[row]))
                if center is None:
                    continue
                point = np.asarray(active.points[row], dtype=float)
                self._place(self._slots[shown], point, np.asarray(center, dtype=float), t)
                self._show(shown, True, t, everything)
                shown += 1
        for slot in range(shown, len(self._slots)):
            self._show(slot, False, t, everything)
        if self._reference_port.HasValue(context):
            x_d = np.asarray(self._reference_port.Eval(context))[:3]
            meshcat.SetTransform(
                self._reference_path,
                RigidTransform(x_d),  # type: ignore[arg-type]  # pydrake stub
                t,
            )

    def _place(self, slot: str, point: np.ndarray, center: np.ndarray, t: float) -> None:
        offset = center - point
        length = float(np.linalg.norm(offset))
        if length > _MIN_LENGTH:
            rotation = RotationMatrix.MakeFromOneVector(offset / length, 2)
        else:
            rotation = RotationMatrix()
        self._meshcat.SetTransform(
            slot,
            RigidTransform(rotation, point),  # type: ignore[arg-type]  # pydrake stub
            t,
        )
        self._meshcat.SetProperty(
            f"{slot}/segment", "scale", [1.0, 1.0, max(length, _MIN_LENGTH)], t
        )

    def _show(self, slot: int, visible: bool, t: float, everything: bool) -> None:
        if everything or self._visible[slot] != visible:
            self._meshcat.SetProperty(self._slots[slot], "visible", bool(visible), t)
            self._visible[slot] = visible


def add_overlay(
    builder: DiagramBuilder,
    meshcat: Meshcat,
    constraint_system: ObstacleConstraintSystem | None,
    obstacles: OutputPort,
    trajectory: MinimumJerkTrajectorySource | MinimumJerkReference,
    **options: Any,
) -> ConstraintOverlay:
    """Adds a named "constraint_overlay" to ``builder`` and connects it.

    Args:
        builder: the DiagramBuilder (before Build).
        meshcat: the Meshcat to draw in.
        constraint_system: an ObstacleConstraintSystem, or None (no markers).
        obstacles: the ObstacleSet output port the controllers read.
        trajectory: the reference source (its ``reference_at`` and
            ``end_time`` give the path).
        options: keyword settings for :class:`ConstraintOverlay`.

    Returns:
        The overlay.
    """
    port = trajectory.get_ee_reference_output_port()
    overlay = ConstraintOverlay(
        meshcat,
        trajectory.reference_at,
        trajectory.end_time,
        reference_size=port.size(),
        **options,
    )
    builder.AddNamedSystem("constraint_overlay", overlay)
    if constraint_system is not None:
        builder.Connect(
            constraint_system.get_active_constraints_output_port(),
            overlay.get_active_constraints_input_port(),
        )
    builder.Connect(obstacles, overlay.get_obstacles_input_port())
    builder.Connect(port, overlay.get_ee_reference_input_port())
    return overlay
