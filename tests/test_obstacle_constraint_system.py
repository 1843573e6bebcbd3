"""ObstacleConstraintSystem in a diagram with the shipped arm, against the core."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from oac_drake.core.evaluation import ActiveConstraints, evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import add_arm, arm_kinematics
from oac_drake.scenarios.scenario import ObstacleConfig
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
from oac_drake.systems.obstacle_source import ObstacleSource

Q = np.array([0.3, 0.7, -0.4, -1.1, 0.5, 0.9, -0.2])
V = np.array([0.2, -0.3, 0.4, 0.5, -0.6, 0.1, 0.7])
MAX_ROWS = 4

SPECS = [
    ObstacleConfig(center=(0.25, 0.1, 0.55), soi_radius=0.25, radius=0.1),
    ObstacleConfig(center=(0.5, 0.0, 0.8), radius=0.3, soi_radius=0.3, velocity=(-0.2, 0.1, 0.05)),
    ObstacleConfig(center=(-0.5, 0.5, 1.2), radius=0.15, soi_radius=0.15),
    ObstacleConfig(
        center=(0.1, 0.3, 0.9), radius=0.2, soi_radius=0.2, appear_time=0.5, vanish_time=2.0
    ),
]


def _build(policy="closest", max_rows=MAX_ROWS, **kwargs):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, none = add_arm(plant, finalize=False)
    assert none is None
    plant.Finalize()
    arm = arm_kinematics(plant, instance)
    source = builder.AddSystem(ObstacleSource(SPECS))
    system = builder.AddSystem(
        ObstacleConstraintSystem(arm, max_rows=max_rows, overload_policy=policy, **kwargs)
    )
    builder.Connect(source.get_obstacles_output_port(), system.get_obstacles_input_port())
    builder.Connect(plant.get_state_output_port(instance), system.get_state_input_port())
    diagram = builder.Build()
    return diagram, plant, instance, arm, source, system


@pytest.fixture(scope="module")
def built():
    return _build()


def _outputs(system, context):
    values = system.get_constraint_values_output_port().Eval(context)
    active = system.get_active_constraints_output_port().Eval(context)
    clearance = system.get_min_clearance_output_port().Eval(context)
    return np.asarray(values), active, float(clearance[0])


def _direct(arm, plant_context, v, obstacles, policy="closest", max_rows=MAX_ROWS):
    X, axes = arm.chain_points(plant_context)
    return evaluate_constraints(X, axes, v, obstacles, max_rows, policy)


def _assert_same_active(active, expected):
    assert isinstance(active, ActiveConstraints)
    for name in ("error", "error_rate", "jacobian", "g", "points", "normals"):
        np.testing.assert_allclose(
            getattr(active, name), getattr(expected, name), rtol=0, atol=1e-12, err_msg=name
        )
    np.testing.assert_array_equal(active.links, expected.links)
    np.testing.assert_array_equal(active.obstacle_ids, expected.obstacle_ids)
    assert (active.count, active.overloaded, active.aborted) == (
        expected.count,
        expected.overloaded,
        expected.aborted,
    )


@pytest.mark.parametrize("time", [0.0, 0.7, 1.3, 2.5])
def test_outputs_agree_with_core_in_diagram(built, time):
    diagram, plant, instance, arm, source, system = built
    context = diagram.CreateDefaultContext()
    context.SetTime(time)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, instance, Q)
    plant.SetVelocities(plant_context, instance, V)
    system_context = system.GetMyContextFromRoot(context)
    values, active, clearance = _outputs(system, system_context)

    obstacles = source.obstacles_at(time)
    expected = _direct(arm, plant_context, V, obstacles)
    assert values.shape == (7, obstacles.count)
    np.testing.assert_allclose(values, expected.g, rtol=0, atol=1e-12)
    _assert_same_active(active, expected.active)
    np.testing.assert_allclose(clearance, expected.g.min(), rtol=0, atol=1e-12)
    # the state is non-trivial: some pairs are active and the arm moves
    assert active.count >= 1
    assert np.any(active.error_rate != 0.0)


def test_obstacles_appear_and_vanish_in_diagram(built):
    diagram, plant, instance, arm, source, system = built
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), instance, Q)
    system_context = system.GetMyContextFromRoot(context)
    shapes = {}
    for time in (0.0, 0.5, 1.9, 2.0):
        context.SetTime(time)
        shapes[time] = _outputs(system, system_context)[0].shape
    assert shapes == {0.0: (7, 3), 0.5: (7, 4), 1.9: (7, 4), 2.0: (7, 3)}


def test_moving_obstacle_error_rate_is_time_derivative_through_diagram(built):
    diagram, plant, instance, arm, source, system = built
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    system_context = system.GetMyContextFromRoot(context)
    t0, h = 0.2, 1e-6

    def evaluate(t):
        context.SetTime(t)
        plant.SetPositions(plant_context, instance, Q + V * (t - t0))
        plant.SetVelocities(plant_context, instance, V)
        values, active, _ = _outputs(system, system_context)
        return values.copy(), active

    plus, _ = evaluate(t0 + h)
    minus, _ = evaluate(t0 - h)
    _, active = evaluate(t0)
    assert 1 in active.obstacle_ids.tolist()  # the moving obstacle has an active row
    present = source.obstacles_at(t0).ids.tolist()
    for row in range(len(active.g)):
        link = int(active.links[row])
        column = present.index(int(active.obstacle_ids[row]))
        expected = -(plus[link, column] - minus[link, column]) / (2 * h)
        np.testing.assert_allclose(active.error_rate[row], expected, rtol=0, atol=1e-6)


def _standalone(system, q=Q, v=V):
    context = system.CreateDefaultContext()
    system.get_state_input_port().FixValue(context, np.concatenate([q, v]))
    return context


def test_obstacle_velocity_enters_error_rate(built):
    _, plant, instance, arm, _, system = built
    context = _standalone(system)
    centers = np.array([[0.25, 0.1, 0.55], [0.5, 0.0, 0.8]])
    w = np.array([[0.0, 0.0, 0.0], [-0.4, 0.3, 0.2]])
    port = system.get_obstacles_input_port()
    port.FixValue(context, ObstacleSet(centers, soi_radii=0.3))
    still = system.get_active_constraints_output_port().Eval(context)
    port.FixValue(context, ObstacleSet(centers, velocities=w, soi_radii=0.3))
    moving = system.get_active_constraints_output_port().Eval(context)
    np.testing.assert_array_equal(still.links, moving.links)
    np.testing.assert_array_equal(still.obstacle_ids, moving.obstacle_ids)
    assert 1 in moving.obstacle_ids.tolist()
    expected = still.error_rate + np.einsum("cd,cd->c", moving.normals, w[moving.obstacle_ids])
    np.testing.assert_allclose(moving.error_rate, expected, rtol=0, atol=1e-12)
    assert not np.allclose(moving.error_rate, still.error_rate)
    np.testing.assert_allclose(moving.jacobian, still.jacobian, atol=0)


def test_obstacles_added_and_removed_between_evaluations(built):
    _, plant, instance, arm, _, system = built
    context = _standalone(system)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, instance, Q)
    port = system.get_obstacles_input_port()
    sets = [
        ObstacleSet(np.array([[0.25, 0.1, 0.55]]), soi_radii=0.25, ids=[5]),
        ObstacleSet(
            np.array([[0.25, 0.1, 0.55], [0.5, 0.0, 0.8], [0.1, 0.3, 0.9]]),
            soi_radii=np.array([0.25, 0.3, 0.2]),
            ids=[5, 9, 2],
        ),
        ObstacleSet(np.array([[0.5, 0.0, 0.8]]), soi_radii=0.3, ids=[9]),
        ObstacleSet.empty(),
        ObstacleSet(np.array([[0.1, 0.3, 0.9]]), soi_radii=0.2, ids=[2]),
    ]
    for obstacles in sets:
        port.FixValue(context, obstacles)
        values, active, clearance = _outputs(system, context)
        expected = _direct(arm, plant_context, V, obstacles)
        assert values.shape == (7, obstacles.count)
        np.testing.assert_allclose(values, expected.g, rtol=0, atol=1e-12)
        _assert_same_active(active, expected.active)
        assert set(active.obstacle_ids.tolist()) <= set(obstacles.ids.tolist())
        if obstacles.count:
            np.testing.assert_allclose(clearance, expected.g.min(), atol=1e-12)
        else:
            assert clearance == np.inf


def test_state_changes_are_followed(built):
    _, plant, instance, arm, _, system = built
    context = _standalone(system)
    obstacles = ObstacleSet(np.array([[0.25, 0.1, 0.55], [0.5, 0.0, 0.8]]), soi_radii=0.3)
    system.get_obstacles_input_port().FixValue(context, obstacles)
    plant_context = plant.CreateDefaultContext()
    for q, v in [(Q, V), (np.zeros(7), np.ones(7)), (-Q, 2 * V)]:
        system.get_state_input_port().FixValue(context, np.concatenate([q, v]))
        plant.SetPositions(plant_context, instance, q)
        values, active, _ = _outputs(system, context)
        expected = _direct(arm, plant_context, v, obstacles)
        np.testing.assert_allclose(values, expected.g, rtol=0, atol=1e-12)
        _assert_same_active(active, expected.active)


def test_outputs_share_one_evaluation_per_state(built, monkeypatch):
    """The rows' port evaluates; the other three read it, and follow a new state."""
    _, _, _, _, _, system = built
    context = _standalone(system)
    obstacles = ObstacleSet(np.array([[0.25, 0.1, 0.55], [0.5, 0.0, 0.8]]), soi_radii=0.3)
    system.get_obstacles_input_port().FixValue(context, obstacles)
    calls = []
    evaluate = system._evaluate
    monkeypatch.setattr(system, "_evaluate", lambda c: calls.append(1) or evaluate(c))
    for q in (Q, Q + 0.05):
        system.get_state_input_port().FixValue(context, np.concatenate([q, V]))
        # The other outputs first, so that they, not the rows' port, start the evaluation.
        values = np.asarray(system.get_constraint_values_output_port().Eval(context))
        clearance = float(system.get_min_clearance_output_port().Eval(context)[0])
        points, axes = system.get_chain_kinematics_output_port().Eval(context)
        active = system.get_active_constraints_output_port().Eval(context)
        assert active.evaluation is not None
        assert active.chain[0] is points and active.chain[1] is axes
        assert clearance == pytest.approx(values.min(), abs=1e-12)
        assert active.g.size and np.isin(active.g, values).all()
    assert len(calls) == 2


def test_no_obstacles_gives_infinite_clearance_and_no_rows(built):
    _, _, _, _, _, system = built
    context = _standalone(system)
    system.get_obstacles_input_port().FixValue(context, ObstacleSet.empty())
    values, active, clearance = _outputs(system, context)
    assert values.shape == (7, 0)
    assert clearance == np.inf
    assert active.count == 0 and not active.overloaded and not active.aborted
    assert active.jacobian.shape == (0, 7)
    assert active.error.shape == (0,) and active.error_rate.shape == (0,)


@pytest.mark.parametrize("policy", ["abort", "closest"])
def test_overload_is_reported_and_capped(built, policy):
    _, plant, instance, arm, _, _ = built
    system = ObstacleConstraintSystem(arm, max_rows=1, overload_policy=policy)
    assert system.max_rows == 1 and system.overload_policy == policy
    context = _standalone(system)
    obstacles = ObstacleSet(
        np.array([[0.25, 0.1, 0.55], [0.5, 0.0, 0.8]]), soi_radii=0.4, ids=[3, 4]
    )
    system.get_obstacles_input_port().FixValue(context, obstacles)
    _, active, _ = _outputs(system, context)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, instance, Q)
    expected = _direct(arm, plant_context, V, obstacles, policy=policy, max_rows=1)
    _assert_same_active(active, expected.active)
    assert active.count > 1 and active.overloaded
    assert active.aborted == (policy == "abort")
    assert len(active.g) == 1
    # The system's kinematics is numpy's, the direct path Drake's: equal to rounding.
    np.testing.assert_allclose(
        active.g[0],
        expected.g[expected.active_set.links, expected.active_set.obstacles][0],
        rtol=0,
        atol=1e-12,
    )


def test_default_max_rows_is_n_minus_task_dimension(built):
    arm = built[3]
    assert ObstacleConstraintSystem(arm).max_rows == 4
    assert ObstacleConstraintSystem(arm, task_dimension=6).max_rows == 1
    assert ObstacleConstraintSystem(arm).overload_policy == "abort"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"overload_policy": "bogus"},
        {"max_rows": -1},
        {"task_dimension": 8},
        {"influence_distance": float("nan")},
        {"influence_distance": float("inf")},
    ],
)
def test_invalid_arguments_raise(built, kwargs):
    arm = built[3]
    with pytest.raises(InvalidInputError):
        ObstacleConstraintSystem(arm, **kwargs)


def test_invalid_policy_message_lists_policies(built):
    with pytest.raises(InvalidInputError, match="closest"):
        ObstacleConstraintSystem(built[3], overload_policy="nearest")


def test_positive_influence_distance_reports_approaching_pairs(built):
    _, _, _, arm, _, _ = built
    obstacles = ObstacleSet(np.array([[0.5, 0.0, 0.8]]), soi_radii=0.05)
    strict = ObstacleConstraintSystem(arm, max_rows=4)
    wide = ObstacleConstraintSystem(arm, max_rows=4, influence_distance=1.0)
    results = []
    for system in (strict, wide):
        context = _standalone(system)
        system.get_obstacles_input_port().FixValue(context, obstacles)
        results.append(_outputs(system, context))
    (values, strict_active, _), (_, wide_active, _) = results
    assert values.min() > 0.0  # nothing inside the SOI
    assert strict_active.count == 0
    assert wide_active.count >= 1
    assert np.all(wide_active.g < 1.0)


def test_jacobian_columns_are_in_chain_order_whatever_the_state_order(arm):
    """Column i of J_c is chain joint i even when the plant orders the state otherwise."""
    import dataclasses

    from harness import SystemHarness

    order = np.array([2, 0, 1, 3, 4, 6, 5])
    shuffled = dataclasses.replace(arm, position_indices=order, velocity_indices=order[::-1])
    state = np.zeros(14)
    state[order] = Q
    state[7 + order[::-1]] = V
    obstacles = ObstacleSource(SPECS).obstacles_at(0.0)
    system = ObstacleConstraintSystem(shuffled, max_rows=MAX_ROWS, overload_policy="closest")
    harness = SystemHarness(system, 0.001, state=state, obstacles=obstacles)
    active = harness.diagram.GetOutputPort("active_constraints").Eval(harness.context)
    X, axes = arm.chain_points_at(Q)
    expected = evaluate_constraints(X, axes, V, obstacles, MAX_ROWS, "closest").active
    assert active.count > 0
    _assert_same_active(active, expected)


def _centre_line_distance(points: np.ndarray, p: np.ndarray) -> float:
    """Distance from ``p`` to the chain's segments (the shipped arm's link volumes)."""
    a, b = points[:-1], points[1:]
    t = np.clip(np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
    return float(np.linalg.norm(a + t[:, None] * (b - a) - p, axis=1).min())


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_a_link_that_starts_inside_an_obstacle_is_said_once_a_run(kernels, monkeypatch, caplog):
    """Inside an obstacle itself (not only its SOI) at a run's start: one warning, its depth."""
    import logging

    from pydrake.common.value import Value
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.analysis import Simulator

    monkeypatch.setenv("OAC_DRAKE_KERNELS", kernels)
    _, arm = add_arm(MultibodyPlant(0.001))
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    points = arm.chain_points_at(q)[0]
    system = ObstacleConstraintSystem(arm, max_rows=4, influence_distance=0.03)

    def first_rows(center, radius):
        context = system.CreateDefaultContext()
        system.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
        obstacles = ObstacleSet(center[None], soi_radii=[0.15], physical_radii=[radius])
        system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
        simulator = Simulator(system, context)
        simulator.Initialize()
        simulator.AdvanceTo(0.005)  # the steps after the start say nothing again

    center = points[3] + [0.0, 0.1, 0.0]
    with caplog.at_level(logging.WARNING):
        first_rows(center, 0.5 * _centre_line_distance(points, center))  # inside the SOI only
    assert not caplog.records
    depth = 0.05 - _centre_line_distance(points, points[3] + [0.0, 0.03, 0.0])
    assert depth > 0.0
    with caplog.at_level(logging.WARNING):
        first_rows(points[3] + [0.0, 0.03, 0.0], 0.05)
    (message,) = [r.getMessage() for r in caplog.records]
    assert f"starts {1e3 * depth:.1f} mm inside obstacle 0" in message
    caplog.clear()
    with caplog.at_level(logging.WARNING):  # the same system's next run says it too
        first_rows(points[3] + [0.0, 0.03, 0.0], 0.05)
    assert len(caplog.records) == 1


def test_a_point_on_a_joint_by_projection_is_one_pair_on_both_paths(monkeypatch):
    """Obstacles square to both links at a joint (a planar pose): one pair each, not two.

    The projection puts the critical point within rounding of the first link's far end
    without clipping it there; the far-end rule then decided by the last bit, and the
    compiled and numpy paths counted 6 and 7 pairs where there are 4.
    """
    from pydrake.common.value import Value
    from pydrake.multibody.plant import MultibodyPlant

    from oac_drake.core.active_set import FAR_END_TOLERANCE
    from oac_drake.core.compiled import constraint_kernels

    assert constraint_kernels.FAR_END_TOLERANCE == FAR_END_TOLERANCE
    _, arm = add_arm(MultibodyPlant(0.001))
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])  # in the x-z plane
    points = arm.chain_points_at(q)[0]

    def counts(kernels, offset):
        monkeypatch.setenv("OAC_DRAKE_KERNELS", kernels)
        system = ObstacleConstraintSystem(arm, max_rows=2, influence_distance=0.09)
        context = system.CreateDefaultContext()
        system.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
        centers = points[2:5] + offset
        obstacles = ObstacleSet(
            centers, soi_radii=np.full(3, 0.15), physical_radii=np.full(3, 0.01)
        )
        system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
        rows = system.get_active_constraints_output_port().Eval(context)
        return rows.count, rows.violated

    square = [0.0, 0.12, 0.0]
    nudged = counts("numpy", [1e-7, 0.12, 1e-7])
    assert counts("numba", square) == counts("numpy", square) == nudged
