"""J_c and dE_c/dt (eqs. 21-24) against finite differences through the plant."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from oac_drake.core.constraint_rows import constraint_rows
from oac_drake.core.critical_points import critical_points
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.jacobians import cross, point_jacobians
from oac_drake.core.obstacles import ObstacleSet

FD_STEP = 1e-6
TOLERANCE = 1e-6
CLIP_MARGIN = 1e-3  # critical points this far from a clip switch stay on their side


def _configurations(arm, count, seed):
    rng = np.random.default_rng(seed)
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    return [0.8 * (lower + (upper - lower) * rng.random(arm.num_joints)) for _ in range(count)]


def _chain(plant, arm, context, q):
    plant.SetPositions(context, arm.model_instance, q)
    return arm.chain_points(context)


def _g(plant, arm, context, q, center, radius, link):
    """The g = d_c - r_o of one link/obstacle pair, computed through the plant."""
    X, _ = _chain(plant, arm, context, q)
    return critical_points(X, center[None, :]).distances[link, 0] - radius


def _perpendicular(direction, rng):
    v = rng.normal(size=3)
    v -= (v @ direction) * direction
    return v / np.linalg.norm(v)


def _obstacle_near(X, link, kind, rng):
    """An obstacle centre near ``link``: beside it, or beyond one of its ends."""
    a, b = X[link], X[link + 1]
    e = (b - a) / np.linalg.norm(b - a)
    side = _perpendicular(e, rng) * rng.uniform(0.03, 0.15)
    if kind == "beside":
        return a + rng.uniform(0.2, 0.8) * (b - a) + side
    if kind == "beyond_end":
        return b + rng.uniform(0.02, 0.1) * e + side
    return a - rng.uniform(0.02, 0.1) * e + side


def _away_from_clip_switch(X, link, center):
    a, b = X[link], X[link + 1]
    length = np.linalg.norm(b - a)
    projection = (center - a) @ (b - a) / length
    return abs(projection) > CLIP_MARGIN and abs(projection - length) > CLIP_MARGIN


def _fd_gradient(plant, arm, context, q, center, radius, link):
    gradient = np.empty(arm.num_joints)
    for j in range(arm.num_joints):
        step = np.zeros(arm.num_joints)
        step[j] = FD_STEP
        plus = _g(plant, arm, context, q + step, center, radius, link)
        minus = _g(plant, arm, context, q - step, center, radius, link)
        gradient[j] = (plus - minus) / (2 * FD_STEP)
    return gradient


def _pair_rows(X, axes, center, velocity, radius, link, theta_dot):
    critical = critical_points(X, center[None, :])
    point = critical.points[link, 0][None, :]
    jacobians = point_jacobians(point, np.array([link]), X[:-1], axes)
    return critical, constraint_rows(
        point,
        critical.distances[link, 0][None],
        jacobians,
        center[None, :],
        velocity[None, :],
        np.array([radius]),
        theta_dot,
        critical.directions[link][None, :],
    )


@pytest.mark.parametrize("kind", ["beside", "beyond_end", "before_start"])
def test_jacobian_rows_match_finite_differences_through_plant(shipped_arm, arm_context, kind):
    plant, _, arm = shipped_arm
    rng = np.random.default_rng({"beside": 11, "beyond_end": 12, "before_start": 13}[kind])
    checked = 0
    for q in _configurations(arm, 6, seed=len(kind)):
        X, axes = _chain(plant, arm, arm_context, q)
        for link in range(arm.num_joints):
            center = _obstacle_near(X, link, kind, rng)
            if not _away_from_clip_switch(X, link, center):
                continue
            radius = 0.2
            critical, rows = _pair_rows(
                X, axes, center, np.zeros(3), radius, link, np.zeros(arm.num_joints)
            )
            alpha, length = critical.alpha[link, 0], critical.lengths[link]
            if kind == "beside":
                assert 0.0 < alpha < length
            elif kind == "beyond_end":
                assert alpha == length
            else:
                assert alpha == 0.0
            expected = _fd_gradient(plant, arm, arm_context, q, center, radius, link)
            np.testing.assert_allclose(rows.jacobian[0], expected, rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(
                rows.g[0], _g(plant, arm, arm_context, q, center, radius, link), atol=1e-14
            )
            # joints after the link do not move its critical point
            np.testing.assert_array_equal(rows.jacobian[0, link + 1 :], 0.0)
            checked += 1
    assert checked >= 30


def test_every_active_row_of_evaluate_constraints_matches_finite_differences(
    shipped_arm, arm_context
):
    plant, _, arm = shipped_arm
    rng = np.random.default_rng(2024)
    rows_checked = 0
    for q in _configurations(arm, 5, seed=7):
        X, axes = _chain(plant, arm, arm_context, q)
        links = rng.choice(arm.num_joints, size=3, replace=False)
        centers = np.array([_obstacle_near(X, int(i), "beside", rng) for i in links])
        obstacles = ObstacleSet(centers, soi_radii=0.25, ids=np.array([40, 41, 42]))
        theta_dot = rng.uniform(-1, 1, arm.num_joints)
        evaluation = evaluate_constraints(X, axes, theta_dot, obstacles, 50, "closest")
        active = evaluation.active
        assert active.jacobian.shape == (len(active.g), arm.num_joints)
        for row in range(len(active.g)):
            link = int(active.links[row])
            j = int(np.flatnonzero(obstacles.ids == active.obstacle_ids[row])[0])
            if not _away_from_clip_switch(X, link, centers[j]):
                continue
            expected = _fd_gradient(plant, arm, arm_context, q, centers[j], 0.25, link)
            np.testing.assert_allclose(active.jacobian[row], expected, rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(
                active.g[row],
                _g(plant, arm, arm_context, q, centers[j], 0.25, link),
                atol=1e-14,
            )
            np.testing.assert_allclose(active.error[row], -active.g[row], atol=0)
            rows_checked += 1
    assert rows_checked >= 10


@pytest.mark.parametrize("kind", ["beside", "beyond_end", "before_start"])
def test_error_rate_matches_time_derivative_with_moving_obstacle(shipped_arm, arm_context, kind):
    plant, _, arm = shipped_arm
    rng = np.random.default_rng({"beside": 21, "beyond_end": 22, "before_start": 23}[kind])
    checked = 0
    for q0 in _configurations(arm, 6, seed=31):
        X, axes = _chain(plant, arm, arm_context, q0)
        v = rng.uniform(-1.0, 1.0, arm.num_joints)
        for link in range(arm.num_joints):
            center0 = _obstacle_near(X, link, kind, rng)
            if not _away_from_clip_switch(X, link, center0):
                continue
            w = rng.uniform(-0.5, 0.5, 3)
            radius = 0.3
            _, rows = _pair_rows(X, axes, center0, w, radius, link, v)

            def minus_g(t, q0=q0, v=v, center0=center0, w=w, link=link, radius=radius):
                return -_g(plant, arm, arm_context, q0 + v * t, center0 + w * t, radius, link)

            expected = (minus_g(FD_STEP) - minus_g(-FD_STEP)) / (2 * FD_STEP)
            np.testing.assert_allclose(rows.error_rate[0], expected, rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(rows.g_dot[0], -expected, rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(rows.error[0], radius - (rows.g[0] + radius))
            checked += 1
    assert checked >= 30


def test_obstacle_velocity_enters_error_rate_along_normal(shipped_arm, arm_context):
    plant, _, arm = shipped_arm
    q = _configurations(arm, 1, seed=5)[0]
    X, axes = _chain(plant, arm, arm_context, q)
    rng = np.random.default_rng(3)
    center = _obstacle_near(X, 3, "beside", rng)
    theta_dot = np.zeros(arm.num_joints)
    _, still = _pair_rows(X, axes, center, np.zeros(3), 0.2, 3, theta_dot)
    w = np.array([0.3, -0.2, 0.5])
    _, moving = _pair_rows(X, axes, center, w, 0.2, 3, theta_dot)
    assert still.error_rate[0] == 0.0
    # the obstacle approaching the critical point makes the error grow
    np.testing.assert_allclose(moving.error_rate[0], moving.normals[0] @ w, atol=1e-15)
    assert moving.error_rate[0] != 0.0


def _drake_columns(plant, arm):
    return np.array([joint.velocity_start() for joint in arm.joints])


def test_tip_jacobian_matches_drake(shipped_arm, arm_context):
    plant, _, arm = shipped_arm
    columns = _drake_columns(plant, arm)
    for q in _configurations(arm, 10, seed=99):
        X, axes = _chain(plant, arm, arm_context, q)
        ours = point_jacobians(X[-1:], np.array([arm.num_joints - 1]), X[:-1], axes)[0]
        drake = plant.CalcJacobianTranslationalVelocity(
            arm_context,
            JacobianWrtVariable.kV,
            arm.tip_frame,
            np.zeros(3),
            plant.world_frame(),
            plant.world_frame(),
        )
        np.testing.assert_allclose(ours, drake[:, columns], rtol=0, atol=1e-12)


def test_point_jacobians_of_link_points_match_drake(shipped_arm, arm_context):
    plant, _, arm = shipped_arm
    columns = _drake_columns(plant, arm)
    rng = np.random.default_rng(17)
    for q in _configurations(arm, 5, seed=18):
        X, axes = _chain(plant, arm, arm_context, q)
        links = np.arange(arm.num_joints)
        points = X[:-1] + rng.random(arm.num_joints)[:, None] * (X[1:] - X[:-1])
        points += rng.normal(scale=0.05, size=points.shape)
        ours = point_jacobians(points, links, X[:-1], axes)
        assert ours.shape == (arm.num_joints, 3, arm.num_joints)
        for i, body in enumerate(arm.bodies):
            X_WB = plant.EvalBodyPoseInWorld(arm_context, body)
            p_BQ = X_WB.inverse().multiply(points[i])
            drake = plant.CalcJacobianTranslationalVelocity(
                arm_context,
                JacobianWrtVariable.kV,
                body.body_frame(),
                p_BQ,
                plant.world_frame(),
                plant.world_frame(),
            )
            np.testing.assert_allclose(ours[i], drake[:, columns], rtol=0, atol=1e-12)


def test_obstacle_centre_on_link_gives_finite_unit_normal_across_link():
    X = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    axes = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    centers = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    critical = critical_points(X, centers)
    links = np.array([0, 1])
    obstacles = np.array([0, 1])
    points = critical.points[links, obstacles]
    rows = constraint_rows(
        points,
        critical.distances[links, obstacles],
        point_jacobians(points, links, X[:-1], axes),
        centers,
        np.zeros((2, 3)),
        np.array([0.1, 0.1]),
        np.array([0.4, -0.3]),
        critical.directions[links],
    )
    for field in rows:
        assert np.all(np.isfinite(field))
    np.testing.assert_allclose(np.linalg.norm(rows.normals, axis=1), 1.0)
    # on a real link the fallback normal is normal to the link
    assert abs(rows.normals[0] @ critical.directions[0]) < 1e-12
    np.testing.assert_allclose(rows.g, [-0.1, -0.1])
    np.testing.assert_allclose(rows.error, [0.1, 0.1])


@pytest.mark.parametrize("shapes", [((7, 3), (7, 3)), ((3,), (7, 3)), ((4, 1, 3), (1, 7, 3))])
def test_cross_equals_numpy_cross(shapes):
    rng = np.random.default_rng(11)
    a, b = rng.normal(size=shapes[0]), rng.normal(size=shapes[1])
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))


def _prismatic_chain(seed):
    """A 7-joint chain with tilted axes, offset frames and three prismatic joints.

    Each prismatic joint comes right after a link, so it slides that link's far end.
    """
    from oac_drake.core.forward_kinematics import SerialChainKinematics
    from oac_drake.core.rotations import rotation_matrix

    rng = np.random.default_rng(seed)
    fixed = np.tile(np.eye(4), (7, 1, 1))
    for i in range(7):
        fixed[i, :3, :3] = rotation_matrix(rng.normal(scale=0.6, size=3))
        fixed[i, :3, 3] = rng.uniform(-0.1, 0.1, 3) + [0.0, 0.0, 0.25]
    axes = rng.normal(size=(7, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    prismatic = np.array([False, True, False, True, False, False, True])
    return SerialChainKinematics(fixed, axes, prismatic, [0.0, 0.0, 0.1]), prismatic


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_match_finite_differences_when_a_prismatic_joint_slides_a_link_end(seed):
    """With joint i+1 prismatic, link i's far end moves with q_{i+1}.

    J_c and dE_c/dt must carry that column: they are derivatives of E_c all the same.
    """
    kinematics, prismatic = _prismatic_chain(seed)
    rng = np.random.default_rng(10 + seed)
    q, theta_dot = rng.uniform(-0.8, 0.8, 7), rng.normal(size=7)
    X, axes = (a.copy() for a in kinematics.chain_points(q))
    radius, rows_checked = 0.5, 0
    for link in (0, 2, 5):  # each followed by a prismatic joint
        middle = X[link] + 0.4 * (X[link + 1] - X[link])
        offset = np.cross(X[link + 1] - X[link], rng.normal(size=3))
        center = middle + 0.2 * offset / np.linalg.norm(offset)
        velocity = rng.normal(scale=0.3, size=3)
        obstacles = ObstacleSet(center[None], velocities=velocity[None], soi_radii=radius)
        active = evaluate_constraints(X, axes, theta_dot, obstacles, 7, "closest", prismatic).active
        row = list(active.links).index(link)

        def error(q_, t=0.0, center=center, velocity=velocity, link=link):
            points, _ = kinematics.chain_points(q_)
            d = critical_points(points, (center + t * velocity)[None]).distances[link, 0]
            return radius - d

        h = 1e-6
        gradient = [(error(q + h * e) - error(q - h * e)) / (2 * h) for e in np.eye(7)]
        np.testing.assert_allclose(-active.jacobian[row], gradient, atol=1e-7)
        rate = (error(q + h * theta_dot, h) - error(q - h * theta_dot, -h)) / (2 * h)
        np.testing.assert_allclose(active.error_rate[row], rate, atol=1e-7)
        assert abs(active.jacobian[row, link + 1]) > 1e-3  # the sliding end's column
        rows_checked += 1
    assert rows_checked == 3


def test_point_jacobians_with_fractions_move_with_the_sliding_end():
    """The point_jacobians with ``fractions`` match finite differences.

    Each is the derivative of the point at that fraction of the segment X_i X_{i+1}.
    """
    kinematics, prismatic = _prismatic_chain(4)
    q = np.linspace(-0.5, 0.5, 7)
    X, axes = (a.copy() for a in kinematics.chain_points(q))
    links, fractions = np.array([0, 2, 4]), np.array([0.3, 0.7, 0.5])

    def points(q_):
        P, _ = kinematics.chain_points(q_)
        return P[links] + fractions[:, None] * (P[links + 1] - P[links])

    J = point_jacobians(points(q), links, X[:-1], axes, prismatic, fractions)
    h = 1e-6
    for j, e in enumerate(np.eye(7)):
        column = (points(q + h * e) - points(q - h * e)) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], column, atol=1e-8)
