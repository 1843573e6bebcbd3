"""Link volumes: capsules on the links of real arms, their critical points and exact rows."""

from __future__ import annotations

import importlib.metadata
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.core.critical_points import critical_points_unchecked, segment_critical_points
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.link_segments import (
    chain_segments,
    make_link_segments,
    nearest_per_link,
    world_segments,
)
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError, InvalidModelError
from oac_drake.model import add_arm, attach_link_volumes, default_arm_path, nominal_arm
from oac_drake.scenarios.scenario import arm_scenarios, load_scenario

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOT_DATA = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOT_DATA = False

needs_robot_data = pytest.mark.skipif(
    not HAVE_ROBOT_DATA,
    reason="example-robot-data is not installed (pip install 'oac-drake[robots]')",
)
REAL_ARMS = ("panda", "xarm7", "ur5", "z1")


@pytest.fixture(scope="module", params=REAL_ARMS)
def real_arm(request):
    if not HAVE_ROBOT_DATA:
        pytest.skip("example-robot-data is not installed")
    return nominal_arm(request.param, "ee", 0.001)


def _random_q(arm, rng):
    lower = np.maximum(arm.lower_position_limits(), -np.pi)
    upper = np.minimum(arm.upper_position_limits(), np.pi)
    return rng.uniform(lower, upper)


def _obstacles_beside(volumes, rng, count):
    """Spheres whose centres lie just off random segments, so that rows are active."""
    picks = rng.integers(0, volumes.links.size, count)
    where = rng.uniform(0.0, 1.0, count)[:, None]
    on = volumes.starts[picks] + where * (volumes.ends[picks] - volumes.starts[picks])
    offset = rng.normal(size=(count, 3))
    offset *= (volumes.radius[picks] + 0.05)[:, None] / np.linalg.norm(offset, axis=1)[:, None]
    return ObstacleSet(
        on + offset, soi_radii=np.full(count, 0.12), physical_radii=np.full(count, 0.02)
    )


def test_the_shipped_arm_keeps_its_chain():
    assert nominal_arm(None, "ee", 0.001).link_segments is None


def test_an_unknown_link_volume_mode_is_refused():
    arm = nominal_arm(None, "ee", 0.001)
    with pytest.raises(InvalidInputError, match="link_volumes must be one of"):
        attach_link_volumes(arm, "spheres", None, None, "ee", None)


def test_capsules_on_a_model_without_collision_geometry_are_refused():
    text = default_arm_path().read_text()
    stripped = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bare.urdf"
        path.write_text(stripped)
        plant = MultibodyPlant(0.001)
        _, arm = add_arm(plant, path)
        assert arm is not None and arm.link_segments is None  # "auto": its chain
        with pytest.raises(InvalidModelError, match="no collision geometry"):
            add_arm(MultibodyPlant(0.001), path, link_volumes="capsules")


@needs_robot_data
def test_real_arms_carry_capsules_on_their_links(real_arm):
    segments = real_arm.link_segments
    assert segments is not None and segments.count >= real_arm.num_joints - 2
    assert np.all(np.diff(segments.link) >= 0)
    assert np.all(segments.radius > 0.0)


@needs_robot_data
def test_world_segments_are_the_capsules_where_drake_puts_the_bodies(real_arm):
    plant, rng = real_arm.plant, np.random.default_rng(3)
    context = plant.CreateDefaultContext()
    segments = real_arm.link_segments
    for _ in range(3):
        q_chain = _random_q(real_arm, rng)
        q = np.zeros(real_arm.num_joints)
        q[real_arm.position_indices] = q_chain
        plant.SetPositions(context, real_arm.model_instance, q)
        volumes = world_segments(segments, real_arm.forward.poses(q_chain))
        for s, link in enumerate(segments.link):
            X_WB = plant.EvalBodyPoseInWorld(context, real_arm.bodies[link])
            np.testing.assert_allclose(
                volumes.starts[s], X_WB.multiply(segments.start_in_body[s]), atol=1e-12
            )
            np.testing.assert_allclose(
                volumes.ends[s], X_WB.multiply(segments.end_in_body[s]), atol=1e-12
            )


def _link_g(arm, q, obstacles, link, obstacle):
    """The g of one link and obstacle: the smallest over the link's capsules."""
    volumes = world_segments(arm.link_segments, arm.forward.poses(q))
    centre = obstacles.centers[obstacle : obstacle + 1]
    critical = segment_critical_points(volumes.starts, volumes.ends, centre)
    g = critical.distances[:, 0] - volumes.radius - obstacles.soi_radii[obstacle]
    return g[volumes.links == link].min()


@needs_robot_data
def test_every_capsule_row_matches_finite_differences(real_arm):
    rng = np.random.default_rng(11)
    n, step, checked = real_arm.num_joints, 1e-6, 0
    for _ in range(4):
        q = _random_q(real_arm, rng)
        theta_dot = rng.uniform(-1.0, 1.0, n)
        poses = real_arm.forward.poses(q)
        volumes = world_segments(real_arm.link_segments, poses)
        obstacles = _obstacles_beside(volumes, rng, 6)
        active = evaluate_constraints(
            poses[:, :3, 3],
            poses[:-1, :3, 2],
            theta_dot,
            obstacles,
            50,
            "closest",
            segments=volumes,
        ).active
        assert active.links.size > 0
        for row, (link, shape) in enumerate(zip(active.links, active.obstacle_ids)):
            obstacle = int(np.flatnonzero(obstacles.shape_ids == shape)[0])
            assert _link_g(real_arm, q, obstacles, link, obstacle) == pytest.approx(
                active.g[row], abs=1e-12
            )
            numeric = np.empty(n)
            for j in range(n):
                dq = np.zeros(n)
                dq[j] = step
                numeric[j] = (
                    _link_g(real_arm, q + dq, obstacles, link, obstacle)
                    - _link_g(real_arm, q - dq, obstacles, link, obstacle)
                ) / (2 * step)
            np.testing.assert_allclose(active.jacobian[row], numeric, atol=1e-6)
            assert not active.jacobian[row, link + 1 :].any()  # joints past the link
            assert active.error_rate[row] == pytest.approx(-numeric @ theta_dot, abs=1e-5)
            checked += 1
    assert checked >= 8


@needs_robot_data
def test_pruning_leaves_the_capsule_rows_unchanged(real_arm):
    rng = np.random.default_rng(5)
    q = _random_q(real_arm, rng)
    poses = real_arm.forward.poses(q)
    volumes = world_segments(real_arm.link_segments, poses)
    near = _obstacles_beside(volumes, rng, 4)
    far = rng.uniform(-3.0, 3.0, (80, 3)) + np.array([0.0, 0.0, 4.0])
    obstacles = ObstacleSet(
        np.vstack([near.centers, far]),
        soi_radii=np.full(84, 0.12),
        physical_radii=np.full(84, 0.02),
    )
    args = (poses[:, :3, 3], poses[:-1, :3, 2], np.zeros(real_arm.num_joints), obstacles, 8)
    exact = evaluate_constraints(*args, "closest", segments=volumes)
    pruned = evaluate_constraints(*args, "closest", prune_margin=0.1, segments=volumes)
    assert pruned.kept is not None and pruned.kept.size < obstacles.count
    np.testing.assert_array_equal(exact.active.links, pruned.active.links)
    np.testing.assert_array_equal(exact.active.jacobian, pruned.active.jacobian)
    kept = pruned.kept
    np.testing.assert_array_equal(exact.g[:, kept], pruned.g[:, kept])


def test_one_row_per_link_and_obstacle():
    g = np.array([[0.3, -0.1], [0.2, -0.2], [0.5, 0.1], [np.nan, 0.4]])
    links = np.array([0, 0, 1, 2])
    np.testing.assert_array_equal(
        nearest_per_link(g, links),
        [[np.inf, np.inf], [0.2, -0.2], [0.5, 0.1], [np.nan, 0.4]],
    )
    assert nearest_per_link(g, np.arange(4)) is g


def test_chain_segments_give_the_chain_critical_points():
    X = np.array([[0.0, 0, 0], [0, 0, 0.3], [0.2, 0, 0.5], [0.2, 0.1, 0.6]])
    X_o = np.array([[0.1, 0.2, 0.25], [0.3, -0.1, 0.6]])
    chain = chain_segments(X)
    mine = segment_critical_points(chain.starts, chain.ends, X_o)
    for got, expected in zip(mine, critical_points_unchecked(X, X_o)):
        np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(chain.radius, 0.0)
    np.testing.assert_array_equal(chain.links, [0, 1, 2])


@pytest.mark.parametrize(
    ("link", "start", "end", "radius", "message"),
    [
        ([0, 1], np.zeros((2, 3)), np.zeros((1, 3)), [0.1, 0.1], "need link"),
        ([0, 5], np.zeros((2, 3)), np.zeros((2, 3)), [0.1, 0.1], r"in \[0, 2\)"),
        ([0, 1], np.zeros((2, 3)), np.zeros((2, 3)), [0.1, -0.1], ">= 0"),
        ([0, 1], np.full((2, 3), np.nan), np.zeros((2, 3)), [0.1, 0.1], "finite"),
    ],
)
def test_bad_link_segments_are_refused(link, start, end, radius, message):
    with pytest.raises(InvalidInputError, match=message):
        make_link_segments(
            np.array(link), start, end, np.array(radius), np.tile(np.eye(4), (2, 1, 1))
        )


def test_link_segments_are_sorted_by_link_and_placed_in_the_link_frames():
    frame_from_body = np.tile(np.eye(4), (2, 1, 1))
    frame_from_body[1, :3, 3] = [0.0, 0.0, 1.0]
    segments = make_link_segments(
        np.array([1, 0]),
        np.array([[0.1, 0, 0], [0.2, 0, 0]]),
        np.array([[0.1, 0, 0.1], [0.2, 0, 0.1]]),
        np.array([0.05, 0.04]),
        frame_from_body,
    )
    np.testing.assert_array_equal(segments.link, [0, 1])
    np.testing.assert_array_equal(segments.radius, [0.04, 0.05])
    np.testing.assert_allclose(segments.start_in_frame, [[0.2, 0, 0], [0.1, 0, 1.0]])
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[1, :3, 3] = [1.0, 0.0, 0.0]
    volumes = world_segments(segments, poses)
    np.testing.assert_allclose(volumes.starts, [[0.2, 0, 0], [1.1, 0, 1.0]])
    np.testing.assert_allclose(volumes.ends, [[0.2, 0, 0.1], [1.1, 0, 1.1]])


@needs_robot_data
@pytest.mark.parametrize("name", [s for s in arm_scenarios() if not s.endswith("_free")])
def test_arm_obstacle_scenarios_start_with_every_link_volume_outside_the_soi(name):
    # A link volume inside its distance at the start leaves DiffIK's
    # CollisionConstraint no feasible step (it stalls with solver_failed),
    # and a controller nothing to avoid.
    scenario = load_scenario(name)
    arm = nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
    volumes = world_segments(
        arm.link_segments, arm.forward.poses(np.asarray(scenario.initial_positions, float))
    )
    for obstacle in scenario.obstacles:
        centre = np.asarray(obstacle.center, float)[None, :]
        critical = segment_critical_points(volumes.starts, volumes.ends, centre)
        g = critical.distances[:, 0] - volumes.radius - obstacle.soi_radius
        assert g.min() > 0.0, f"{name}: link {volumes.links[g.argmin()]} {g.min():.3f} m"
