"""Tests of Khatib's operational-space controller: the numpy core and the system."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.multibody.tree import JacobianWrtVariable

from oac_drake.core.evaluation import ActiveConstraints, evaluate_constraints
from oac_drake.core.joint_limit_repulsion import joint_limit_torques
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.operational_space import (
    FirstParameters,
    check_first,
    first_potential,
    first_repulsion,
    null_space_torque_projector,
    operational_space_torque,
    repulsion_torques,
    row_inertias,
    stable_min_distance,
    task_space_inertia,
)
from oac_drake.diagrams.controller_configs import DEFAULT_CONFIGS, resolve_controller
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.khatib_controller import (
    KhatibController,
    KhatibControllerConfig,
)

Q_HOME = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
FIRST = FirstParameters(
    influence_distance=0.08, gain=1.0e-5, min_distance=0.004, approach_damping=0.0
)


@pytest.fixture()
def rng():
    return np.random.default_rng(7)


def random_model(rng, n=7, m=3):
    """A random symmetric positive-definite M and a full-rank J."""
    a = rng.normal(size=(n, n))
    M = a @ a.T + n * np.eye(n)
    J = rng.normal(size=(m, n))
    return M, J


# The core: task-space inertia and the null space ----------------------------
def minimum_kinetic_energy(M, J, xdot):
    """The least kinetic energy 1/2 qdot^T M qdot with J qdot = xdot (null-space basis)."""
    particular = np.linalg.lstsq(J, xdot, rcond=None)[0]
    _, _, vt = np.linalg.svd(J)
    Z = vt[J.shape[0] :].T  # a basis of J's null space
    w = np.linalg.solve(Z.T @ M @ Z, -Z.T @ M @ particular)
    qdot = particular + Z @ w
    return 0.5 * qdot @ M @ qdot


def test_task_inertia_is_the_hessian_of_the_task_kinetic_energy(rng):
    M, J = random_model(rng)
    inertia = task_space_inertia(J, np.linalg.inv(M), 1e-9)
    h, m = 1e-3, J.shape[0]
    hessian = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            ei, ej = h * np.eye(m)[i], h * np.eye(m)[j]
            hessian[i, j] = (
                minimum_kinetic_energy(M, J, ei + ej)
                - minimum_kinetic_energy(M, J, ei - ej)
                - minimum_kinetic_energy(M, J, ej - ei)
                + minimum_kinetic_energy(M, J, -ei - ej)
            ) / (4 * h * h)
    np.testing.assert_allclose(inertia, hessian, rtol=1e-6, atol=1e-9)


def test_task_inertia_of_a_two_link_arm_matches_its_closed_form():
    # Planar 2R arm, point masses m1, m2 at the link ends, lengths l1, l2.
    m1, m2, l1, l2, q2 = 1.5, 0.8, 0.4, 0.3, 0.7
    c2 = np.cos(q2)
    M = np.array(
        [
            [
                (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2,
                m2 * l2**2 + m2 * l1 * l2 * c2,
            ],
            [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2],
        ]
    )
    q1 = 0.3
    J = np.array(
        [
            [-l1 * np.sin(q1) - l2 * np.sin(q1 + q2), -l2 * np.sin(q1 + q2)],
            [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l2 * np.cos(q1 + q2)],
        ]
    )
    # Square J: Lambda = J^-T M J^-1.
    J_inv = np.linalg.inv(J)
    expected = J_inv.T @ M @ J_inv
    np.testing.assert_allclose(task_space_inertia(J, np.linalg.inv(M), 1e-12), expected, rtol=1e-10)


def test_task_inertia_stays_bounded_at_a_singularity(rng):
    M, J = random_model(rng)
    J[2] = J[1]  # rank 2
    M_inv = np.linalg.inv(M)
    inertia = task_space_inertia(J, M_inv, 1e-4)
    assert np.isfinite(inertia).all()
    largest = np.linalg.eigvalsh(J @ M_inv @ J.T)[-1]
    assert np.linalg.eigvalsh(inertia)[-1] <= 1.0 / (1e-4 * largest) * (1 + 1e-9)


def test_null_space_torques_do_not_accelerate_the_end_effector(rng):
    M, J = random_model(rng)
    M_inv = np.linalg.inv(M)
    projector_t = null_space_torque_projector(J, M_inv, task_space_inertia(J, M_inv, 1e-12))
    np.testing.assert_allclose(J @ M_inv @ projector_t, 0.0, atol=1e-10)
    np.testing.assert_allclose(projector_t @ J.T, 0.0, atol=1e-10)  # task forces pass through
    np.testing.assert_allclose(projector_t @ projector_t, projector_t, atol=1e-10)


def test_operational_space_torque_gives_the_commanded_task_acceleration(rng):
    M, J = random_model(rng)
    M_inv = np.linalg.inv(M)
    inertia = task_space_inertia(J, M_inv, 1e-12)
    projector_t = null_space_torque_projector(J, M_inv, inertia)
    a, jdot_v, null, h = (
        rng.normal(size=3),
        rng.normal(size=3),
        rng.normal(size=7),
        rng.normal(size=7),
    )
    torque = operational_space_torque(J, inertia, projector_t, a, jdot_v, null, h)
    qdd = M_inv @ (torque - h)  # M qdd + h = T
    np.testing.assert_allclose(J @ qdd + jdot_v, a, atol=1e-10)


# The core: FIRST repulsion --------------------------------------------------
def test_first_force_is_the_negative_gradient_of_the_potential():
    rho = np.linspace(-0.03, 0.079, 60)  # below rho_min and inside the SOI too
    h = 1e-7
    gradient = (first_potential(rho + h, FIRST) - first_potential(rho - h, FIRST)) / (2 * h)
    np.testing.assert_allclose(
        first_repulsion(rho, np.zeros_like(rho), FIRST), -gradient, rtol=1e-6
    )


def test_first_force_in_space_is_along_the_normal():
    # rho(x) = |x - x_o| - r_o; F = -grad_x U = f u.
    center, soi = np.array([0.1, -0.2, 0.3]), 0.15
    u = np.array([0.1, 0.08, -0.07]) / np.linalg.norm([0.1, 0.08, -0.07])
    x = center + (soi + 0.02) * u  # rho = 2 cm

    def potential(p):
        return first_potential(np.array([np.linalg.norm(p - center) - soi]), FIRST)[0]

    h = 1e-7
    gradient = np.array(
        [(potential(x + h * e) - potential(x - h * e)) / (2 * h) for e in np.eye(3)]
    )
    rho = np.linalg.norm(x - center) - soi
    force = first_repulsion(np.array([rho]), np.zeros(1), FIRST)[0]
    np.testing.assert_allclose(-gradient, force * u, rtol=1e-6)


def test_first_force_is_zero_beyond_the_influence_distance_and_monotone():
    rho = np.linspace(-0.05, 0.2, 2001)
    force = first_repulsion(rho, np.zeros_like(rho), FIRST)
    assert np.all(force[rho >= FIRST.influence_distance] == 0.0)
    assert np.all(force[rho < FIRST.influence_distance] > 0.0)
    assert np.all(np.diff(force) <= 0.0)  # non-increasing in rho
    assert np.isfinite(force).all()
    # Continuous at rho_0: f -> 0 as rho -> rho_0.
    near = first_repulsion(np.array([FIRST.influence_distance - 1e-9]), np.zeros(1), FIRST)
    assert near[0] < 1e-6


def test_below_min_distance_the_force_continues_as_its_tangent():
    rho_min, h = FIRST.min_distance, 1e-9

    def f(rho):
        return first_repulsion(np.array([rho]), np.zeros(1), FIRST)[0]

    slope = (f(rho_min + 2 * h) - f(rho_min + h)) / h  # just above rho_min
    for depth in (0.001, 0.01, 0.05):
        np.testing.assert_allclose(f(rho_min - depth), f(rho_min) - slope * depth, rtol=1e-5)


def test_stable_min_distance_bounds_the_stiffness():
    period = 0.001
    rho_min = stable_min_distance(FIRST.gain, FIRST.influence_distance, period)
    h = 1e-7
    shape = FIRST._replace(min_distance=rho_min, approach_damping=0.0)
    for rho in (rho_min - 0.003, rho_min, rho_min + 0.002):
        stiffness = -(
            first_repulsion(np.array([rho + h]), np.zeros(1), shape)
            - first_repulsion(np.array([rho - h]), np.zeros(1), shape)
        )[0] / (2 * h)
        assert 0 < stiffness <= (0.1 / period) ** 2 * (1 + 1e-6)
    assert KhatibControllerConfig(period=period).repulsion.min_distance == rho_min


def test_approach_damping_acts_on_approach_only_and_fades_out():
    damped = FIRST._replace(approach_damping=10.0)
    rho = np.array([0.02, 0.02, 0.08, 0.1])
    rate = np.array([-0.1, 0.1, -0.1, -0.1])
    extra = first_repulsion(rho, rate, damped) - first_repulsion(rho, rate, FIRST)
    np.testing.assert_allclose(extra, [10.0 * 0.1 * (1 - 0.02 / 0.08), 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "field, value",
    [
        ("influence_distance", 0.0),
        ("min_distance", 0.1),
        ("gain", -1.0),
        ("approach_damping", np.nan),
    ],
)
def test_bad_first_parameters_are_refused(field, value):
    with pytest.raises(InvalidInputError, match=field.split("_")[0]):
        check_first(FIRST._replace(**{field: value}))


def test_one_row_repulsion_accelerates_its_point_by_f(rng):
    M, _ = random_model(rng)
    M_inv = np.linalg.inv(M)
    rows = rng.normal(size=(2, 7))
    inertias = row_inertias(rows, M_inv, 1e9)
    for i in range(2):
        torque = repulsion_torques(rows[i : i + 1], inertias[i : i + 1], np.array([3.0]))
        np.testing.assert_allclose(rows[i] @ M_inv @ torque, 3.0)
    # A row the joints can hardly move: lambda is capped, its torque vanishes with it.
    tiny = 1e-6 * rows[:1]
    assert row_inertias(tiny, M_inv, 5.0)[0] == 5.0
    np.testing.assert_allclose(
        repulsion_torques(tiny, np.array([5.0]), np.array([3.0])), 15.0 * tiny[0]
    )


def test_repulsion_torque_is_the_joint_gradient_of_the_potential(arm):
    # With unit inertia, j^T f = -dU(rho(q))/dq: the row is the gradient of g.
    points, _ = arm.chain_points_at(Q_HOME)
    middle = 0.5 * (points[3] + points[4])  # the forearm's middle, rho = 3 cm
    obstacles = ObstacleSet(np.array([middle + [0.0, 0.2, 0.0]]), soi_radii=np.array([0.17]))

    def rows_at(q):
        points, axes = arm.chain_points_at(q)
        return evaluate_constraints(
            points, axes, np.zeros(7), obstacles, 16, "closest", influence_distance=0.08
        ).active

    active = rows_at(Q_HOME)
    assert active.g.size >= 1 and 0.0 < active.g[0] < 0.08
    link = active.links[0]

    def potential(q):
        rows = rows_at(q)
        return float(first_potential(rows.g[rows.links == link][:1], FIRST).sum())

    h = 1e-6
    gradient = np.array(
        [(potential(Q_HOME + h * e) - potential(Q_HOME - h * e)) / (2 * h) for e in np.eye(7)]
    )
    force = first_repulsion(active.g[:1], np.zeros(1), FIRST)
    torque = repulsion_torques(active.jacobian[:1], np.ones(1), force)
    np.testing.assert_allclose(torque, -gradient, rtol=1e-4, atol=1e-9)


# The core: joint limits -----------------------------------------------------
LIMIT = FirstParameters(influence_distance=0.2, gain=3e-3, min_distance=0.03, approach_damping=0.0)


def test_joint_limit_repulsion_pushes_a_joint_off_its_nearer_limit_by_f(rng):
    M, _ = random_model(rng, n=3)
    M_inv = np.linalg.inv(M)
    limits = np.array([[-1.0, -1.0, -np.inf], [1.0, 1.0, np.inf]])
    q = np.array([-0.95, 0.0, 5.0])  # near the lower limit, mid-range, unlimited
    torque = joint_limit_torques(q, np.zeros(3), limits, M_inv, LIMIT)
    assert np.isfinite(torque).all() and torque[1] == 0.0 and torque[2] == 0.0
    f = first_repulsion(np.array([0.05]), np.zeros(1), LIMIT)[0]
    assert (M_inv @ torque)[0] == pytest.approx(f)  # joint 0 accelerated up by f
    upper = joint_limit_torques(-q, np.zeros(3), limits, M_inv, LIMIT)
    assert (M_inv @ upper)[0] == pytest.approx(-f)  # and down from the upper limit


# The system -----------------------------------------------------------------
class Harness:
    """One controller and its context, stepped by hand through its update event."""

    def __init__(self, arm, config=None):
        self.controller = KhatibController(arm, config)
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
        return (
            c.get_actuation_output_port().Eval(ctx).copy(),
            c.get_status_output_port().Eval(ctx).copy(),
        )


def hold_reference(arm, q):
    return np.concatenate([arm.chain_points_at(q)[0][-1], np.zeros(6)])


def test_at_rest_on_its_reference_the_torque_is_gravity_compensation(arm, shipped_arm):
    plant = shipped_arm[0]
    torque, status = Harness(arm).step(
        0.0, Q_HOME, np.zeros(7), hold_reference(arm, Q_HOME), ActiveConstraints.none(7)
    )
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q_HOME)
    np.testing.assert_allclose(torque, -plant.CalcGravityGeneralizedForces(context), atol=1e-6)
    assert status[0] == ControllerStatus.OK


def test_torques_are_clipped_to_the_effort_limits(arm):
    limits = tuple(np.full(7, 2.0))
    harness = Harness(arm, KhatibControllerConfig(effort_limits=limits))
    far = hold_reference(arm, Q_HOME)
    far[:3] += 0.3
    torque, _ = harness.step(0.0, Q_HOME, np.zeros(7), far, ActiveConstraints.none(7))
    assert np.all(np.abs(torque) <= 2.0 + 1e-12) and np.any(np.abs(torque) == 2.0)


def test_more_pairs_than_rows_is_overloaded_and_the_closest_repel(arm):
    points, _ = arm.chain_points_at(Q_HOME)
    middle = 0.5 * (points[3] + points[4])
    obstacles = ObstacleSet(np.array([middle + [0.0, 0.21, 0.0]]), soi_radii=np.array([0.2]))
    points, axes = arm.chain_points_at(Q_HOME)
    active = evaluate_constraints(
        points, axes, np.zeros(7), obstacles, 16, "closest", influence_distance=0.08
    ).active
    assert active.count >= 2
    harness = Harness(arm, KhatibControllerConfig(max_obstacle_rows=1))
    _, status = harness.step(0.0, Q_HOME, np.zeros(7), hold_reference(arm, Q_HOME), active)
    assert status[0] == ControllerStatus.OVERLOADED and status[1] == active.count
    step = harness.controller.last_step
    assert step is not None and step.forces.shape == (1,) and step.forces[0] > 0
    # The repulsion pushes the closest critical point away from the obstacle.
    assert active.jacobian[0] @ np.linalg.solve(
        _mass(arm, Q_HOME), step.repulsion_torque
    ) == pytest.approx(step.forces[0])


def test_projected_repulsion_does_not_accelerate_the_end_effector(arm):
    points, axes = arm.chain_points_at(Q_HOME)
    middle = 0.5 * (points[3] + points[4])
    obstacles = ObstacleSet(np.array([middle + [0.0, 0.2, 0.0]]), soi_radii=np.array([0.17]))
    active = evaluate_constraints(
        points, axes, np.zeros(7), obstacles, 16, "closest", influence_distance=0.08
    ).active
    harness = Harness(arm, KhatibControllerConfig(project_repulsion=True))
    harness.step(0.0, Q_HOME, np.zeros(7), hold_reference(arm, Q_HOME), active)
    step = harness.controller.last_step
    assert step is not None and np.abs(step.repulsion_torque).max() > 0.1
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, Q_HOME)
    J = arm.plant.CalcJacobianTranslationalVelocity(
        context,
        JacobianWrtVariable.kV,
        arm.tip_frame,
        np.zeros(3),
        arm.plant.world_frame(),
        arm.plant.world_frame(),
    )
    ee_acceleration = J @ np.linalg.solve(_mass(arm, Q_HOME), step.repulsion_torque)
    np.testing.assert_allclose(ee_acceleration, 0.0, atol=1e-8)


def _mass(arm, q):
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, q)
    return arm.plant.CalcMassMatrix(context)


def test_a_nan_velocity_latches_fault_and_holds_with_finite_torques(arm):
    harness = Harness(arm)
    reference = hold_reference(arm, Q_HOME)
    harness.step(0.0, Q_HOME, np.zeros(7), reference, ActiveConstraints.none(7))
    bad = np.zeros(7)
    bad[2] = np.nan
    torque, status = harness.step(0.001, Q_HOME, bad, reference, ActiveConstraints.none(7))
    assert status[0] == ControllerStatus.FAULT
    assert np.isfinite(torque).all() and np.all(np.abs(torque) <= arm.effort_limits())
    _, status = harness.step(0.002, Q_HOME, np.zeros(7), reference, ActiveConstraints.none(7))
    assert status[0] == ControllerStatus.FAULT  # latched


@pytest.mark.parametrize(
    "settings",
    [dict(task_kp=-1.0), dict(posture_kp=(1.0, 2.0)), dict(inertia_conditioning=0.0),
     dict(effort_limits=tuple(np.zeros(7))), dict(min_distance=0.5), dict(max_obstacle_rows=1.5)],
)  # fmt: skip
def test_bad_settings_are_refused(arm, settings):
    with pytest.raises(InvalidInputError):
        KhatibController(arm, KhatibControllerConfig(**settings))


def test_the_table_knows_khatib():
    assert isinstance(DEFAULT_CONFIGS["khatib"], KhatibControllerConfig)
    config = KhatibControllerConfig(repulsion_gain=2e-5)
    assert resolve_controller(config) == ("khatib", config)


def test_a_payload_scenario_uses_the_nominal_arm():
    import dataclasses

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram

    scenario = dataclasses.replace(load_scenario("elbow_sphere"), payload_mass=2.0)
    built = build_scenario_diagram(scenario, "khatib", monitors=False)
    controller = built.controller.systems["controller"]
    assert isinstance(controller, KhatibController)
    assert controller.plant is not built.plant


@pytest.mark.parametrize("name", ["elbow_sphere", "two_spheres", "moving_sphere"])
def test_closed_loop_keeps_out_of_the_soi_and_tracks(name):
    metrics = run_scenario(load_scenario(name), "khatib").metrics
    assert metrics["collisions"] == 0
    assert metrics["max_soi_penetration_m"] <= 0.001
    assert metrics["ee_rms_error_m"] <= 0.005
    assert metrics["ee_max_error_m"] <= 0.02
    # khatib knows no velocity limits: a joint past one is reported, not prevented.
    speeding = metrics["max_joint_speed_ratio"] > 1.0
    assert metrics["status"] == ("overspeed" if speeding else "ok")
