"""The bench's perception row: PointCloudObstacles' cost per camera frame, rendering excluded."""

from __future__ import annotations

import time
from typing import cast

import numpy as np

from oac_drake.core.obstacles import ObstacleSet

#: The camera image the row is measured on (the default CameraConfig's).
WIDTH, HEIGHT = 320, 240
#: Share of the image's pixels that see the arm (the filter's work).
ARM_SHARE = 0.2


def synthetic_cloud(system, q: np.ndarray, seed: int = 0) -> np.ndarray:
    """(3, WIDTH * HEIGHT) points as a camera over the arm would give, all in the workspace.

    A fifth of the pixels lie on the arm's capsules at ``q`` (so the arm
    filter has its own points to remove); the rest on a wavy wall behind it
    and a ball in front of it, all inside the default workspace box (the crop
    keeps every point: the worst case for the thinning).
    """
    rng = np.random.default_rng(seed)
    count = WIDTH * HEIGHT
    on_arm = int(ARM_SHARE * count)
    segments = system.capsule_segments(q)
    radii = system.capsule_radii
    which = rng.integers(0, len(segments), on_arm)
    t = rng.uniform(0.0, 1.0, (on_arm, 1))
    direction = rng.normal(size=(on_arm, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    arm = segments[which, 0] + t * (segments[which, 1] - segments[which, 0])
    arm += radii[which, None] * direction
    rest = count - on_arm
    u, v = rng.uniform(-0.9, 0.9, rest), rng.uniform(0.1, 1.5, rest)
    wall = np.column_stack([0.9 + 0.05 * np.sin(8 * u) * np.cos(6 * v), u, v])
    ball = rest // 10
    d = rng.normal(size=(ball, 3))
    wall[:ball] = [0.5, -0.4, 0.7] + 0.06 * d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.vstack([arm, wall]).T


def _bench_frame():
    """The bench's system, its simulator, the fixed cloud, the state and its q."""
    from pydrake.common.value import AbstractValue
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.perception import PointCloud
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from oac_drake.model.arm import add_arm, arm_kinematics
    from oac_drake.model.capsules import fit_fixed_capsules, fit_link_capsules
    from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance, "ee")
    inspector = scene_graph.model_inspector()
    system = PointCloudObstacles(
        arm, fit_link_capsules(arm, inspector), None, fit_fixed_capsules(arm, inspector)
    )
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    xyz = synthetic_cloud(system, q)
    cloud = PointCloud(xyz.shape[1])
    cloud.mutable_xyzs()[:] = xyz
    context = system.CreateDefaultContext()
    system.get_point_cloud_input_port().FixValue(context, AbstractValue.Make(cloud))
    state = np.concatenate([q, np.zeros(7)])
    system.get_state_input_port().FixValue(context, state)
    simulator = Simulator(system, context)
    simulator.Initialize()
    return system, simulator, cloud, state


def _advance(system, simulator, state: np.ndarray, i: int) -> int:
    """Runs frame i (the arm's state changed first); returns its time [ns]."""
    state[0] = 1e-4 * i
    system.get_state_input_port().FixValue(simulator.get_context(), state)
    # Events at t run at the start of the step from t: one frame per call.
    end = (i + 1.5) * system.period
    start = time.perf_counter_ns()
    simulator.AdvanceTo(end)
    return time.perf_counter_ns() - start


def perception_frame(frames: int) -> dict:
    """PointCloudObstacles' cost of one frame, through Drake's ports [µs].

    The shipped arm at the bench's pose, the default settings, a
    ``WIDTH`` x ``HEIGHT`` cloud on the input port; each frame is one
    periodic update (crop, thinning, arm filter, cap, clusters and the
    ObstacleSet), the arm's state changed every frame.

    Returns:
        median_us, p99_us, points_in, points_out, width, height.
    """
    system, simulator, cloud, state = _bench_frame()
    warm_up = 3
    times = [_advance(system, simulator, state, i) for i in range(frames + warm_up)][warm_up:]
    samples = np.asarray(times, float) / 1e3
    context = simulator.get_context()
    kept = cast(ObstacleSet, system.get_obstacles_output_port().Eval(context)).count
    return {
        "median_us": float(np.median(samples)),
        "p99_us": float(np.percentile(samples, 99)),
        "points_in": int(cloud.size()),
        "points_out": int(kept),
        "width": WIDTH,
        "height": HEIGHT,
    }


def perception_stages(frames: int) -> dict:
    """The frame of :func:`perception_frame` by stage, medians over ``frames`` [µs].

    Each frame times, on the same cloud and state, the crop and thinning
    alone (a :class:`~oac_drake.systems.voxel_thinning.VoxelThinning` of
    the default settings), the kept points (thinning, arm filter and cap,
    ``PointCloudObstacles.points``) and the whole frame; the filter and cap
    are the second less the first, the clusters, the ObstacleSet and Drake's
    plumbing the third less the second (differences of the medians).

    Returns:
        frame_us, thinning_us, arm_filter_and_cap_us, clusters_and_plumbing_us.
    """
    from oac_drake.systems.point_cloud_obstacles import PointCloudSettings
    from oac_drake.systems.voxel_thinning import VoxelThinning

    system, simulator, cloud, state = _bench_frame()
    s = PointCloudSettings()
    thinning = VoxelThinning(
        np.asarray(s.workspace_min, float), np.asarray(s.workspace_max, float), s.voxel_size
    )
    warm_up = 3
    thin, points, frame = [], [], []
    for i in range(frames + warm_up):
        start = time.perf_counter_ns()
        thinning.thin(cloud)
        middle = time.perf_counter_ns()
        system.points(cloud, state[:7])
        end = time.perf_counter_ns()
        whole = _advance(system, simulator, state, i)
        if i >= warm_up:
            thin.append(middle - start)
            points.append(end - middle)
            frame.append(whole)
    medians = [float(np.median(v)) / 1e3 for v in (thin, points, frame)]
    return {
        "frame_us": medians[2],
        "thinning_us": medians[0],
        "arm_filter_and_cap_us": medians[1] - medians[0],
        "clusters_and_plumbing_us": medians[2] - medians[1],
    }
