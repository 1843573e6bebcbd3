"""A simulated depth camera and the point-cloud obstacles it gives, added to a diagram."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import DepthImageToPointCloud
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.sensors import CameraInfo, PixelType, RgbdSensor

from oac_drake.model.arm import ArmKinematics
from oac_drake.model.capsules import fit_fixed_capsules, fit_link_capsules
from oac_drake.scenarios.obstacle_config import CameraConfig
from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles, PointCloudSettings

#: The render engine the cameras use, added to SceneGraph once.
RENDERER = "oac_vtk"


@dataclass
class AddedCamera:
    """What :func:`add_camera_obstacles` added: the camera, its cloud, the obstacles."""

    sensor: RgbdSensor
    to_point_cloud: DepthImageToPointCloud
    obstacles: PointCloudObstacles

    def get_obstacles_output_port(self) -> OutputPort:
        """The ObstacleSet of the camera's last frame."""
        return self.obstacles.get_obstacles_output_port()


def point_cloud_settings(camera: CameraConfig) -> PointCloudSettings:
    """The PointCloudObstacles settings of a scenario's camera."""
    return PointCloudSettings(
        rate=camera.rate,
        workspace_min=tuple(camera.workspace_min),
        workspace_max=tuple(camera.workspace_max),
        voxel_size=camera.voxel_size,
        point_soi=camera.point_soi,
        max_points=camera.max_points,
        self_margin=camera.self_margin,
        cluster_distance=camera.cluster_distance,
        cluster_velocity=camera.cluster_velocity,
        velocity_memory=camera.velocity_memory,
        predict=camera.predict,
    )


def depth_camera(camera: CameraConfig, renderer: str = RENDERER) -> DepthRenderCamera:
    """The Drake depth camera of ``camera``: its resolution, field of view and range."""
    near, far = camera.depth_range
    core = RenderCameraCore(
        renderer,
        CameraInfo(camera.width, camera.height, camera.fov_y),
        ClippingRange(0.5 * near, 1.01 * far),
        RigidTransform(),
    )
    return DepthRenderCamera(core, DepthRange(near, far))


def add_camera_obstacles(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    arm: ArmKinematics,
    camera: CameraConfig,
    state: OutputPort,
    name: str = "camera",
) -> AddedCamera:
    """Adds a depth camera, its point cloud and PointCloudObstacles fed by them.

    The camera renders every geometry with the perception role (the arm's
    visual geometry included: the filter removes it) with Drake's VTK engine,
    which renders headless. It is posed in the world at ``camera.position``
    looking at ``camera.target``; it renders only when PointCloudObstacles
    reads it, at ``camera.rate``.

    Args:
        builder: the diagram's builder; the plant holding ``arm`` is finalized.
        scene_graph: the SceneGraph of that plant; a VTK renderer named
            :data:`RENDERER` is added to it unless it has one.
        arm: the arm whose own points are removed (by its link capsules).
        camera: the camera and the cloud's processing.
        state: the arm's (measured) state port, [q; v] in instance order.
        name: prefix of the added systems' names.
    """
    if not scene_graph.HasRenderer(RENDERER):
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    depth = depth_camera(camera)
    pose = RigidTransform(RotationMatrix(camera.rotation), np.asarray(camera.position, float))  # type: ignore[arg-type]  # pydrake stub
    sensor = RgbdSensor(scene_graph.world_frame_id(), pose, depth)
    builder.AddNamedSystem(f"{name}_sensor", sensor)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    to_cloud = DepthImageToPointCloud(depth.core().intrinsics(), PixelType.kDepth32F)
    builder.AddNamedSystem(f"{name}_point_cloud", to_cloud)
    builder.Connect(sensor.depth_image_32F_output_port(), to_cloud.depth_image_input_port())
    builder.Connect(sensor.body_pose_in_world_output_port(), to_cloud.camera_pose_input_port())
    inspector = scene_graph.model_inspector()
    obstacles = PointCloudObstacles(
        arm,
        fit_link_capsules(arm, inspector),
        point_cloud_settings(camera),
        fit_fixed_capsules(arm, inspector),
    )
    builder.AddNamedSystem(f"{name}_obstacles", obstacles)
    builder.Connect(to_cloud.point_cloud_output_port(), obstacles.get_point_cloud_input_port())
    builder.Connect(state, obstacles.get_state_input_port())
    return AddedCamera(sensor, to_cloud, obstacles)
