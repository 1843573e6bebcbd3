"""Obstacles seen by a depth camera: a point cloud, cropped, thinned, without the arm."""

from __future__ import annotations

import dataclasses
import logging
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.perception import PointCloud
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort

from oac_drake.core.compiled.chain_kernels import chain_poses
from oac_drake.core.compiled.cloud_kernels import (
    capsule_clearance,
    capsule_frames,
    cluster_frame,
    nearest_outside,
)
from oac_drake.core.compiled.track_kernels import MAX_VELOCITY_MEMORY
from oac_drake.core.obstacles import MAX_OBSTACLE_ID, ObstacleSet
from oac_drake.core.validation import as_array, check_flag, check_number
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.capsules import LinkCapsule
from oac_drake.systems.voxel_thinning import VoxelThinning

_log = logging.getLogger(__name__)

#: Ids of a cluster's points: cluster id * this + the point's index in the frame.
POINTS_PER_CLUSTER_ID = 1 << 13

#: The tracks of a frame without clusters.
_NO_TRACKS = np.zeros((0, 6))


@dataclass(frozen=True)
class PointCloudSettings:
    """How a point cloud becomes obstacles.

    Attributes:
        rate: frames per second [Hz]: the cloud is read at this rate, and the
            obstacles are held between frames.
        workspace_min: lower corner of the box points are kept in [m].
        workspace_max: upper corner [m].
        voxel_size: edge of the voxels the cloud is thinned to [m].
        point_soi: SOI radius of each point [m].
        max_points: the most points kept: those nearest the arm's capsules.
        self_margin: a point within a link capsule's radius plus this is the
            arm's own [m].
        cluster_distance: points closer than this are one cluster, one shape [m].
        cluster_velocity: give each cluster the velocity of its track: its
            centroids filtered over frames (else every point is at rest).
        velocity_memory: the memory m of each cluster's track, a critically
            damped alpha-beta filter of its centroids (alpha = 1 - m^2,
            beta = (1 - m)^2), in [0, 0.95]: 0 is the raw difference of the
            last two centroids over the period; larger is smoother and
            slower (at 0.5 the velocity's error from white centroid noise
            is 0.19 of the raw difference's, and a step of speed is
            followed to 10 % in 6 frames).
        predict: between frames, move each point with its cluster's velocity
            from the frame's time (with ``cluster_velocity``), rather than
            hold it where the frame saw it.
    """

    rate: float = 30.0
    workspace_min: Sequence[float] = (-1.0, -1.0, 0.05)
    workspace_max: Sequence[float] = (1.0, 1.0, 1.6)
    voxel_size: float = 0.02
    point_soi: float = 0.12
    max_points: int = 256
    self_margin: float = 0.03
    cluster_distance: float = 0.05
    cluster_velocity: bool = False
    velocity_memory: float = 0.5
    predict: bool = False


@dataclass(frozen=True)
class _Frame:
    """What one frame left: the obstacles, the clusters' centroids, ids and tracks, its time.

    ``tracks`` (c, 6) holds each cluster's filtered position and velocity:
    the state the next frame's clusters of the same id continue.
    """

    obstacles: ObstacleSet
    centroids: np.ndarray
    cluster_ids: np.ndarray
    tracks: np.ndarray
    next_id: int
    time: float = 0.0

    def __deepcopy__(self, memo) -> _Frame:
        # Never changed once made: Drake's per-update copy of the state can share it.
        return self


class PointCloudObstacles(LeafSystem):
    """The obstacle set of a depth camera's point cloud, minus the arm.

    .. pydrake_system::

        name: PointCloudObstacles
        input_ports:
        - point_cloud
        - state
        output_ports:
        - obstacles

    At ``rate`` (and at initialization) the cloud is cropped to the
    workspace box and thinned to one point per voxel, the voxels and
    centroids of Drake's ``VoxelizedDownSample``
    (:class:`~oac_drake.systems.voxel_thinning.VoxelThinning`), and every
    point within a link capsule of the arm (posed from ``state``) plus
    ``self_margin`` is dropped. Of the rest the ``max_points`` nearest the
    arm's capsules are kept. Each point is a sphere obstacle of SOI
    ``point_soi`` and physical radius half a voxel's diagonal. Points closer
    than ``cluster_distance`` are one cluster, which is one shape (one
    candidate row per link, the nearest point); a cluster keeps its id from
    frame to frame when its centroid is the nearest of the last frame's,
    within twice the cluster distance, and continues its track: a position
    and velocity filtered over the frames (an alpha-beta filter of memory
    ``velocity_memory``); a new cluster starts at rest, and a cluster not seen
    in a frame loses its id and its track. With ``cluster_velocity`` each
    point has its cluster's track velocity. The output is the last frame's set,
    held; with ``predict``, moved with those velocities since the frame.
    ``point_soi`` must exceed the thickest link capsule's radius plus
    ``self_margin``, so that a point at a link's SOI is never taken for the
    arm's own.
    """

    def __init__(
        self,
        arm: ArmKinematics,
        capsules: Sequence[LinkCapsule],
        settings: PointCloudSettings | None = None,
        fixed_capsules: Sequence[tuple[np.ndarray, np.ndarray, float]] = (),
    ):
        """Expresses the capsules in the chain's joint frames and declares the update.

        Args:
            arm: the chain whose points are removed.
            capsules: its link capsules (:func:`~oac_drake.model.capsules.fit_link_capsules`).
            settings: the crop, thinning, filter and clustering.
            fixed_capsules: (p0, p1, radius) in the world of geometry that does
                not move (the arm's base), removed the same way.

        Raises:
            InvalidInputError: a setting of the wrong type or out of its range.
        """
        super().__init__()
        self._settings = s = settings or PointCloudSettings()
        _check(s)
        self._arm = arm
        self._q_index = arm.state_selectors()[0]
        self._period = 1.0 / s.rate
        self._thinning = VoxelThinning(
            np.asarray(s.workspace_min, float), np.asarray(s.workspace_max, float), s.voxel_size
        )
        # Capsule ends in the frame M'_i that SerialChainKinematics.poses
        # gives for their link: at runtime one batched transform poses them.
        context = arm.plant.CreateDefaultContext()
        q = np.zeros(arm.num_joints)
        q_plant = arm.plant.GetPositions(context, arm.model_instance)
        q[:] = np.asarray(q_plant)[arm.position_indices]
        poses = arm.forward.poses(q)
        links, ends = [], []
        for capsule in capsules:
            body = arm.plant.get_body(capsule.body_index)
            X_WB = arm.plant.EvalBodyPoseInWorld(context, body).GetAsMatrix4()
            X_MB = np.linalg.inv(poses[capsule.link]) @ X_WB
            ends.append([X_MB[:3, :3] @ p + X_MB[:3, 3] for p in (capsule.p0, capsule.p1)])
            links.append(capsule.link)
        self._links = np.asarray(links, int)
        self._ends_in_link = np.asarray(ends, float).reshape(-1, 2, 3)
        self._radii = np.array([c.radius for c in capsules] + [f[2] for f in fixed_capsules])
        reach = max((c.radius for c in capsules), default=0.0) + s.self_margin
        if s.point_soi <= reach:
            # A link held at a point's SOI would have that point inside its
            # filter volume: the point would vanish as the arm's own.
            raise InvalidInputError(
                f"point_soi {s.point_soi} must exceed the thickest link capsule's radius plus "
                f"self_margin ({reach:.4g} m): points at a link's SOI would be removed "
                "as the arm's own"
            )
        self._fixed_ends = np.asarray([[f[0], f[1]] for f in fixed_capsules], float).reshape(
            -1, 2, 3
        )
        self._physical_radius = 0.5 * np.sqrt(3.0) * s.voxel_size
        # Whether this run's first frame was looked at for a point in the crop.
        self._blind_checked = False
        self._thinned = 0  # the last frame's points in the crop, thinned
        if self._physical_radius > s.self_margin:
            # The cloud is thinned before the arm's points are removed: a voxel
            # holding the arm's points and an obstacle's averages to a point
            # that can lie outside the arm's capsules plus the margin.
            _log.warning(
                "voxel_size %.4g m: half a voxel's diagonal (%.4g m) exceeds self_margin "
                "%.4g m, so a voxel mixing the arm's points with an obstacle's can become a "
                "phantom obstacle beside the arm",
                s.voxel_size,
                self._physical_radius,
                s.self_margin,
            )
        # Per-frame work space: the chain's poses, the capsules, the clearance.
        self._terms = arm.forward.terms
        self._poses = np.empty((arm.num_joints + 1, 4, 4))
        self._frames = np.empty((self._radii.shape[0], 8))
        self._clearance = np.empty(0)
        self._chosen = np.empty(s.max_points, dtype=np.int64)
        self._chosen_clearance = np.empty(s.max_points)
        self._cloud_port = self.DeclareAbstractInputPort("point_cloud", Value[PointCloud]())
        self._state_port = self.DeclareVectorInputPort("state", 2 * arm.num_joints)
        empty = _Frame(ObstacleSet.empty(), np.zeros((0, 3)), np.zeros(0, int), _NO_TRACKS, 0)
        self._frame_index = self.DeclareAbstractState(Value[object](empty))
        self._obstacles_index = self.DeclareAbstractState(Value[object](empty.obstacles))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        if s.predict:
            self._obstacles_port = self.DeclareAbstractOutputPort(
                "obstacles",
                lambda: Value[object](empty.obstacles),
                self._calc_predicted,
                prerequisites_of_calc={
                    self.time_ticket(),
                    self.abstract_state_ticket(self._frame_index),
                },
            )
        else:
            self._obstacles_port = self.DeclareStateOutputPort("obstacles", self._obstacles_index)

    @property
    def period(self) -> float:
        """Time between frames [s]."""
        return self._period

    @property
    def capsule_radii(self) -> np.ndarray:
        """(c,) radii of the capsules of :meth:`capsule_segments` [m]."""
        return self._radii.copy()

    def get_point_cloud_input_port(self) -> InputPort:
        """The camera's cloud, in the world frame (``DepthImageToPointCloud``)."""
        return self._cloud_port

    def get_state_input_port(self) -> InputPort:
        """The arm's state [q; v] (the plant's per-instance order)."""
        return self._state_port

    def get_obstacles_output_port(self) -> OutputPort:
        """The ObstacleSet of the last frame (moved since, with ``predict``)."""
        return self._obstacles_port

    def capsule_segments(self, q: np.ndarray) -> np.ndarray:
        """(c, 2, 3) world ends of every capsule (links, then fixed) at q (chain order)."""
        poses = self._arm.forward.poses(q)[self._links]
        moving = (
            np.einsum("cij,ckj->cki", poses[:, :3, :3], self._ends_in_link) + poses[:, None, :3, 3]
        )
        return np.concatenate((moving, self._fixed_ends))

    def arm_clearance(self, points: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(k,) distance of each world point (k, 3) to the arm's capsules' surfaces [m]."""
        xyz = np.array(np.asarray(points, dtype=np.float64).T)
        clearance = np.empty(xyz.shape[1])
        capsule_clearance(xyz[0], xyz[1], xyz[2], self._capsule_frames(q), clearance)
        return clearance

    def _capsule_frames(self, q: np.ndarray) -> np.ndarray:
        """(c, 8) the capsules at q (chain order), for the compiled clearance."""
        chain_poses(self._terms, np.ascontiguousarray(q, dtype=np.float64), self._poses)
        capsule_frames(
            self._poses,
            self._links,
            self._ends_in_link,
            self._fixed_ends,
            self._radii,
            self._frames,
        )
        return self._frames

    def points(self, cloud: PointCloud, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kept points (k, 3), nearest the arm first, and their clearance to it (k,)."""
        s = self._settings
        xyz = self._thinning.thin(cloud)
        k = self._thinned = xyz.shape[1]
        if self._clearance.shape[0] < k:
            self._clearance = np.empty(k)
        clearance = self._clearance[:k]
        capsule_clearance(xyz[0], xyz[1], xyz[2], self._capsule_frames(q), clearance)
        m = nearest_outside(
            clearance, s.self_margin, s.max_points, self._chosen, self._chosen_clearance
        )
        chosen = self._chosen[:m]
        return np.ascontiguousarray(xyz[:, chosen].T), clearance[chosen]

    def _initialize(self, context, state) -> None:
        """A run's first frame; the blind-camera warning is a run's own."""
        self._blind_checked = False
        self._update(context, state)

    def _update(self, context, state) -> None:
        s = self._settings
        cloud = cast(PointCloud, self._cloud_port.Eval(context))
        q = cast(np.ndarray, self._state_port.Eval(context))[self._q_index]
        xyz, _ = self.points(cloud, q)
        if not self._blind_checked:
            self._blind_checked = True
            self._warn_if_blind(context.get_time())
        previous = cast(_Frame, context.get_abstract_state(self._frame_index).get_value())
        frame = dataclasses.replace(self._clustered(xyz, previous, s), time=context.get_time())
        state.get_mutable_abstract_state(self._frame_index).set_value(frame)
        state.get_mutable_abstract_state(self._obstacles_index).set_value(frame.obstacles)

    def _warn_if_blind(self, t: float) -> None:
        """Warns when the frame had no point in the crop (a run's first frame).

        A camera that sees nothing (pointed away, a sensor pose or a crop
        that misses the workspace) gives no obstacle, and the status stays
        OK: said in the log.
        """
        if not self._thinned:
            _log.warning(
                "PointCloudObstacles: the frame at t = %.3f s has no point within the crop "
                "box: the controllers see no obstacle (a camera that sees nothing, or a "
                "crop that misses the workspace, looks the same; logged once a run)",
                t,
            )

    def _calc_predicted(self, context, output) -> None:
        frame = cast(_Frame, context.get_abstract_state(self._frame_index).get_value())
        obstacles = frame.obstacles
        elapsed = context.get_time() - frame.time
        if obstacles.static or elapsed <= 0.0:
            output.set_value(obstacles)
            return
        output.set_value(obstacles.moved(obstacles.centers + elapsed * obstacles.velocities))

    def _clustered(self, xyz: np.ndarray, previous: _Frame, s: PointCloudSettings) -> _Frame:
        """Groups the points into clusters, matches them to the last frame's, makes the set."""
        k = xyz.shape[0]
        if k == 0:
            return _Frame(
                ObstacleSet.empty(),
                np.zeros((0, 3)),
                np.zeros(0, int),
                _NO_TRACKS,
                previous.next_id,
            )
        centroids, ids, tracks, next_id, grouped, velocities, point_ids, shape_ids = cluster_frame(
            xyz,
            s.cluster_distance,
            previous.centroids,
            previous.cluster_ids,
            previous.tracks,
            2.0 * s.cluster_distance,
            self._period,
            s.velocity_memory,
            previous.next_id,
            MAX_OBSTACLE_ID // POINTS_PER_CLUSTER_ID,
            POINTS_PER_CLUSTER_ID,
        )
        obstacles = ObstacleSet(
            grouped,
            velocities if s.cluster_velocity else None,
            np.full(k, s.point_soi),
            np.full(k, self._physical_radius),
            point_ids,
            shape_ids,
        )
        return _Frame(obstacles, centroids, ids, tracks, int(next_id))


def _check(s: PointCloudSettings) -> None:
    """Raises InvalidInputError naming the first setting of the wrong type or out of its range."""
    for name, low, high in (
        ("rate", 0.1, 1000.0),
        ("voxel_size", 1e-3, 1.0),
        ("point_soi", 1e-3, 10.0),
        ("self_margin", 0.0, 1.0),
        ("cluster_distance", 1e-3, 10.0),
        ("velocity_memory", 0.0, MAX_VELOCITY_MEMORY),
    ):
        value = getattr(s, name)
        # A bool is no setting: True would pass as 1.
        real = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
        if not (real and np.isfinite(value) and low <= value <= high):
            raise InvalidInputError(f"{name} must be in [{low:g}, {high:g}]; got {excerpt(value)}")
    check_flag(s.cluster_velocity, "cluster_velocity")
    check_flag(s.predict, "predict")
    if s.predict and not s.cluster_velocity:
        raise InvalidInputError(
            "predict moves points with their cluster's velocity: it needs cluster_velocity"
        )
    # An integer: it sizes the kept-point buffers and the cluster ids' stride.
    check_number(s.max_points, "max_points", low=1, high=POINTS_PER_CLUSTER_ID - 1, integer=True)
    for name in ("workspace_min", "workspace_max"):
        as_array(getattr(s, name), name, (3,))  # an (x, y, z) corner, finite
    if not np.all(np.less(s.workspace_min, s.workspace_max)):
        raise InvalidInputError(
            f"workspace_min {list(s.workspace_min)} must be below workspace_max "
            f"{list(s.workspace_max)} on every axis"
        )
    if 0.5 * np.sqrt(3.0) * s.voxel_size > s.point_soi:
        raise InvalidInputError(
            f"point_soi {s.point_soi} must be at least half a voxel's diagonal "
            f"({0.5 * np.sqrt(3.0) * s.voxel_size:.4g} m for voxel_size {s.voxel_size})"
        )
