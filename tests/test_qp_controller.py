"""Tests of the OSQP controller with second-order barriers (QpController)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydrake.common.value import Value

from oac_drake.core.critical_points import critical_points_unchecked
from oac_drake.core.evaluation import ActiveConstraints, evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.scenarios.scenario import ObstacleConfig, Scenario, load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.qp_controller import QpController, QpControllerConfig
from oac_drake.systems.qp_solver import RELATIVE_RELAX_MARGIN

Q_HOME = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
INFLUENCE = QpControllerConfig().influence_distance


def active_rows(arm, q, v, obstacles) -> ActiveConstraints:
    points, axes = arm.chain_points_at(q)
    return evaluate_constraints(
        points, axes, v, obstacles, 16, "closest", influence_distance=INFLUENCE
    ).active


class Harness:
    """One controller and its context, stepped by hand through its update event."""

    def __init__(self, arm, config=None):
        self.controller = QpController(arm, config or QpControllerConfig())
        self.context = self.controller.CreateDefaultContext()
        self.initialized = False

    def step(self, t, q, v, reference, active):
        c, ctx = self.controller, self.context
        ctx.SetTime(t)
        c.get_state_input_port().FixValue(ctx, np.concatenate([q, v]))
        c.get_ee_reference_input_port().FixValue(ctx, reference)
        c.get_active_constraints_input_port().FixValue(ctx, Value[object](active))
        if not self.initialized:
            c.ExecuteInitializationEvents(ctx)
            self.initialized = True
        else:
            values = c.EvalUniquePeriodicDiscreteUpdate(ctx)
            ctx.SetDiscreteState(values)
        return c.last_step

    def outputs(self):
        c, ctx = self.controller, self.context
        return (
            c.get_actuation_output_port().Eval(ctx),
            c.get_status_output_port().Eval(ctx),
        )


def hold_reference(arm, q):
    return np.concatenate([arm.chain_points_at(q)[0][-1], np.zeros(6)])


def obstacle_at_link(arm, q, link, direction, g0, r_o, approach):
    """An obstacle at distance r_o + g0 from the middle of ``link``, moving to it."""
    points, _ = arm.chain_points_at(q)
    middle = 0.5 * (points[link] + points[link + 1])
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    return ObstacleSet(
        np.array([middle - (r_o + g0) * u]),
        velocities=np.array([approach * u]),
        soi_radii=np.array([r_o]),
    )


# (a) ------------------------------------------------------------------------
def test_barrier_row_matches_finite_differences_of_g(arm):
    """The gdot and gdd predicted by a barrier row match central differences of g.

    The arm follows q(t) = q + v t + qdd t^2 / 2 and the obstacle moves at a
    constant velocity; g is computed through the plant along that motion.
    The row's drift term (a backward difference over one control step) is
    first-order accurate: the tolerance is a small fraction of the drift.
    """
    q0 = np.array([0.1, 0.7, -0.2, -1.3, 0.3, 0.8, 0.1])
    v0 = np.array([0.3, -0.4, 0.6, 0.7, -0.8, 0.9, 1.2])
    qdd = np.array([1.0, -2.0, 1.5, 2.0, -3.0, 4.0, 5.0])
    center, velocity, r_o = np.array([0.35, 0.05, 0.85]), np.array([0.1, -0.2, 0.05]), 0.12

    def motion(t):
        return q0 + v0 * t + 0.5 * qdd * t**2, v0 + qdd * t

    def obstacles(t):
        return ObstacleSet(
            np.array([center + velocity * t]),
            velocities=np.array([velocity]),
            soi_radii=np.array([r_o]),
        )

    harness = Harness(arm)
    h = harness.controller.config.period
    t0 = 2.0
    for k in (-3, -2, -1, 0):
        q, v = motion(k * h)
        step = harness.step(
            t0 + k * h, q, v, hold_reference(arm, q), active_rows(arm, q, v, obstacles(k * h))
        )
    assert step.g.size >= 1

    active = active_rows(arm, q0, v0, obstacles(0.0))

    def g_of(t, link):
        q, _ = motion(t)
        points, _ = arm.chain_points_at(q)
        critical = critical_points_unchecked(points, obstacles(t).centers)
        return critical.distances[link, 0] - r_o

    delta = 1e-4
    for i, link in enumerate(active.links):
        g_minus, g_zero, g_plus = g_of(-delta, link), g_of(0.0, link), g_of(delta, link)
        g_dot_fd = (g_plus - g_minus) / (2 * delta)
        g_ddot_fd = (g_plus - 2 * g_zero + g_minus) / delta**2
        assert step.g[i] == pytest.approx(g_zero, abs=1e-12)
        assert step.g_dot[i] == pytest.approx(g_dot_fd, abs=1e-6)
        predicted = step.barrier_jacobian[i] @ qdd + step.barrier_drift[i]
        without_drift = step.barrier_jacobian[i] @ qdd
        # The drift matters here, and the finite difference captures it.
        assert abs(without_drift - g_ddot_fd) > 0.05
        assert abs(predicted - g_ddot_fd) <= 0.02 * abs(without_drift - g_ddot_fd) + 1e-3
        # The row is the barrier gdd + k1 gdot + k0 g >= 0.
        config = harness.controller.config
        assert step.barrier_lower[i] == pytest.approx(
            -config.barrier_k1 * step.g_dot[i]
            - config.barrier_k0 * step.g[i]
            - step.barrier_drift[i]
        )


# (b) ------------------------------------------------------------------------
def test_binding_barrier_holds_with_equality(arm):
    """The unconstrained optimum violates the barrier; the solution sits on it."""
    q, v = Q_HOME, np.zeros(7)
    obstacles = obstacle_at_link(
        arm, q, link=3, direction=[0, -1, 0], g0=0.002, r_o=0.1, approach=0.3
    )
    active = active_rows(arm, q, v, obstacles)
    reference = hold_reference(arm, q)
    config = QpControllerConfig(eps_abs=1e-7, eps_rel=1e-7)

    free = Harness(arm, config).step(0.0, q, v, reference, ActiveConstraints.none(7))
    assert free.status == ControllerStatus.OK
    bound = Harness(arm, config).step(0.0, q, v, reference, active)
    assert bound.status == ControllerStatus.OK
    assert bound.barrier_drift == pytest.approx(0.0)  # first step: no history

    closest = 0
    lower = bound.barrier_lower[closest]
    J_c = bound.barrier_jacobian[closest]
    assert lower > 10.0
    assert J_c @ free.qdd < lower - 10.0  # the unconstrained optimum violates it
    assert J_c @ bound.qdd == pytest.approx(lower, abs=1e-4)  # active, with equality
    assert np.all(bound.barrier_jacobian @ bound.qdd >= bound.barrier_lower - 1e-4)
    # Feasible for the task: tracking is not relaxed.
    assert np.linalg.norm(bound.slack) < 1e-6
    assert np.all(np.abs(bound.torque) <= arm.effort_limits() + 1e-9)

    # With the default (looser) tolerances the row still holds to ~1e-4 relative.
    default = Harness(arm).step(0.0, q, v, reference, active)
    assert default.status == ControllerStatus.OK
    assert J_c @ default.qdd >= lower * (1 - 1e-4) - 1e-4


# (c) ------------------------------------------------------------------------
def infeasible_case(arm):
    """Tiny torque limits and an obstacle arriving at 3 m/s: no qdd keeps the barrier."""
    q, v = Q_HOME, np.zeros(7)
    obstacles = obstacle_at_link(
        arm, q, link=3, direction=[0, -1, 0], g0=0.002, r_o=0.1, approach=3.0
    )
    return q, v, active_rows(arm, q, v, obstacles), 5.0


def test_infeasible_barrier_with_damped_stop_fallback(arm, caplog):
    """infeasible_fallback="damped_stop": SOLVER_FAILED and the damped stop."""
    q, v, active, effort = infeasible_case(arm)
    harness = Harness(
        arm, QpControllerConfig(effort_limits=(effort,) * 7, infeasible_fallback="damped_stop")
    )
    with caplog.at_level("WARNING"):
        step = harness.step(0.0, q, v, hold_reference(arm, q), active)
    assert step.status == ControllerStatus.SOLVER_FAILED
    assert any("OSQP failed" in r.getMessage() for r in caplog.records)
    torque, status = harness.outputs()
    assert status[0] == ControllerStatus.SOLVER_FAILED
    assert np.isfinite(torque).all()
    assert np.all(np.abs(torque) <= effort + 1e-12)
    # The damped stop: gravity compensation (clipped), no damping at rest.
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, q)
    gravity = arm.plant.CalcGravityGeneralizedForces(context)
    assert torque == pytest.approx(np.clip(-gravity, -effort, effort))

    # The next step, with the obstacle gone, solves again.
    step = harness.step(0.001, q, v, hold_reference(arm, q), ActiveConstraints.none(7))
    assert step.status in (ControllerStatus.OK, ControllerStatus.RELAXED)


def test_infeasible_barrier_is_relaxed_by_the_least_the_limits_allow(arm, caplog):
    """The default fallback: BARRIERS_RELAXED, within the limits, least violation.

    The least (depth-weighted) violation is computed independently (SLSQP on
    the same rows): the controller's qdd must violate the barriers no more
    than that optimum.
    """
    from scipy.optimize import minimize

    q, v, active, effort = infeasible_case(arm)
    config = QpControllerConfig(effort_limits=(effort,) * 7)
    harness = Harness(arm, config)
    with caplog.at_level("WARNING"):
        step = harness.step(0.0, q, v, hold_reference(arm, q), active)
    assert step.status == ControllerStatus.BARRIERS_RELAXED
    assert any("BARRIERS_RELAXED" in r.getMessage() for r in caplog.records)
    # Step (2), tracking within the relaxed barriers, found its solution.
    assert not any("failed again" in r.getMessage() for r in caplog.records)
    torque, status = harness.outputs()
    assert status[0] == ControllerStatus.BARRIERS_RELAXED
    assert np.isfinite(torque).all() and np.all(np.abs(torque) <= effort + 1e-9)

    # The same rows, built here from the plant: barriers (normalized), torque, joint limits.
    plant = arm.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    dt_damping = config.period * np.diag([j.default_damping_vector()[0] for j in arm.joints])
    A_tau = plant.CalcMassMatrix(context) + dt_damping
    h = -plant.CalcGravityGeneralizedForces(context)
    norms = np.linalg.norm(step.barrier_jacobian, axis=1)
    J, lower = step.barrier_jacobian / norms[:, None], step.barrier_lower / norms
    Tp, Tv = config.position_horizon, config.velocity_horizon
    q_max = arm.upper_position_limits() - config.position_margin
    q_min = arm.lower_position_limits() + config.position_margin
    v_max = arm.velocity_limits() * config.velocity_scale
    hi = np.minimum(2 * (q_max - q) / Tp**2, v_max / Tv)
    lo = np.maximum(2 * (q_min - q) / Tp**2, -v_max / Tv)

    # Each row's violation weighs more the deeper its pair (see the docstring).
    weight = np.exp(np.clip(-step.g / config.barrier_relax_length, -7.0, 7.0))

    def violation(qdd):
        return float(np.sum(weight * np.maximum(lower - J @ qdd, 0.0) ** 2))

    best = minimize(
        violation,
        np.zeros(7),
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda x: effort - np.abs(A_tau @ x + h)}],
        bounds=list(zip(lo, hi)),
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert violation(np.zeros(7)) > 1.0  # the case really is infeasible
    # Step (2) may give up to its margin more than the least violation, by design.
    margin = config.barrier_relax_tolerance + RELATIVE_RELAX_MARGIN * np.abs(lower)
    allowed = np.sqrt(best.fun) + np.sqrt(np.sum(weight * margin**2))
    assert np.sqrt(violation(step.qdd)) <= allowed
    assert violation(step.qdd) >= best.fun * (1 - 1e-4)  # SLSQP did find the optimum
    # Nothing was relaxed that need not be: the torques sit on the limits.
    assert np.max(np.abs(A_tau @ step.qdd + h)) == pytest.approx(effort, rel=1e-3)


def test_barrier_beats_tracking_relaxed(arm):
    """A reference driving the tip into an obstacle: tracking relaxes, the row holds."""
    q, v = Q_HOME, np.zeros(7)
    points, _ = arm.chain_points_at(q)
    tip = points[-1]
    r_o, g0 = 0.1, 0.01
    direction = np.array([1.0, 0.0, 0.0])
    obstacles = ObstacleSet(np.array([tip + (r_o + g0) * direction]), soi_radii=np.array([r_o]))
    active = active_rows(arm, q, v, obstacles)
    reference = np.concatenate([tip + 0.05 * direction, np.zeros(6)])
    harness = Harness(arm)
    step = harness.step(0.0, q, v, reference, active)
    assert step.status == ControllerStatus.RELAXED
    assert np.linalg.norm(step.slack) > 1e-3
    assert np.all(step.barrier_jacobian @ step.qdd >= step.barrier_lower - 1e-3)
    assert harness.controller.relaxed_steps() == 0  # the initialization step is not counted
    harness.step(0.001, q, v, reference, active)
    assert harness.controller.relaxed_steps() == 1


def test_more_pairs_than_rows_keeps_the_closest(arm, caplog):
    q, v = Q_HOME, np.zeros(7)
    obstacles = obstacle_at_link(
        arm, q, link=3, direction=[0, -1, 0], g0=0.01, r_o=0.1, approach=0.0
    )
    active = active_rows(arm, q, v, obstacles)
    assert active.count >= 2
    harness = Harness(arm, QpControllerConfig(max_obstacle_rows=1))
    with caplog.at_level("WARNING"):
        step = harness.step(0.0, q, v, hold_reference(arm, q), active)
    assert step.status == ControllerStatus.OVERLOADED
    assert step.g == pytest.approx(active.g[:1])  # the closest pair only
    assert harness.outputs()[1][1] == active.count
    assert any("closest" in r.getMessage() for r in caplog.records)


def test_non_finite_input_faults_without_nan(arm):
    harness = Harness(arm)
    q, v = Q_HOME, np.zeros(7)
    harness.step(0.0, q, v, hold_reference(arm, q), ActiveConstraints.none(7))
    bad = v.copy()
    bad[2] = np.nan
    step = harness.step(0.001, q, bad, hold_reference(arm, q), ActiveConstraints.none(7))
    torque, status = harness.outputs()
    assert step.status == ControllerStatus.FAULT and status[0] == ControllerStatus.FAULT
    assert np.isfinite(torque).all()
    assert np.all(np.abs(torque) <= arm.effort_limits())
    # FAULT is latched.
    harness.step(0.002, q, v, hold_reference(arm, q), ActiveConstraints.none(7))
    assert harness.outputs()[1][0] == ControllerStatus.FAULT


# (d) ------------------------------------------------------------------------
def test_closed_loop_avoids_the_obstacle():
    scenario = Scenario(
        name="qp_closed_loop",
        initial_positions=Q_HOME.tolist(),
        waypoints=[[0.55, 0.3, 0.5]],
        durations=[3.0],
        start_delay=0.5,
        obstacles=[ObstacleConfig(center=[0.3, 0.2, 0.75], radius=0.05, soi_radius=0.17)],
        duration=4.0,
        overload_policy="closest",
    )
    result = run_scenario(scenario, "qp")
    metrics = result.metrics
    assert metrics["collisions"] == 0
    assert metrics["max_soi_penetration_m"] <= 0.001
    assert metrics["ee_rms_error_m"] <= 0.005
    assert metrics["ee_max_error_m"] <= 0.02
    assert metrics["status"] in ("ok", "relaxed")
    controller = result.built.controller
    assert isinstance(controller.systems["controller"], QpController)
    solve_us = controller.solve_times_us()
    assert solve_us.size >= 4000 and np.isfinite(solve_us).all()
    assert np.isfinite(result.series.torques).all()


def test_relaxed_barriers_keep_clear_where_the_damped_stop_is_hit(caplog):
    """Obstacles flying past make the QP infeasible from t = 1.34 s.

    A damped stop leaves the arm where the spheres pass (they hit it); relaxing
    the barriers by the least the limits allow keeps moving it away, and no
    sphere touches it.
    """
    scenario = load_scenario(Path(__file__).parent / "data" / "flyby_squeeze.yaml")
    results = {}
    for fallback in ("damped_stop", "relax_barriers"):
        config = QpControllerConfig(infeasible_fallback=fallback)
        results[fallback] = run_scenario(scenario, config).metrics
    stopped, relaxed = results["damped_stop"], results["relax_barriers"]
    assert stopped["status"] == "solver_failed" and stopped["collisions"] > 0
    assert relaxed["status"] == "barriers_relaxed"
    assert relaxed["steps_barriers_relaxed"] > 0 and relaxed["steps_solver_failed"] == 0
    assert relaxed["collisions"] == 0 and relaxed["min_clearance_m"] > 0.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("infeasible_fallback", "stop"),
        ("barrier_relax_length", 0.0),
        ("barrier_relax_tolerance", float("nan")),
    ],
)
def test_bad_fallback_settings_are_refused(arm, field, value):
    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=field):
        QpController(arm, QpControllerConfig(**{field: value}))


def test_a_margin_that_crosses_a_joints_bounds_is_refused(arm):
    """Position bounds tightened past each other leave no feasible acceleration."""
    from oac_drake.errors import InvalidInputError

    ranges = arm.upper_position_limits() - arm.lower_position_limits()
    narrowest = int(np.argmin(ranges))
    margin = 0.5 * ranges[narrowest]
    with pytest.raises(InvalidInputError, match=f"{arm.joints[narrowest].name()}.*position_margin"):
        QpController(arm, QpControllerConfig(position_margin=margin))
    QpController(arm, QpControllerConfig(position_margin=0.49 * ranges[narrowest]))


def test_crowded_deepest_pairs_give_way_least():
    """Five spheres appear inside SOIs at once (built-in "crowded").

    The barriers cannot all hold; weighting the relaxation by depth keeps the
    pairs nearest contact hardest, and no sphere touches the arm (with equal
    weights the arm was pushed out of shallow SOIs into a deep one: 219
    collision steps).
    """
    metrics = run_scenario(load_scenario("crowded"), "qp").metrics
    assert metrics["status"] == "barriers_relaxed"
    assert metrics["steps_barriers_relaxed"] > 100
    assert metrics["collisions"] == 0 and metrics["min_clearance_m"] > 0.0


def test_two_contexts_keep_their_own_posture_reference(arm):
    """The posture reference is per context.

    Initializing a second context of the same controller at another
    configuration does not move the first one's.
    """
    q_a, q_b = Q_HOME, Q_HOME + np.array([0.3, -0.2, 0.4, 0.3, -0.3, 0.2, 0.5])
    v = np.zeros(7)
    reference = hold_reference(arm, q_a)

    alone = Harness(arm)
    alone.step(0.0, q_a, v, reference, ActiveConstraints.none(7))
    alone.step(0.001, q_a, v, reference, ActiveConstraints.none(7))
    expected = alone.outputs()[0].copy()

    first = Harness(arm)
    second = Harness(arm)
    second.controller = first.controller  # the same system, a context of its own
    second.context = first.controller.CreateDefaultContext()
    first.step(0.0, q_a, v, reference, ActiveConstraints.none(7))
    second.step(0.0, q_b, v, hold_reference(arm, q_b), ActiveConstraints.none(7))
    first.step(0.001, q_a, v, reference, ActiveConstraints.none(7))
    # Equal up to OSQP's tolerance (the solver's warm start is shared).
    np.testing.assert_allclose(first.outputs()[0], expected, atol=1e-3)
