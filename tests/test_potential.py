"""Tests of the null-space repulsion baseline (core maths, LeafSystem, closed loop)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value

from oac_drake.core.critical_points import critical_points_unchecked
from oac_drake.core.evaluation import ActiveConstraints, evaluate_constraints
from oac_drake.core.jacobians import point_jacobians
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.potential import (
    RepulsionParameters,
    check_repulsion,
    damped_pinv,
    joint_velocity_bounds,
    potential_velocity,
    repulsion_gains,
)
from oac_drake.errors import InvalidInputError
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.potential_controller import (
    PotentialController,
    PotentialControllerConfig,
)

Q_HOME = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
PARAMS = RepulsionParameters()
EPS = 0.05


def tip_and_jacobian(arm, q):
    points, axes = arm.chain_points_at(q)
    J_e = point_jacobians(points[-1:], np.array([6]), points[:-1], axes)[0]
    return points[-1], J_e


def active_rows(arm, q, v, obstacles, influence=PARAMS.influence_distance):
    points, axes = arm.chain_points_at(q)
    return evaluate_constraints(
        points, axes, v, obstacles, 16, "closest", influence_distance=influence
    ).active


def obstacle_near_link(arm, q, link, direction, g0, r_o=0.17, velocity=None):
    """An obstacle whose SOI is at g0 from the middle of ``link``."""
    points, _ = arm.chain_points_at(q)
    middle = 0.5 * (points[link] + points[link + 1])
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    return ObstacleSet(
        np.array([middle - (r_o + g0) * u]),
        velocities=None if velocity is None else np.array([velocity]),
        soi_radii=np.array([r_o]),
    )


def command(arm, q, error, xd_dot, active, v=None, q_center=None, bounds=None, **kwargs):
    _, J_e = tip_and_jacobian(arm, q)
    v = np.zeros(7) if v is None else v
    lower, upper = (np.full(7, -np.inf), np.full(7, np.inf)) if bounds is None else bounds
    return potential_velocity(
        J_e,
        error,
        xd_dot,
        active.jacobian,
        active.g,
        active.jacobian @ v + active.error_rate,
        q,
        q if q_center is None else q_center,
        lower,
        upper,
        kwargs.pop("params", PARAMS),
        **kwargs,
    )


def rows_of(active, index):
    """The rows ``index`` of an ActiveConstraints."""
    return ActiveConstraints(*(f[index] if isinstance(f, np.ndarray) else f for f in active))


# Core ----------------------------------------------------------------------
def test_damped_pinv_is_exact_away_from_singularities_and_bounded_near_them():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 7))
    inverse, s = damped_pinv(A, EPS, EPS)
    assert s.min() > EPS
    assert inverse == pytest.approx(np.linalg.pinv(A), abs=1e-12)
    # Singular values straddling eps: the gain s / (s^2 + lambda(s)^2) <= 1 / eps.
    U, _, Vt = np.linalg.svd(A, full_matrices=False)
    for values in ([1.0, 0.3 * EPS, 0.0], [1.0, EPS, 1e-9], [2.0, 0.999 * EPS, 1.001 * EPS]):
        B = (U * values) @ Vt
        inverse, _ = damped_pinv(B, EPS, EPS)
        assert np.linalg.norm(inverse, 2) <= 1.0 / EPS + 1e-9
        assert np.isfinite(inverse).all()
    # Continuity of the filtered gain across s = eps.
    below = damped_pinv((U * [1.0, 1.0, EPS * (1 - 1e-9)]) @ Vt, EPS, EPS)[0]
    above = damped_pinv((U * [1.0, 1.0, EPS * (1 + 1e-9)]) @ Vt, EPS, EPS)[0]
    assert below == pytest.approx(above, abs=1e-6)
    assert damped_pinv(np.zeros((0, 7)), EPS, EPS)[0].shape == (7, 0)


def test_repulsion_gains_profile():
    d = PARAMS.influence_distance
    g = np.array([1.0, d, d - 1e-9, 0.5 * d, 0.0, -0.05, -10.0])
    alpha_h, alpha_o = repulsion_gains(g, PARAMS)
    assert alpha_h[:2] == pytest.approx(0.0) and alpha_o[:2] == pytest.approx(0.0)
    assert alpha_h[2] == pytest.approx(0.0, abs=1e-12)  # continuous at d_i
    assert alpha_h[3] == pytest.approx(0.5)
    assert alpha_h[4:] == pytest.approx(1.0)
    assert alpha_o[4] == pytest.approx(PARAMS.speed)  # v_0 at the SOI
    assert alpha_o[-1] == pytest.approx(PARAMS.max_speed)  # capped
    assert np.all(np.diff(alpha_h) >= 0) and np.all(np.diff(alpha_o) >= 0)
    with pytest.raises(InvalidInputError):
        check_repulsion(RepulsionParameters(influence_distance=0.05, full_gain_distance=0.05))


def test_jacobians_match_finite_differences(arm):
    """J_e and J_c, the rates the command relies on, against central differences."""
    q = np.array([0.1, 0.7, -0.2, -1.3, 0.3, 0.8, 0.1])
    qdot = np.array([0.3, -0.4, 0.6, 0.7, -0.8, 0.9, 1.2])
    velocity = np.array([0.1, -0.2, 0.05])
    obstacles = obstacle_near_link(arm, q, 3, [0, -1, 0], -0.02, velocity=velocity)
    active = active_rows(arm, q, qdot, obstacles)
    assert active.g.size >= 1
    h = 1e-6
    x_plus, J_e = tip_and_jacobian(arm, q + h * qdot)
    x_minus, _ = tip_and_jacobian(arm, q - h * qdot)
    _, J_e = tip_and_jacobian(arm, q)
    assert J_e @ qdot == pytest.approx((x_plus - x_minus) / (2 * h), abs=1e-7)

    def g_of(t, link):
        points, _ = arm.chain_points_at(q + t * qdot)
        centre = obstacles.centers + t * velocity
        return critical_points_unchecked(points, centre).distances[link, 0] - 0.17

    for i, link in enumerate(active.links):
        g_dot = (g_of(h, link) - g_of(-h, link)) / (2 * h)
        # gdot = J_c qdot - u^T dX_o, and the controller recovers u^T dX_o exactly.
        normal_speed = active.jacobian[i] @ qdot + active.error_rate[i]
        assert active.jacobian[i] @ qdot - normal_speed == pytest.approx(g_dot, abs=1e-6)
        assert normal_speed == pytest.approx(active.normals[i] @ velocity, abs=1e-12)


def test_free_space_realizes_the_task_and_centering_stays_in_the_null_space(arm):
    q = np.array([0.1, 0.7, -0.2, -1.3, 0.3, 0.8, 0.1])
    error, xd_dot = np.array([0.01, -0.02, 0.005]), np.array([0.1, 0.05, -0.08])
    none = ActiveConstraints.none(7)
    q_center = q + np.array([0.3, -0.2, 0.4, 0.1, -0.5, 0.2, 0.3])
    result = command(arm, q, error, xd_dot, none, q_center=q_center, task_gain=20.0)
    _, J_e = tip_and_jacobian(arm, q)
    assert result.task_singular_values.min() > EPS  # no damping acts here
    assert J_e @ result.velocity == pytest.approx(xd_dot + 20.0 * error, abs=1e-12)
    assert np.linalg.norm(result.centering_term) > 0.1
    assert J_e @ result.centering_term == pytest.approx(np.zeros(3), abs=1e-12)
    assert not result.clamped.any() and result.obstacle_term == pytest.approx(0.0)
    # Without centering: the minimum-norm solution.
    plain = command(arm, q, error, xd_dot, none, centering_gain=0.0, task_gain=20.0)
    assert plain.velocity == pytest.approx(np.linalg.pinv(J_e) @ (xd_dot + 20.0 * error))


def test_obstacle_in_the_soi_gets_the_requested_normal_speed(arm):
    """alpha_h = 1: the critical point moves along its normal at alpha_o (+ obstacle speed)."""
    q = Q_HOME
    xd_dot, error = np.array([0.0, 0.15, -0.05]), np.zeros(3)
    for velocity in (None, np.array([0.0, 0.2, 0.0])):
        obstacles = obstacle_near_link(arm, q, 3, [0, -1, 0], -0.03, velocity=velocity)
        active = active_rows(arm, q, np.zeros(7), obstacles)
        assert active.g.size >= 1 and active.g[0] < 0
        first = rows_of(active, slice(0, 1))
        result = command(arm, q, error, xd_dot, first)
        _, J_e = tip_and_jacobian(arm, q)
        assert result.alpha_h[0] == pytest.approx(1.0)
        approach = 0.0 if velocity is None else max(0.0, first.normals[0] @ velocity)
        expected = repulsion_gains(first.g, PARAMS)[1][0] + approach
        # Feasible: the row's null-space gain exceeds eps, so no damping acts.
        N = np.eye(7) - np.linalg.pinv(J_e) @ J_e
        assert np.linalg.norm(first.jacobian @ N) > EPS
        assert first.jacobian[0] @ result.velocity == pytest.approx(expected, abs=1e-10)
        assert J_e @ result.velocity == pytest.approx(xd_dot, abs=1e-10)  # task kept
        # The task alone would move the point toward the obstacle, slower than requested.
        assert first.jacobian[0] @ result.task_term < expected


def test_several_pairs_get_their_blend_and_far_pairs_fade_out(arm):
    q = Q_HOME
    xd_dot, error = np.array([0.0, 0.15, -0.05]), np.zeros(3)
    _, J_e = tip_and_jacobian(arm, q)
    N = np.eye(7) - np.linalg.pinv(J_e) @ J_e
    first = obstacle_near_link(arm, q, 2, [0, 0, -1], -0.01)
    second = obstacle_near_link(arm, q, 4, [0, -1, 0], 0.05)
    obstacles = ObstacleSet(
        np.vstack([first.centers, second.centers]), soi_radii=np.array([0.17, 0.17])
    )
    every = active_rows(arm, q, np.zeros(7), obstacles)
    assert every.g.size > 2  # neighbouring links report the same obstacles too
    # Compatible rows (one per obstacle, one inside the SOI, one half-way in the
    # influence band): each critical point gets its own blend
    # (1 - alpha_h) J_o qdot_1 + alpha_h xdot_o. Small eps: the exact inverse acts.
    closest = np.array([int(np.flatnonzero(every.obstacle_ids == k)[0]) for k in (0, 1)])
    two = rows_of(every, closest)
    exact = {"obstacle_epsilon": 0.01, "obstacle_damping": 0.01}
    result = command(arm, q, error, xd_dot, two, **exact)
    assert result.alpha_h[0] == pytest.approx(1.0) and 0.2 < result.alpha_h[1] < 0.8
    weighted = result.alpha_h[:, None] * (two.jacobian @ N)
    assert np.linalg.svd(weighted, compute_uv=False).min() > 0.01
    qdot_1 = result.task_term + result.centering_term
    blend = (1 - result.alpha_h) * (two.jacobian @ qdot_1) + result.alpha_h * result.target
    assert two.jacobian @ result.velocity == pytest.approx(blend, abs=1e-9)
    assert J_e @ result.velocity == pytest.approx(xd_dot, abs=1e-9)
    # All rows (more than the null space can serve): still bounded, task kept,
    # and the pair inside the SOI moves away faster than the task alone would.
    crowded = command(arm, q, error, xd_dot, every)
    assert np.isfinite(crowded.velocity).all()
    assert J_e @ crowded.velocity == pytest.approx(xd_dot, abs=1e-9)
    inside = int(np.argmin(every.g))
    assert every.jacobian[inside] @ crowded.velocity > max(
        0.0, every.jacobian[inside] @ crowded.task_term
    )
    # A pair just inside the influence distance changes the command continuously.
    edge = obstacle_near_link(arm, q, 3, [0, -1, 0], PARAMS.influence_distance - 1e-7)
    outer = active_rows(arm, q, np.zeros(7), edge)
    assert outer.g.size >= 1
    with_edge = command(arm, q, error, xd_dot, outer)
    free = command(arm, q, error, xd_dot, ActiveConstraints.none(7))
    assert with_edge.velocity == pytest.approx(free.velocity, abs=1e-9)


def bounds_of(arm, q, scale=0.95):
    return joint_velocity_bounds(
        q,
        arm.lower_position_limits(),
        arm.upper_position_limits(),
        arm.velocity_limits() * scale,
    )


def test_straight_arm_gives_bounded_velocities(arm):
    """At (and near) the straight-arm singularity the command stays bounded."""
    xd_dot = np.array([0.05, 0.3, 0.3])  # mostly along unreachable directions
    for q in (np.zeros(7), np.array([0.0, 1e-3, 0.0, 1e-3, 0.0, 1e-3, 0.0])):
        obstacles = obstacle_near_link(arm, q, 2, [1, 0, 0], -0.02)
        active = active_rows(arm, q, np.zeros(7), obstacles)
        free = command(arm, q, np.zeros(3), xd_dot, active)
        assert free.task_singular_values.min() < EPS
        assert np.isfinite(free.velocity).all()
        assert np.linalg.norm(free.task_term) <= np.linalg.norm(xd_dot) / EPS + 1e-9
        lower, upper = bounds_of(arm, q)
        bounded = command(arm, q, np.zeros(3), xd_dot, active, bounds=(lower, upper))
        assert np.all((bounded.velocity >= lower - 1e-12) & (bounded.velocity <= upper + 1e-12))


def test_joint_clamping_keeps_the_task_within_the_bounds(arm):
    q = np.array([0.1, 0.7, -0.2, -1.3, 0.3, 0.8, 0.1])
    _, J_e = tip_and_jacobian(arm, q)
    xd_dot = np.array([0.15, -0.1, 0.05])
    none = ActiveConstraints.none(7)
    free = command(arm, q, np.zeros(3), xd_dot, none)
    # A joint bound the free solution violates; the other joints take over.
    j = int(np.argmax(np.abs(free.velocity)))
    lower, upper = np.full(7, -np.inf), np.full(7, np.inf)
    limit = 0.5 * abs(free.velocity[j])
    lower[j], upper[j] = -limit, limit
    clamped = command(arm, q, np.zeros(3), xd_dot, none, bounds=(lower, upper))
    assert clamped.clamped.tolist() == [i == j for i in range(7)]
    assert abs(clamped.velocity[j]) == pytest.approx(limit)
    assert J_e @ clamped.velocity == pytest.approx(xd_dot, abs=1e-10)
    # Bounds from the position limits: a joint at its upper limit cannot move up.
    at_limit = q.copy()
    at_limit[5] = arm.upper_position_limits()[5] - 0.02
    lower, upper = bounds_of(arm, at_limit)
    assert upper[5] == pytest.approx(0.0) and lower[5] < 0
    assert np.all(upper <= arm.velocity_limits()) and np.all(lower >= -arm.velocity_limits())
    result = command(arm, at_limit, np.zeros(3), xd_dot, none, bounds=(lower, upper))
    assert np.all((result.velocity >= lower - 1e-12) & (result.velocity <= upper + 1e-12))


# LeafSystem ----------------------------------------------------------------
class Harness:
    def __init__(self, arm, config=None):
        self.controller = PotentialController(arm, config)
        self.context = self.controller.CreateDefaultContext()
        self.initialized = False

    def step(self, q, v, reference, active, chain=None):
        c, ctx = self.controller, self.context
        c.get_state_input_port().FixValue(ctx, np.concatenate([q, v]))
        if chain is not None:
            c.get_chain_kinematics_input_port().FixValue(ctx, Value[object](chain))
        c.get_ee_reference_input_port().FixValue(ctx, reference)
        c.get_active_constraints_input_port().FixValue(ctx, Value[object](active))
        if not self.initialized:
            c.ExecuteInitializationEvents(ctx)
            self.initialized = True
        values = c.EvalUniquePeriodicDiscreteUpdate(ctx)
        ctx.SetDiscreteState(values)
        return (
            c.get_commanded_velocity_output_port().Eval(ctx),
            c.get_status_output_port().Eval(ctx),
        )


def test_system_matches_the_core_and_latches_fault_on_nan(arm):
    q = Q_HOME
    x, _ = tip_and_jacobian(arm, q)
    reference = np.concatenate([x + [0.0, 0.01, 0.0], [0.0, 0.1, 0.0], np.zeros(3)])
    obstacles = obstacle_near_link(arm, q, 3, [0, -1, 0], -0.01)
    active = active_rows(arm, q, np.zeros(7), obstacles)
    harness = Harness(arm)
    velocity, status = harness.step(q, np.zeros(7), reference, active)
    config = PotentialControllerConfig()
    expected = command(
        arm,
        q,
        reference[:3] - x,
        reference[3:6],
        active,
        bounds=bounds_of(arm, q, config.velocity_scale),
    )
    assert velocity == pytest.approx(expected.velocity, abs=1e-12)
    assert status[0] == ControllerStatus.OK and status[1] == active.count
    assert harness.controller.step_times_us().size == 1
    # Shared kinematics (chain points and axes given on the optional port): same command.
    shared, _ = Harness(arm).step(q, np.zeros(7), reference, active, chain=arm.chain_points_at(q))
    assert shared == pytest.approx(velocity, abs=1e-12)

    bad = q.copy()
    bad[2] = np.nan
    velocity, status = harness.step(bad, np.zeros(7), reference, active)
    assert status[0] == ControllerStatus.FAULT
    assert velocity == pytest.approx(np.zeros(7))
    velocity, status = harness.step(q, np.zeros(7), reference, active)  # latched
    assert status[0] == ControllerStatus.FAULT and np.all(velocity == 0.0)


# Closed loop ---------------------------------------------------------------
def test_elbow_sphere_closed_loop_has_no_collision():
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    result = run_scenario(load_scenario("elbow_sphere"), "potential", duration=2.0)
    metrics = result.metrics
    assert metrics["status"] == "ok"
    assert metrics["collisions"] == 0
    assert metrics["ee_max_error_m"] < 0.01
    assert result.built.diagram.GetSubsystemByName("controller") is not None
    assert result.built.diagram.GetSubsystemByName("obstacle_constraints") is not None


def test_step_times_count_the_tracking_as_diffik_does():
    """A run's step time is the controller's update plus the tracking in its period."""
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    # A 2 ms period on the 1 ms plant: two tracking evaluations per step.
    scenario = load_scenario("elbow_sphere").replace(control_period=0.002)
    result = run_scenario(scenario, "potential", duration=0.2)
    added = result.built.controller
    ctrl, timer = added.systems["controller"], added.systems["timer"]
    own, total = ctrl.step_times_us(), added.step_times_us()
    assert own.size == total.size == 100
    np.testing.assert_allclose(ctrl.step_sample_times(), 0.002 * np.arange(100), atol=1e-12)
    tracking = total - own
    slots = np.floor(timer.sample_times() / 0.002 + 1e-9).astype(int)
    per_step = np.bincount(slots, weights=timer.step_ns() / 1e3, minlength=100)[:100]
    np.testing.assert_allclose(tracking, per_step, rtol=1e-12, atol=1e-9)
    assert np.all(tracking > 0.0)
    assert result.metrics["controller_step_us_median"] == pytest.approx(float(np.median(total)))


def test_velocity_bounds_stay_within_the_velocity_limits_far_past_a_margin():
    """A joint far past its upper margin is sent back, at most at its velocity limit."""
    lo, hi = joint_velocity_bounds(
        np.array([3.0, 0.0]), np.full(2, -2.0), np.full(2, 2.0), np.full(2, 2.0), 5.0, 0.02
    )
    assert np.all(lo >= -2.0) and np.all(hi <= 2.0) and np.all(lo <= hi)
    assert hi[0] <= 0.0  # the joint past its limit may only return
    np.testing.assert_allclose([lo[1], hi[1]], [-2.0, 2.0])


def test_velocity_bounds_refuse_a_gain_that_is_not_positive():
    with pytest.raises(InvalidInputError, match="limit_gain"):
        joint_velocity_bounds(np.zeros(1), np.full(1, -np.inf), np.full(1, np.inf), np.ones(1), 0.0)


def test_a_second_run_of_the_diagram_times_only_its_own_steps():
    """The timer's record starts again with each run, as the controller's does."""
    from pydrake.systems.analysis import Simulator

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import load_scenario

    built = build_scenario_diagram(load_scenario("elbow_sphere"), "potential", monitors=False)
    added = built.controller
    ctrl, timer = added.systems["controller"], added.systems["timer"]
    for _ in range(2):
        simulator = Simulator(built.diagram)
        built.set_initial_state(simulator.get_mutable_context())
        simulator.Initialize()
        simulator.AdvanceTo(0.05)
        assert timer.sample_times().size <= ctrl.step_sample_times().size + 1
        assert timer.sample_times().min() >= 0.0 and timer.sample_times().max() <= 0.05 + 1e-12
        assert added.step_times_us().size == ctrl.step_times_us().size
