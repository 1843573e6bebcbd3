"""PointCloudObstacles: crop, thinning, the arm's own points, the cap, frames and clusters."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.perception import PointCloud
from pydrake.systems.framework import DiagramBuilder

from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import add_arm
from oac_drake.model.capsules import fit_fixed_capsules, fit_link_capsules
from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles, PointCloudSettings

Q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])


@pytest.fixture(scope="module")
def arm_in_scene():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    from oac_drake.model.arm import arm_kinematics

    arm = arm_kinematics(plant, instance, "ee")
    inspector = scene_graph.model_inspector()
    return arm, fit_link_capsules(arm, inspector), fit_fixed_capsules(arm, inspector)


def _system(arm_in_scene, **settings):
    arm, capsules, fixed = arm_in_scene
    return PointCloudObstacles(arm, capsules, PointCloudSettings(**settings), fixed)


def _cloud(points) -> PointCloud:
    points = np.asarray(points, float).reshape(-1, 3)
    cloud = PointCloud(points.shape[0])
    cloud.mutable_xyzs()[:] = points.T
    return cloud


def _context(system, points, q=Q):
    context = system.CreateDefaultContext()
    system.get_point_cloud_input_port().FixValue(context, AbstractValue.Make(_cloud(points)))
    system.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
    return context


def _frame(system, context):
    """Runs one frame's update on ``context``, as the periodic event does; returns the output."""
    system._update(context, context.get_mutable_state())
    return system.get_obstacles_output_port().Eval(context)


def _surface_points(arm_in_scene, q=Q, per_capsule=400, seed=0):
    """Points on every capsule's surface (the arm as a camera sees it), in the world."""
    arm, capsules, fixed = arm_in_scene
    system = _system(arm_in_scene)
    rng = np.random.default_rng(seed)
    points = []
    for (p0, p1), radius in zip(system.capsule_segments(q), system._radii):
        t = rng.uniform(0, 1, per_capsule)[:, None]
        direction = rng.normal(size=(per_capsule, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        points.append(p0 + t * (p1 - p0) + radius * direction)
    return np.vstack(points)


def test_the_arm_clearance_matches_brute_force(arm_in_scene):
    arm, capsules, fixed = arm_in_scene
    system = _system(arm_in_scene)
    rng = np.random.default_rng(1)
    points = rng.uniform([-0.6, -0.6, 0.0], [0.8, 0.6, 1.3], (50, 3))
    # Brute force: the plant's body poses, each capsule sampled densely.
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, arm.model_instance, Q)
    brute = np.full(len(points), np.inf)
    s = np.linspace(0, 1, 2001)[:, None]
    for capsule in capsules:
        X = arm.plant.EvalBodyPoseInWorld(context, arm.plant.get_body(capsule.body_index))
        a, b = X.multiply(capsule.p0), X.multiply(capsule.p1)
        axis = a + s * (b - a)
        d = np.linalg.norm(points[:, None] - axis[None], axis=2).min(axis=1) - capsule.radius
        brute = np.minimum(brute, d)
    for p0, p1, radius in fixed:
        axis = p0 + s * (p1 - p0)
        d = np.linalg.norm(points[:, None] - axis[None], axis=2).min(axis=1) - radius
        brute = np.minimum(brute, d)
    np.testing.assert_allclose(system.arm_clearance(points, Q), brute, atol=2e-4)


def test_the_arms_own_points_are_removed_and_others_kept(arm_in_scene):
    system = _system(arm_in_scene, voxel_size=0.01, point_soi=0.12)
    own = _surface_points(arm_in_scene)
    ball = np.array([0.6, -0.4, 0.7]) + 0.05 * np.random.default_rng(2).normal(size=(300, 3))
    obstacles = _frame(system, _context(system, np.vstack([own, ball])))
    assert obstacles.count > 0
    clearance = system.arm_clearance(obstacles.centers, Q)
    assert clearance.min() > 0.03
    assert np.linalg.norm(obstacles.centers - [0.6, -0.4, 0.7], axis=1).max() < 0.4
    only_arm = _frame(system, _context(system, own))
    assert only_arm.count == 0


def test_crop_and_voxels(arm_in_scene):
    system = _system(
        arm_in_scene,
        voxel_size=0.05,
        workspace_min=(0.4, -1.0, 0.0),
        workspace_max=(1.0, 1.0, 1.5),
        max_points=4000,
    )
    grid = np.stack(np.meshgrid(*[np.arange(0.0, 1.0, 0.005)] * 2), -1).reshape(-1, 2)
    wall = np.column_stack([np.full(len(grid), 0.7), grid[:, 0] - 0.5, grid[:, 1] + 0.2])
    behind = wall - [1.4, 0.0, 0.0]  # outside the workspace box
    nan = np.full((10, 3), np.nan)
    obstacles = _frame(system, _context(system, np.vstack([wall, behind, nan])))
    # A 1 m x 1 m wall in 5 cm voxels: about 20 x 20 points, all in the box.
    assert 350 <= obstacles.count <= 480
    assert (obstacles.centers[:, 0] > 0.6).all()
    np.testing.assert_allclose(obstacles.soi_radii, 0.12)
    np.testing.assert_allclose(obstacles.physical_radii, 0.5 * np.sqrt(3) * 0.05)


def test_the_cap_keeps_the_points_nearest_the_arm(arm_in_scene):
    system = _system(arm_in_scene, max_points=20, voxel_size=0.01, point_soi=0.12)
    line = np.column_stack([np.linspace(0.2, 0.9, 200), np.full(200, -0.35), np.full(200, 0.6)])
    everything = system.points(_cloud(line), Q)
    capped = _frame(system, _context(system, line))
    assert capped.count == 20
    full = _system(arm_in_scene, max_points=4000, voxel_size=0.01, point_soi=0.12)
    xyz, clearance = full.points(_cloud(line), Q)
    assert xyz.shape[0] > 20
    kept = np.sort(system.arm_clearance(capped.centers, Q))
    np.testing.assert_allclose(kept, clearance[:20], atol=1e-12)
    assert everything[0].shape[0] == 20


def test_frames_at_the_rate_held_between(arm_in_scene):
    from pydrake.systems.analysis import Simulator

    system = _system(arm_in_scene, rate=10.0)
    context = _context(system, [[0.7, -0.4, 0.7]])
    simulator = Simulator(system, context)
    simulator.Initialize()
    first = system.get_obstacles_output_port().Eval(context)
    np.testing.assert_allclose(first.centers, [[0.7, -0.4, 0.7]], atol=1e-6)
    simulator.AdvanceTo(0.01)  # past the frame at t = 0
    system.get_point_cloud_input_port().FixValue(
        context, AbstractValue.Make(_cloud([[0.7, -0.4, 0.8]]))
    )
    simulator.AdvanceTo(0.05)  # between frames: still the first frame's point
    np.testing.assert_allclose(
        system.get_obstacles_output_port().Eval(context).centers, [[0.7, -0.4, 0.7]], atol=1e-6
    )
    simulator.AdvanceTo(0.101)  # the frame at t = 0.1 (events run at the start of a step)
    np.testing.assert_allclose(
        system.get_obstacles_output_port().Eval(context).centers, [[0.7, -0.4, 0.8]], atol=1e-6
    )


def _ball(center, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(2000, 3))
    return np.asarray(center) + 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True)


def test_clusters_keep_their_id_and_get_their_velocity(arm_in_scene):
    # No memory: the velocity is the centroids' difference over the period.
    system = _system(
        arm_in_scene,
        rate=30.0,
        cluster_velocity=True,
        velocity_memory=0.0,
        voxel_size=0.01,
        max_points=2000,
    )
    ball_a, ball_b = np.array([0.7, -0.4, 0.7]), np.array([-0.3, 0.6, 0.9])
    velocity = np.array([0.0, 0.3, 0.0])
    context = _context(system, np.vstack([_ball(ball_a), _ball(ball_b)]))
    first = _frame(system, context)
    assert np.unique(first.shape_ids).size == 2
    np.testing.assert_allclose(first.velocities, 0.0)
    moved = [ball_a + velocity / 30.0, ball_b]
    system.get_point_cloud_input_port().FixValue(
        context, AbstractValue.Make(_cloud(np.vstack([_ball(c) for c in moved])))
    )
    second = _frame(system, context)
    assert set(second.shape_ids.tolist()) == set(first.shape_ids.tolist())
    near_a = np.linalg.norm(second.centers - ball_a, axis=1) < 0.2
    a_id = np.unique(second.shape_ids[near_a])
    assert a_id.size == 1
    assert (
        a_id[0]
        == np.unique(first.shape_ids[np.linalg.norm(first.centers - ball_a, axis=1) < 0.2])[0]
    )
    # The same sampled surface, translated: the centroid moves with it.
    np.testing.assert_allclose(
        second.velocities[near_a], np.tile(velocity, (near_a.sum(), 1)), atol=0.02
    )
    np.testing.assert_allclose(second.velocities[~near_a], 0.0, atol=1e-9)
    # A cluster appearing far from any old one gets a new id.
    system.get_point_cloud_input_port().FixValue(
        context, AbstractValue.Make(_cloud(_ball([0.0, -0.7, 0.4])))
    )
    third = _frame(system, context)
    assert not set(third.shape_ids.tolist()) & set(second.shape_ids.tolist())


def test_without_cluster_velocity_points_are_at_rest(arm_in_scene):
    system = _system(arm_in_scene, voxel_size=0.01)
    context = _context(system, _ball([0.7, -0.4, 0.7]))
    _frame(system, context)
    system.get_point_cloud_input_port().FixValue(
        context, AbstractValue.Make(_cloud(_ball([0.7, -0.39, 0.7])))
    )
    assert _frame(system, context).static


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"rate": 0.0}, "rate"),
        ({"voxel_size": -0.01}, "voxel_size"),
        ({"max_points": 0}, "max_points"),
        ({"workspace_min": (0, 0, 2), "workspace_max": (1, 1, 1)}, "workspace_min"),
        ({"voxel_size": 0.5, "point_soi": 0.2}, "half a voxel"),
        ({"point_soi": 0.1, "self_margin": 0.03}, "thickest link capsule"),
        ({"velocity_memory": -0.1}, r"velocity_memory must be in \[0, 0.95\]"),
        ({"velocity_memory": 0.96}, r"velocity_memory must be in \[0, 0.95\]"),
        ({"velocity_memory": float("nan")}, "velocity_memory"),
    ],
)
def test_settings_out_of_range_are_refused(arm_in_scene, settings, match):
    with pytest.raises(InvalidInputError, match=match):
        _system(arm_in_scene, **settings)


def test_clusters_are_the_connected_components_of_the_distance_graph():
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial.distance import cdist

    from oac_drake.core.compiled.cloud_kernels import cluster_labels

    rng = np.random.default_rng(3)
    points = rng.uniform(0, 0.6, (250, 3))
    labels = cluster_labels(points, 0.05)
    count, expected = connected_components(cdist(points, points) < 0.05, directed=False)
    assert labels.max() + 1 == count > 5
    # The same partition: each of our clusters is one of scipy's, and back.
    pairs = set(zip(labels.tolist(), expected.tolist()))
    assert len(pairs) == count
    # Labels count up in the order of the clusters' first points.
    first = [int(np.flatnonzero(labels == c)[0]) for c in range(count)]
    assert first == sorted(first)


def test_predicted_points_move_with_their_cluster_between_frames(arm_in_scene):
    from pydrake.systems.analysis import Simulator

    system = _system(
        arm_in_scene,
        rate=10.0,
        cluster_velocity=True,
        velocity_memory=0.0,
        predict=True,
        voxel_size=0.01,
    )
    ball, velocity = np.array([0.7, -0.4, 0.7]), np.array([0.0, 0.3, 0.0])
    context = _context(system, _ball(ball))
    simulator = Simulator(system, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)
    system.get_point_cloud_input_port().FixValue(
        context, AbstractValue.Make(_cloud(_ball(ball + 0.1 * velocity)))
    )
    simulator.AdvanceTo(0.101)  # the frame at 0.1 s sees the ball moved
    frame = system.get_obstacles_output_port().Eval(context)
    simulator.AdvanceTo(0.151)  # half a frame later
    later = system.get_obstacles_output_port().Eval(context)
    np.testing.assert_allclose(frame.velocities, np.tile(velocity, (frame.count, 1)), atol=0.02)
    np.testing.assert_allclose(later.centers, frame.centers + 0.05 * frame.velocities, atol=1e-9)
    np.testing.assert_array_equal(later.ids, frame.ids)


def test_prediction_needs_cluster_velocity(arm_in_scene):
    with pytest.raises(InvalidInputError, match="cluster_velocity"):
        _system(arm_in_scene, predict=True)


def _tracked(system, context, clouds):
    """Runs a frame per cloud; returns each frame's (ids, tracks) of its clusters."""
    frames = []
    for points in clouds:
        system.get_point_cloud_input_port().FixValue(context, AbstractValue.Make(_cloud(points)))
        _frame(system, context)
        frame = context.get_abstract_state(system._frame_index).get_value()
        frames.append((frame.cluster_ids.copy(), frame.tracks.copy()))
    return frames


def _velocity_system(arm_in_scene, **settings):
    return _system(
        arm_in_scene, cluster_velocity=True, voxel_size=0.01, max_points=2000, **settings
    )


def test_the_tracked_velocity_filters_the_centroids_noise(arm_in_scene):
    # A ball at a constant 0.3 m/s whose seen centroid jitters by 2 mm a frame
    # (the visible voxels change): each centroid difference is off by ~0.1 m/s.
    rng = np.random.default_rng(7)
    start, velocity, frames = np.array([0.7, -0.4, 0.7]), np.array([0.0, 0.3, 0.0]), 60
    clouds = [
        _ball(start + velocity * n / 30.0 + rng.normal(0.0, 0.002, 3), seed=n)
        for n in range(frames)
    ]
    errors = {}
    for memory in (0.0, 0.5):
        system = _velocity_system(arm_in_scene, velocity_memory=memory)
        tracked = _tracked(system, _context(system, clouds[0]), clouds)
        assert all(ids.tolist() == [tracked[0][0][0]] for ids, _ in tracked)  # one track
        late = np.array([tracks[0, 3:] for _, tracks in tracked[15:]])  # past the start-up
        errors[memory] = np.sqrt(((late - velocity) ** 2).sum(axis=1).mean())
    assert errors[0.0] > 0.1
    # White noise: the filter's velocity has ((1 - m) / (1 + m))^1.5 = 0.19 of
    # the difference's error.
    assert errors[0.5] < 0.35 * errors[0.0]


def test_the_tracked_velocity_follows_a_step_of_speed(arm_in_scene):
    system = _velocity_system(arm_in_scene)  # the default memory, 0.5
    slow, fast = np.array([0.0, 0.3, 0.0]), np.array([0.0, -0.3, 0.2])
    positions = [np.array([0.7, -0.4, 0.7])]
    for n in range(1, 50):
        positions.append(positions[-1] + (slow if n < 25 else fast) / 30.0)
    clouds = [_ball(p) for p in positions]
    velocities = np.array(
        [tracks[0, 3:] for _, tracks in _tracked(system, _context(system, clouds[0]), clouds)]
    )
    step = np.linalg.norm(fast - slow)
    assert np.linalg.norm(velocities[24] - slow) < 0.02  # settled before the step
    # Smoothed: the first frame after the step moves a quarter of the way
    # (beta = 0.25); then within 10 % of the step (plus the voxels' 2 cm/s)
    # from 6 frames on, with no overshoot.
    assert np.linalg.norm(velocities[25] - slow) < 0.4 * step
    gaps = np.linalg.norm(velocities[30:] - fast, axis=1)
    assert gaps.max() < 0.1 * step + 0.02


def test_a_cluster_that_vanishes_loses_its_id_and_its_track(arm_in_scene):
    system = _velocity_system(arm_in_scene)
    a, b, velocity = np.array([0.7, -0.4, 0.7]), np.array([-0.3, 0.6, 0.9]), np.array([0, 0.3, 0])
    moving = [np.vstack([_ball(a + velocity * n / 30.0), _ball(b)]) for n in range(12)]
    gone = [_ball(b)]  # a frame without the first ball
    back = [np.vstack([_ball(a + velocity * n / 30.0), _ball(b)]) for n in (13, 14)]
    empty = [np.zeros((0, 3))]  # a frame without any point
    again = [_ball(b)]
    clouds = moving + gone + back + empty + again
    tracked = _tracked(system, _context(system, clouds[0]), clouds)

    def track_of(frame, center):
        ids, tracks = frame
        (row,) = np.flatnonzero(np.linalg.norm(tracks[:, :3] - center, axis=1) < 0.1)
        return ids[row], tracks[row, 3:]

    a_id, a_velocity = track_of(tracked[11], a + velocity * 11 / 30.0)
    b_id, _ = track_of(tracked[11], b)
    assert np.linalg.norm(a_velocity - velocity) < 0.03
    # Gone for a frame: the state holds only the ball still seen.
    ids, tracks = tracked[12]
    assert ids.tolist() == [b_id] and tracks.shape == (1, 6)
    # Back: a new id, starting at rest, not the old track's velocity.
    new_id, new_velocity = track_of(tracked[13], a + velocity * 13 / 30.0)
    assert new_id not in (a_id, b_id)
    np.testing.assert_array_equal(new_velocity, 0.0)
    assert track_of(tracked[13], b)[0] == b_id
    # A frame without points ends every track.
    assert tracked[15][0].size == 0 and tracked[15][1].shape == (0, 6)
    assert track_of(tracked[16], b)[0] not in (a_id, b_id, new_id)


def test_voxels_wider_than_the_arm_margin_are_warned_about(arm_in_scene, caplog):
    """A voxel mixing the arm's points and an obstacle's can average to a phantom obstacle."""
    import logging

    with caplog.at_level(logging.WARNING, logger="oac_drake.systems.point_cloud_obstacles"):
        _system(arm_in_scene, voxel_size=0.02)
    assert not caplog.records
    with caplog.at_level(logging.WARNING, logger="oac_drake.systems.point_cloud_obstacles"):
        _system(arm_in_scene, voxel_size=0.05, point_soi=0.12)
    assert len(caplog.records) == 1 and "phantom obstacle" in caplog.records[0].getMessage()


def test_a_camera_that_sees_nothing_is_said_once(arm_in_scene, caplog):
    """No point in the crop: no obstacle, and one warning however many frames."""
    import logging

    system = _system(arm_in_scene)
    blind = _context(system, np.full((4, 3), np.inf))  # a depth image of the sky
    with caplog.at_level(logging.WARNING, logger="oac_drake.systems.point_cloud_obstacles"):
        for _ in range(3):
            assert _frame(system, blind).count == 0
    assert [r.getMessage() for r in caplog.records if "no point within the crop" in r.getMessage()]
    assert len(caplog.records) == 1
    seeing = _system(arm_in_scene)
    with caplog.at_level(logging.WARNING, logger="oac_drake.systems.point_cloud_obstacles"):
        caplog.clear()
        assert _frame(seeing, _context(seeing, [[0.7, -0.4, 0.7]])).count == 1
        _frame(seeing, _context(seeing, np.full((4, 3), np.inf)))  # seen before: not blind
    assert not caplog.records
