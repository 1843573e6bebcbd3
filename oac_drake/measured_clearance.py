"""A run's SceneGraph clearances, measured after the run where its metrics need them.

The clearance monitors ask SceneGraph for signed distances; every step they
did so cost about as much as the controller's own step. The metrics need
less than the whole series: the smallest clearance and the samples below
zero. So the run logs only the plant's state, and afterwards each monitor is
evaluated at the samples that can matter, the diagram's context set to that
sample's time and state: the same systems, the same queries, the same values.

Which samples can matter is decided by a lower bound. Each arm body's
collision shapes lie inside a capsule (:func:`~oac_drake.model.capsules.fit_body_capsule`)
and inside slabs along 13 axes, an oriented box and its diagonals
(:func:`~oac_drake.model.capsules.enclosing_slabs`),
an obstacle inside its covering spheres, so a gap between those volumes that is not negative
bounds SceneGraph's distance from below. Samples are measured in order of
their bound until the next bound is neither negative nor below the smallest
value measured: every sample left out is then known to lie above the minimum
and outside collision. See
docs/design.md, "Measuring a run".
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple, cast

import numpy as np
from pydrake.geometry import GeometryId, QueryObject

from oac_drake.core.clearance_bounds import obstacle_bounds, pair_bounds
from oac_drake.core.compiled.chain_kernels import chain_poses_along
from oac_drake.core.compiled.clearance_kernels import place_capsules
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.capsules import (
    SLAB_DIRECTIONS,
    body_points,
    enclosing_slabs,
    fit_body_capsule,
)
from oac_drake.model.link_volumes import frames_from_bodies
from oac_drake.systems.pair_distance import pair_signed_distance

if TYPE_CHECKING:
    from oac_drake.diagrams.scenario_diagram import ScenarioDiagram

#: A capsule's link when it is fixed in the world.
WORLD = -1


class ArmCapsules(NamedTuple):
    """One enclosing capsule per arm body with collision geometry.

    Attributes:
        link: (b,) chain link each capsule moves with; :data:`WORLD` when fixed.
        start: (b, 3) segment start in that link's kinematic frame (the world's) [m].
        end: (b, 3) segment end, likewise [m].
        radius: (b,) [m].
        axes: (b, 13, 3) the unit axes (rows) of the slabs enclosing each
            body, in its link's kinematic frame (the world's): the first
            three a box's, the first of them the capsule's
            (:func:`~oac_drake.model.capsules.enclosing_slabs`).
        extent: (b, 13, 2) each slab's lowest and highest offset along its
            axis from the capsule's start [m].
        of_geometry: each collision geometry's capsule index; a geometry
            missing here (on a body that moves on joints of its own, such as
            a gripper's finger) has no bound.
    """

    link: np.ndarray
    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    axes: np.ndarray
    extent: np.ndarray
    of_geometry: dict[GeometryId, int]


def fit_arm_capsules(
    arm: ArmKinematics, inspector, geometry_ids: Sequence[GeometryId]
) -> ArmCapsules:
    """The capsules of the bodies carrying ``geometry_ids``, from the SceneGraph ``inspector``.

    A body welded to a chain body moves with that link, a body welded to the
    world is fixed; any other body's geometry is left unbounded.
    """
    plant = arm.plant
    context = plant.CreateDefaultContext()
    world = plant.world_body()
    owner: dict = {b.index(): (WORLD, world) for b in plant.GetBodiesWeldedTo(world)}
    for chain_link, chain_body in enumerate(arm.bodies):
        welded = plant.GetBodiesWeldedTo(chain_body)
        owner.update({b.index(): (chain_link, chain_body) for b in welded})
    to_frame = frames_from_bodies(arm)
    rows: dict = {}  # body index -> capsule row
    link: list[int] = []
    start: list[np.ndarray] = []
    end: list[np.ndarray] = []
    radius: list[float] = []
    axes: list[np.ndarray] = []
    extent: list[np.ndarray] = []
    of_geometry: dict[GeometryId, int] = {}
    for gid in geometry_ids:
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        if body is None or body.index() not in owner:
            continue
        if body.index() not in rows:
            capsule_link, frame_body = owner[body.index()]
            points = body_points(plant, context, inspector, frame_body, body)
            if points is None:  # no collision geometry
                continue
            capsule = fit_body_capsule(
                plant,
                context,
                inspector,
                capsule_link,
                frame_body,
                body,
                exact_shapes=True,
                points=points,
            )
            assert capsule is not None  # the body has collision geometry
            slab_axes, slab_extent = enclosing_slabs(capsule, points)
            ends = np.array([capsule.p0, capsule.p1])
            if capsule_link != WORLD:
                X = to_frame[capsule_link]
                ends = ends @ X[:3, :3].T + X[:3, 3]
                slab_axes = slab_axes @ X[:3, :3].T  # offsets from p0 are unchanged
            axes.append(slab_axes)
            extent.append(slab_extent)
            rows[body.index()] = len(link)
            link.append(capsule_link)
            start.append(ends[0])
            end.append(ends[1])
            radius.append(capsule.radius)
        of_geometry[gid] = rows[body.index()]
    return ArmCapsules(
        np.array(link, dtype=np.intp),
        np.array(start).reshape(-1, 3),
        np.array(end).reshape(-1, 3),
        np.array(radius, dtype=float),
        np.array(axes, dtype=float).reshape(-1, len(SLAB_DIRECTIONS), 3),
        np.array(extent, dtype=float).reshape(-1, len(SLAB_DIRECTIONS), 2),
        of_geometry,
    )


def chain_frames(arm: ArmKinematics, states: np.ndarray) -> np.ndarray:
    """(T, n+1, 4, 4) the chain's link frames (the last the tip's) at each logged state (T, 2n)."""
    q_all = np.ascontiguousarray(states[:, arm.position_indices], dtype=float)
    if use_numba():
        frames = np.empty((len(states), arm.num_joints + 1, 4, 4))
        chain_poses_along(arm.forward.terms, q_all, frames)
        return frames
    return np.array([arm.forward.poses(q) for q in q_all]).reshape(-1, arm.num_joints + 1, 4, 4)


def world_capsules(
    capsules: ArmCapsules, arm: ArmKinematics, states: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The capsules and slabs at each logged state (T, 2n), in the world.

    Returns (T, b, 3) starts and ends of the capsules' segments and (T, b, 13, 3)
    the slabs' axes (rows).
    """
    frames = chain_frames(arm, states)
    if not use_numba():
        return placed_capsules(capsules, frames)
    count, bodies = len(states), len(capsules.link)
    starts, ends = np.empty((count, bodies, 3)), np.empty((count, bodies, 3))
    axes = np.empty((count, *capsules.axes.shape))
    place_capsules(
        frames, capsules.link, capsules.start, capsules.end, capsules.axes, starts, ends, axes
    )
    return starts, ends, axes


def placed_capsules(
    capsules: ArmCapsules, frames: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`world_capsules` from the link frames (T, n+1, 4, 4).

    numpy; the reference of the kernel ``place_capsules``.
    """
    moving = capsules.link != WORLD
    placed = frames[:, capsules.link[moving]]
    rotations, origins = placed[..., :3, :3], placed[..., :3, 3]
    count = len(frames)
    starts = np.broadcast_to(capsules.start, (count, *capsules.start.shape)).copy()
    ends = starts.copy()
    ends[:] = capsules.end
    starts[:, moving] = np.einsum("tbij,bj->tbi", rotations, capsules.start[moving]) + origins
    ends[:, moving] = np.einsum("tbij,bj->tbi", rotations, capsules.end[moving]) + origins
    axes = np.broadcast_to(capsules.axes, (count, *capsules.axes.shape)).copy()
    axes[:, moving] = capsules.axes[moving] @ np.swapaxes(rotations, -1, -2)  # rows R a_k
    return starts, ends, axes


def bounded_series(
    lower: np.ndarray, measure: Callable[[int, int], float], also: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A per-sample minimum over p terms, measured where it can be below zero or at its minimum.

    Terms are measured in order of their bound until the next bound is
    neither negative nor below the smallest value measured.

    Args:
        lower: (T, p) a lower bound of each sample's terms, valid where it is >= 0.
        measure: (sample, term) -> the term's value.
        also: sample indices whose terms are all measured whatever their bound.

    Returns:
        (T,) each sample's smallest term, from the measured values and the
        other terms' bounds; (T,) True where that is a measured value. The
        series' minimum and its negative samples are those of the exact
        series; a sample without terms is +inf, exactly.
    """
    samples, terms = lower.shape
    values = lower.copy()
    measured = np.zeros(lower.shape, dtype=bool)
    smallest = np.inf
    flat = lower.ravel()
    for index in np.argsort(flat, kind="stable"):
        if flat[index] >= 0.0 and flat[index] >= smallest:
            break  # every later bound is at least as high
        i, j = divmod(int(index), terms)
        if measured[i, j]:
            continue
        # The sample's other terms that the bound cannot clear yet, while
        # the context holds this sample: one change of state for all of them.
        for k in np.flatnonzero(~measured[i] & ((lower[i] < 0.0) | (lower[i] < smallest))):
            values[i, k] = measure(i, int(k))
            measured[i, k] = True
        smallest = min(smallest, values[i, measured[i]].min())
    for i in () if also is None else also:
        for j in np.flatnonzero(~measured[i]):
            values[i, j] = measure(int(i), int(j))
            measured[i, j] = True
    if not terms:
        return np.full(samples, np.inf), np.ones(samples, dtype=bool)
    nearest = np.argmin(values, axis=1)
    rows = np.arange(samples)
    return values[rows, nearest], measured[rows, nearest]


class RunClearance(NamedTuple):
    """A run's clearances as :func:`measure_run_clearance` measured them.

    Attributes:
        physical: (T,) per sample, the smallest arm-obstacle clearance [m].
        physical_measured: (T,) True where ``physical`` is SceneGraph's
            value; elsewhere it is the capsule bound, which lies above zero
            and above the series' minimum.
        self_clearance: (T,) per sample, the smallest non-adjacent link gap [m].
        self_measured: (T,) likewise for ``self_clearance``.
    """

    physical: np.ndarray
    physical_measured: np.ndarray
    self_clearance: np.ndarray
    self_measured: np.ndarray


def measure_run_clearance(
    built: ScenarioDiagram,
    root_context,
    times: np.ndarray,
    states: np.ndarray,
    also: np.ndarray | None = None,
    obstacles_at: Callable[[float], ObstacleSet] | None = None,
) -> RunClearance:
    """The clearances of a finished run, through its diagram's monitors.

    ``root_context`` is the run's, after it: this sets its time and the
    plant's state to each measured sample's. The monitors depend on nothing
    else (the obstacles are a function of time), so each value is the one
    the monitor would have given during the run.

    Args:
        built: the run's diagram, built with its monitors.
        root_context: the diagram's context.
        times: (T,) logged sample times [s].
        states: (T, 2n) logged plant states of the arm.
        also: sample indices measured whatever their bound.
        obstacles_at: t -> the ObstacleSet present; the run's obstacle
            source's if None.

    Raises:
        InvalidInputError: ``built`` has no monitors.
    """
    if obstacles_at is None:
        obstacles_at = built.obstacle_source.obstacles_at
    monitor, self_monitor = built.clearance_monitor, built.self_clearance_monitor
    if monitor is None or self_monitor is None:
        raise InvalidInputError(
            "measure_run_clearance measures through the diagram's monitors: build it with "
            "monitors=True"
        )
    plant, instance = built.plant, built.arm.model_instance
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    monitor_context = monitor.GetMyContextFromRoot(root_context)
    self_context = self_monitor.GetMyContextFromRoot(root_context)

    query_port = built.scene_graph.get_query_output_port()
    scene_context = built.scene_graph.GetMyContextFromRoot(root_context)
    current = [-1]  # the sample the context holds
    positions = np.ascontiguousarray(states[:, : plant.num_positions(instance)])

    def at(i: int) -> None:
        if current[0] != i:
            plant.SetPositions(plant_context, instance, positions[i])
            current[0] = i

    timed = [-1]  # the sample whose time the context holds

    def physical_at(i: int, _: int) -> float:
        # The obstacles are a function of time; the arm's pairs are not. A
        # change of time invalidates every obstacle output and SceneGraph's
        # obstacle poses, so the time is left alone while the obstacles stay
        # the same (one ObstacleSet object: fixed obstacles).
        if timed[0] < 0 or obstacle_sets[i] is not obstacle_sets[timed[0]]:
            root_context.SetTime(float(times[i]))
            timed[0] = i
        at(i)
        clearance = cast(np.ndarray, monitor.get_clearance_output_port().Eval(monitor_context))
        return float(np.min(clearance, initial=np.inf))

    pairs = self_monitor.measured_pairs(self_context)

    def pair_at(i: int, j: int) -> float:
        # A pair's own query gives what the monitor's pairwise one reports for it.
        at(i)
        query = cast(QueryObject, query_port.Eval(scene_context))
        return pair_signed_distance(query, *pairs[j])

    samples = len(times)
    inspector = built.scene_graph.model_inspector()
    capsules = fit_arm_capsules(built.arm, inspector, monitor.arm_geometry_ids)
    starts, ends, axes = world_capsules(capsules, built.arm, states)
    obstacle_sets = [obstacles_at(float(t)) for t in times]
    lower = obstacle_bounds(starts, ends, capsules.radius, axes, capsules.extent, obstacle_sets)
    if len(capsules.of_geometry) < len(monitor.arm_geometry_ids):
        # Geometry without a capsule: no bound wherever an obstacle is present.
        lower[np.array([s.count > 0 for s in obstacle_sets])] = -np.inf
    physical, measured = bounded_series(lower[:, None], physical_at, also)
    rows = capsules.of_geometry
    bounded = [j for j, (a, b) in enumerate(pairs) if a in rows and b in rows]
    self_lower = np.full((samples, len(pairs)), -np.inf)
    capsule_pairs = np.array(
        [(rows[pairs[j][0]], rows[pairs[j][1]]) for j in bounded], dtype=np.intp
    )
    self_lower[:, bounded] = pair_bounds(
        starts, ends, capsules.radius, axes, capsules.extent, capsule_pairs.reshape(-1, 2)
    )
    self_values, self_measured = bounded_series(self_lower, pair_at)
    return RunClearance(physical, measured, self_values, self_measured)
