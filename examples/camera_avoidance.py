"""Your own diagram: an arm that avoids a ball it sees only through a depth camera.

python examples/camera_avoidance.py             # 4 s
python examples/camera_avoidance.py --short     # 2.4 s (the ball has passed the forearm)
python examples/camera_avoidance.py --meshcat   # and watch it in Meshcat

The world (a plant with the arm, a ball moving through SceneGraph) is yours;
from oac-drake come a depth camera's obstacles (PointCloudObstacles), the
constraint module and the adaptive controller. The ball reaches the
controller only as the camera's points: nothing but the camera knows where
it is.
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.perception import DepthImageToPointCloud
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from pydrake.systems.sensors import CameraInfo, PixelType, RgbdSensor

from oac_drake.model import add_arm, arm_kinematics
from oac_drake.model.capsules import fit_fixed_capsules, fit_link_capsules
from oac_drake.scenarios.scenario import ObstacleConfig
from oac_drake.systems import (
    AdaptiveController,
    MinimumJerkTrajectorySource,
    ObstacleConstraintSystem,
)
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles, PointCloudSettings

Q0 = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
#: The ball: 5 cm, coming at the forearm at 0.3 m/s.
BALL = ObstacleConfig(
    center=[0.42, 0.55, 0.68], velocity=[0.0, -0.3, 0.0], radius=0.05, soi_radius=0.19
)


def look_at(position, target) -> RigidTransform:
    """A camera pose at ``position`` looking at ``target`` (image up toward +z)."""
    z = np.subtract(target, position) / np.linalg.norm(np.subtract(target, position))
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    R = RotationMatrix(np.column_stack([x, np.cross(z, x), z]))
    return RigidTransform(R, np.asarray(position, float))


def build(meshcat=None):
    """The diagram, its plant, the arm, the camera's obstacle system and the state log."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance)

    # The world: a ball moving through SceneGraph, with the perception role,
    # so the camera sees it (as it sees the arm's visual geometry).
    ball = builder.AddSystem(ObstacleSource([BALL]))
    drawn = builder.AddSystem(
        ObstacleGeometry(scene_graph, obstacles=[BALL], sphere_offsets=ball.sphere_offsets)
    )
    builder.Connect(ball.get_obstacles_output_port(), drawn.get_obstacles_input_port())
    builder.Connect(
        drawn.get_geometry_pose_output_port(), scene_graph.get_source_pose_port(drawn.source_id)
    )

    # A 320 x 240 depth camera on the arm's side, rendered headless by VTK.
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore(
        "vtk", CameraInfo(320, 240, 0.9), ClippingRange(0.1, 5.0), RigidTransform()
    )
    depth = DepthRenderCamera(core, DepthRange(0.2, 4.0))
    pose = look_at([0.5, -1.4, 1.3], [0.4, 0.2, 0.6])
    camera = builder.AddSystem(RgbdSensor(scene_graph.world_frame_id(), pose, depth))
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    to_cloud = builder.AddSystem(DepthImageToPointCloud(core.intrinsics(), PixelType.kDepth32F))
    builder.Connect(camera.depth_image_32F_output_port(), to_cloud.depth_image_input_port())
    builder.Connect(camera.body_pose_in_world_output_port(), to_cloud.camera_pose_input_port())

    # The camera's points, 30 times a second, without the arm's own; each
    # cluster of points moves with its centroid's velocity between frames.
    inspector = scene_graph.model_inspector()
    seen = builder.AddSystem(
        PointCloudObstacles(
            arm,
            fit_link_capsules(arm, inspector),
            PointCloudSettings(
                rate=30.0,
                workspace_min=(-0.4, -0.7, 0.05),
                workspace_max=(1.0, 0.9, 1.3),
                point_soi=0.14,
                cluster_velocity=True,
                predict=True,
            ),
            fit_fixed_capsules(arm, inspector),
        )
    )
    builder.Connect(to_cloud.point_cloud_output_port(), seen.get_point_cloud_input_port())
    state = plant.get_state_output_port(instance)
    builder.Connect(state, seen.get_state_input_port())

    # The constraint module and the adaptive controller.
    controller = builder.AddSystem(AdaptiveController(arm))
    constraints = builder.AddSystem(
        ObstacleConstraintSystem(
            arm, max_rows=controller.redundancy, influence_distance=controller.activation_zone
        )
    )
    builder.Connect(seen.get_obstacles_output_port(), constraints.get_obstacles_input_port())
    builder.Connect(state, constraints.get_state_input_port())
    builder.Connect(state, controller.get_state_input_port())
    builder.Connect(
        constraints.get_active_constraints_output_port(),
        controller.get_active_constraints_input_port(),
    )
    builder.Connect(
        constraints.get_chain_kinematics_output_port(),
        controller.get_chain_kinematics_input_port(),
    )
    builder.Connect(
        controller.get_actuation_output_port(), plant.get_actuation_input_port(instance)
    )
    start = arm.chain_points_at(Q0)[0][-1]
    reference = builder.AddSystem(
        MinimumJerkTrajectorySource([start, [0.62, 0.05, 0.42]], [3.0], start_time=0.5)
    )
    builder.Connect(
        reference.get_ee_reference_output_port(), controller.get_ee_reference_input_port()
    )
    log = LogVectorOutput(state, builder, 0.01)

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    return diagram, plant, instance, seen, ball, log


def main(argv: list[str] | None = None) -> dict:
    """Simulates the arm and the ball; prints and returns the least clearance between them.

    Args:
        argv: the command-line arguments; None reads ``sys.argv``.

    Returns:
        ``min_clearance_m`` (ball surface to the arm's capsules, from the
        logged states and the ball's true path) and ``duration_s``.
    """
    parser = argparse.ArgumentParser(description="An arm avoids a ball it sees through a camera.")
    parser.add_argument("--short", action="store_true", help="simulate 2.4 s only")
    parser.add_argument("--meshcat", action="store_true", help="draw the run in Meshcat")
    args = parser.parse_args(argv)
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
    diagram, plant, instance, seen, ball, log = build(meshcat)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), instance, Q0)
    duration = 2.4 if args.short else 4.0
    simulator.AdvanceTo(duration)

    # Ground truth, for the report only: the ball's centre against the arm.
    states = log.FindLog(context)
    clearance = min(
        float(seen.arm_clearance(ball.obstacles_at(t).centers, q[:7]).min()) - BALL.radius
        for t, q in zip(states.sample_times(), states.data().T)
    )
    print(
        f"Least clearance between the ball and the arm over {duration} s: {clearance * 1e3:.1f} mm"
    )
    return {"min_clearance_m": clearance, "duration_s": duration}


if __name__ == "__main__":
    main()
