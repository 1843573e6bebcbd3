"""Tests of the "diffik" controller: Drake's DifferentialInverseKinematicsSystem."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsSystem
from pydrake.systems.analysis import Simulator

import oac_drake.diagrams.scenario_diagram as sd
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.diagrams.diffik_collision import collision_distances, make_collision_model
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import ObstacleConfig, builtin_scenarios, load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.diffik_inputs import DiffIkInputs
from oac_drake.systems.diffik_sampler import DiffIkSampler
from oac_drake.systems.timed_pass_through import TimedPassThrough, combine_step_times_us

#: Capsule radii of oac_arm7's links 1-7 (oac_arm7.urdf).
CAPSULE_RADII = np.array([0.07, 0.07, 0.07, 0.07, 0.06, 0.05, 0.05])


def _segment_distance(point, a, b) -> float:
    ab = b - a
    s = np.clip(np.dot(point - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + s * ab)))


def test_elbow_sphere_closed_loop():
    """2.5 s of elbow_sphere: the elbow reaches the obstacle's SOI and stops there.

    Measured (Drake 1.51.1): no collision, min clearance 0.0500 m (the safety
    distance 0.05 m), ee error max 0.21 mm, RMS 0.13 mm, no failed solve.
    """
    result = run_scenario(load_scenario("elbow_sphere"), "diffik", duration=2.5)
    m = result.metrics
    built = result.built
    diffik = built.diagram.GetSubsystemByName("diffik")
    assert isinstance(diffik, DifferentialInverseKinematicsSystem)
    assert diffik.recipe().num_ingredients() == 4
    assert m["status"] == "ok"
    assert m["collisions"] == 0
    assert m["min_clearance_m"] > 0.05 - 0.002
    assert m["max_soi_penetration_m"] < 0.002
    assert m["ee_max_error_m"] < 0.002
    assert m["ee_rms_error_m"] < 0.001
    steps = built.controller.step_times_us()
    assert steps.size == pytest.approx(2500, abs=2)
    assert np.all(steps > 0) and np.all(np.isfinite(steps))
    assert np.all(built.controller.solve_times_us() <= steps + 1e-9)


def test_moving_obstacle_moves_in_checker_model():
    """The checker's obstacle body follows the scenario; its distance to a link changes."""
    scenario = load_scenario("moving_sphere")
    built = sd.build_scenario_diagram(scenario, "diffik")
    parts = built.controller.systems
    model, inputs = parts["collision_model"], parts["inputs"]
    horizon = DiffIkConfig().collision_horizon
    checker, plant = model.checker, model.plant
    obstacle = model.obstacle_bodies[0]
    link = model.arm.bodies[3]  # link4, the forearm past the elbow
    soi = scenario.obstacles[0].sphere_soi_radius
    margin = DiffIkConfig().influence_margin

    root = built.diagram.CreateDefaultContext()
    built.set_initial_state(root)
    inputs_context = inputs.GetMyContextFromRoot(root)
    checker_context = checker.MakeStandaloneModelContext()
    plant_context = plant.CreateDefaultContext()
    expected_velocity = np.array(scenario.obstacles[0].velocity)
    distances = []
    for t in (0.0, 1.0):
        root.SetTime(t)
        q = inputs.get_position_output_port().Eval(inputs_context)
        # The obstacle's joints hold the scenario's centre, predicted one horizon ahead.
        center = built.obstacle_source.centers_at(t)[0] + horizon * expected_velocity
        np.testing.assert_allclose(q[model.obstacle_position_indices[0]], center, atol=1e-12)
        plant.SetPositions(plant_context, q)
        body_position = plant.EvalBodyPoseInWorld(plant_context, obstacle).translation()
        np.testing.assert_allclose(body_position, center, atol=1e-12)
        # The checker's clearance between link4 and the obstacle, against geometry.
        clearance = checker.CalcContextRobotClearance(checker_context, q, 10.0)
        rows = [
            i
            for i in range(clearance.size())
            if int(clearance.robot_indices()[i]) == int(link.index())
            and int(clearance.other_indices()[i]) == int(obstacle.index())
        ]
        assert len(rows) == 1
        phi = clearance.distances()[rows[0]]
        points, _ = model.arm.chain_points(plant_context)
        axis_distance = _segment_distance(center, points[3], points[4])
        # Padded by minus the capsule radius: the centre line's distance to
        # the SOI, less the influence margin.
        assert phi == pytest.approx(axis_distance - soi - margin, abs=1e-6)
        distances.append(phi)
    # Moving at 0.25 m/s toward the arm: 0.25 m closer in y after 1 s, and nearer the link.
    assert distances[1] < distances[0] - 0.05


def test_absent_obstacle_is_parked():
    scenario = load_scenario("elbow_sphere").replace(
        obstacles=[
            ObstacleConfig(center=[0.3, 0.2, 0.75], radius=0.05, soi_radius=0.17, appear_time=0.5)
        ]
    )
    built = sd.build_scenario_diagram(scenario, "diffik")
    parts = built.controller.systems
    model, inputs = parts["collision_model"], parts["inputs"]
    root = built.diagram.CreateDefaultContext()
    built.set_initial_state(root)
    context = inputs.GetMyContextFromRoot(root)
    index = model.obstacle_position_indices[0]
    root.SetTime(0.2)
    np.testing.assert_allclose(
        inputs.get_position_output_port().Eval(context)[index], model.parked[0]
    )
    root.SetTime(0.7)
    np.testing.assert_allclose(
        inputs.get_position_output_port().Eval(context)[index], [0.3, 0.2, 0.75]
    )
    # The arm's entries are the measured joint angles.
    q = inputs.get_position_output_port().Eval(context)
    np.testing.assert_allclose(q[model.arm_position_indices], scenario.initial_positions)
    # Far away and present obstacles both give finite positions.
    assert np.all(np.isfinite(inputs.full_positions(np.full(7, np.nan), ObstacleSet.empty())))


@pytest.mark.parametrize("name", [n for n in builtin_scenarios() if load_scenario(n).obstacles])
def test_distances_and_paddings(name):
    """phi_s = -margin, influence 0; the thinnest capsule is the margin, so no inflation.

    Each (obstacle, link) pair is padded by margin - capsule radius.
    """
    scenario = load_scenario(name)
    model = make_collision_model(scenario)
    margin = DiffIkConfig().influence_margin
    d = model.distances
    assert d.safety == pytest.approx(-margin, abs=1e-15)
    assert d.influence == 0.0
    assert d.inflation == 0.0
    np.testing.assert_allclose(
        d.padding, np.broadcast_to(margin - CAPSULE_RADII, (len(scenario.obstacles), 7)), atol=1e-15
    )
    assert np.all(d.padding <= 0.0)
    # The checker applies the paddings, and the recipe holds the distances.
    for j, obstacle in enumerate(model.obstacle_bodies):
        for i, link in enumerate(model.arm.bodies):
            assert model.checker.GetPaddingBetween(link, obstacle) == pytest.approx(d.padding[j, i])
    assert collision_distances(scenario, CAPSULE_RADII).safety == pytest.approx(d.safety)


def test_thin_links_inflate_the_regions_so_no_padding_is_positive():
    scenario = load_scenario("elbow_sphere")
    radii = np.array([0.07, 0.02, 0.0, 0.0])
    d = collision_distances(scenario, radii, 0.05, shaped=[True, True, False, True])
    # The mesh link (radius 0, shaped) needs the full margin; the shapeless one is ignored.
    assert d.inflation == pytest.approx(0.05)
    np.testing.assert_allclose(d.padding, [[-0.07, -0.02, 0.0, 0.0]], atol=1e-15)
    d = collision_distances(scenario, radii, 0.05, shaped=[True, True, False, False])
    assert d.inflation == pytest.approx(0.03)
    np.testing.assert_allclose(d.padding, [[-0.05, 0.0, 0.0, 0.0]], atol=1e-15)


@pytest.mark.parametrize("margin", [0.0, -0.01, float("nan")])
def test_a_nonpositive_influence_margin_is_refused(margin):
    with pytest.raises(InvalidInputError, match="influence_margin"):
        collision_distances(load_scenario("elbow_sphere"), CAPSULE_RADII, margin)


def test_recipe_uses_scenario_distances():
    built = sd.build_scenario_diagram(load_scenario("crowded"), "diffik")
    diffik = built.controller.systems["diffik"]
    configs = [diffik.recipe().ingredient(i).GetConfig() for i in range(4)]
    collision = configs[3]
    assert collision.safety_distance == pytest.approx(-DiffIkConfig().influence_margin)
    assert collision.influence_distance == 0.0
    assert diffik.time_step() == pytest.approx(DiffIkConfig().collision_horizon)
    mask = configs[0].cartesian_axis_masks["oac_arm7::ee"]
    np.testing.assert_array_equal(mask, [0, 0, 0, 1, 1, 1])
    assert diffik.active_dof().count() == 7


def test_infeasible_qp_holds_the_arm():
    """crowded: obstacles appear inside the safety zone at t = 1 s, the QP is infeasible.

    Drake returns zero velocity; every step from then on reports SOLVER_FAILED,
    the torques stay finite and the arm stays where it was.
    """
    result = run_scenario(load_scenario("crowded"), "diffik", duration=1.2)
    times = result.series.times
    codes = result.status_codes
    assert result.metrics["status"] == "solver_failed"
    assert np.all(codes[times < 0.999] == ControllerStatus.OK)
    assert np.all(codes[times > 1.0015] == ControllerStatus.SOLVER_FAILED)
    assert np.all(np.isfinite(result.series.torques))
    assert result.metrics["collisions"] == 0
    # Held: the kinetic energy decays once the command is zero.
    energy = result.series.kinetic_energy
    assert energy[-1] < 0.05 * energy[(times > 0.99) & (times < 1.0)].max() + 1e-9


def test_step_times_add_tracking_to_its_period():
    period = 0.001
    total = combine_step_times_us(
        period,
        [0.0, 0.001, 0.002],
        [1000, 2000, 3000],
        [0.0, 0.0005, 0.001, 0.002, 0.0025],
        [10, 20, 30, 40, 50],
    )
    np.testing.assert_allclose(total, [1.03, 2.03, 3.09])


def test_simulator_reuse_is_finite():
    """The diagram can be simulated from a fresh context; the command stays finite."""
    built = sd.build_scenario_diagram(load_scenario("two_spheres"), "diffik")
    simulator = Simulator(built.diagram)
    built.set_initial_state(simulator.get_mutable_context())
    simulator.AdvanceTo(0.05)
    actuation = built.diagram.GetOutputPort("actuation").Eval(simulator.get_context())
    assert np.all(np.isfinite(actuation))
    status = built.diagram.GetOutputPort("controller_status").Eval(simulator.get_context())
    assert status[0] == ControllerStatus.OK


def test_sampler_faults_on_non_finite_inputs():
    sampler = DiffIkSampler(7, 0.001)
    context = sampler.CreateDefaultContext()
    state = np.zeros(14)
    for velocity, measured, code in (
        (np.full(7, 0.1), state, ControllerStatus.OK),
        (np.full(7, np.nan), state, ControllerStatus.FAULT),
        (np.full(7, 0.1), np.full(14, np.inf), ControllerStatus.FAULT),
    ):
        sampler.get_diffik_velocity_input_port().FixValue(context, velocity)
        sampler.get_state_input_port().FixValue(context, measured)
        values = sampler.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(values)
        command = sampler.get_commanded_velocity_output_port().Eval(context)
        status = sampler.get_status_output_port().Eval(context)
        assert status[0] == code
        expected = velocity if code == ControllerStatus.OK else np.zeros(7)
        np.testing.assert_array_equal(command, expected)
    assert status[1] == 2  # two faulted steps so far


def test_sampler_faults_on_a_non_finite_reference():
    """A NaN end-effector reference is a FAULT on the status port.

    As for the other controllers; not a silent zero velocity.
    """
    sampler = DiffIkSampler(7, 0.001)
    context = sampler.CreateDefaultContext()
    sampler.get_diffik_velocity_input_port().FixValue(context, np.full(7, 0.1))
    sampler.get_state_input_port().FixValue(context, np.zeros(14))
    for reference, code in ((np.zeros(9), ControllerStatus.OK), (np.full(9, np.nan), 3)):
        sampler.get_ee_reference_input_port().FixValue(context, reference)
        values = sampler.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(values)
        assert sampler.get_status_output_port().Eval(context)[0] == code
    np.testing.assert_array_equal(sampler.get_commanded_velocity_output_port().Eval(context), 0.0)


def _documented_ports(system_class) -> tuple[list[str], list[str]]:
    """(input, output) port names of the class docstring's ``.. pydrake_system::`` block."""
    lines = system_class.__doc__.split(".. pydrake_system::")[1].splitlines()
    ports = {"input_ports:": [], "output_ports:": []}
    current = None
    for line in (raw.strip() for raw in lines):
        if line in ports:
            current = ports[line]
        elif line.startswith("- ") and current is not None:
            current.append(line[2:].split()[0])
        elif line and current is not None and not line.startswith("name:"):
            break
    return ports["input_ports:"], ports["output_ports:"]


def _declared_ports(system) -> tuple[list[str], list[str]]:
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    return inputs, outputs


def test_docstring_port_blocks_match_the_declared_ports():
    built = sd.build_scenario_diagram(load_scenario("elbow_sphere"), "diffik")
    parts = built.controller.systems
    for key, cls in (
        ("inputs", DiffIkInputs),
        ("sampler", DiffIkSampler),
        ("timer", TimedPassThrough),
    ):
        assert isinstance(parts[key], cls)
        assert _documented_ports(cls) == _declared_ports(parts[key]), cls.__name__


@pytest.mark.parametrize("source", ["list", "scene"])
def test_a_covered_shape_is_placed_at_its_centre(source):
    # Shape j of the obstacle port (its covering spheres) is model obstacle j.
    scenario = load_scenario("table_and_bin").replace(obstacle_source=source)
    built = sd.build_scenario_diagram(scenario, "diffik", monitors=False)
    parts = built.controller.systems
    model, inputs = parts["collision_model"], parts["inputs"]
    root = built.diagram.CreateDefaultContext()
    built.set_initial_state(root)
    simulator = Simulator(built.diagram, root)
    simulator.Initialize()
    q = inputs.get_position_output_port().Eval(inputs.GetMyContextFromRoot(root))
    for j, obstacle in enumerate(scenario.obstacles):
        np.testing.assert_allclose(
            q[model.obstacle_position_indices[j]], obstacle.center, atol=1e-9
        )


def test_positions_from_remembered_sets_are_those_of_a_fresh_computation():
    """The last set's positions and the last shapes' grouping are kept; every answer as if new."""
    box = ObstacleConfig(kind="box", center=[0.3, -0.2, 0.6], size=[0.2, 0.1, 0.3], soi_margin=0.05)
    sphere = ObstacleConfig(center=[0.3, 0.2, 0.75], radius=0.05, soi_radius=0.17)
    scenario = load_scenario("elbow_sphere").replace(obstacles=[sphere, box])
    built = sd.build_scenario_diagram(scenario, "diffik")
    inputs = built.controller.systems["inputs"]
    covered = built.obstacle_source.obstacles_at(0.0)
    assert covered.grouped  # the box is several spheres
    lone = ObstacleSet([[0.1, 0.5, 0.9]], soi_radii=0.1, ids=[7], shape_ids=[0])
    unknown = ObstacleSet([[0.0, 0.0, 2.0]], soi_radii=0.1, shape_ids=[5])  # no model obstacle 5
    path = covered.moved_along(covered.centers + np.linspace(0.0, 0.1, 4)[:, None, None])
    sets = [covered, covered, *path, lone, unknown, covered, ObstacleSet.empty(), path[1]]
    rng = np.random.default_rng(3)
    for obstacles in sets:
        arm_q = rng.uniform(-1.0, 1.0, 7)
        got = inputs.full_positions(arm_q, obstacles)
        fresh = sd.build_scenario_diagram(scenario, "diffik").controller.systems["inputs"]
        np.testing.assert_array_equal(got, fresh.full_positions(arm_q, obstacles))
    # A joint without a finite value keeps the nominal posture's.
    arm_q[2] = np.nan
    got = inputs.full_positions(arm_q, covered)
    assert np.isfinite(got).all() and got[inputs._arm_idx[3]] == arm_q[3]
