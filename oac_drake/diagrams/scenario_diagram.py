"""One builder: a scenario and a controller name in, a runnable diagram out."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Role
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, LogVectorOutput, Saturation

from oac_drake.diagrams.constraint_wiring import (
    add_constraint_system,
    connect_controller_inputs,
)
from oac_drake.diagrams.diffik_wiring import add_diffik_controller
from oac_drake.diagrams.potential_wiring import add_potential_controller
from oac_drake.diagrams.qp_wiring import add_qp_controller
from oac_drake.errors import InvalidInputError, ScenarioError
from oac_drake.model.arm import ArmKinematics, add_arm, arm_kinematics
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.adaptive_controller import (
    AdaptiveConfigurationController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.faults import NoisyMeasurement
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource, ObstacleSpec
from oac_drake.systems.trajectory_source import MinimumJerkTrajectorySource

#: Controllers the builder knows, with what each is.
CONTROLLERS = {
    "adaptive": "model-free adaptive configuration control with obstacle constraints",
    "none": "the same adaptive controller with obstacle constraints switched off",
    "qp": "OSQP quadratic program with second-order barriers on g, model-based torques",
    "diffik": "Drake's DifferentialInverseKinematicsSystem with its CollisionConstraint, "
    "tracked by inverse dynamics",
    "potential": "null-space repulsive velocities (Maciejewski and Klein 1985) on the same "
    "critical points, tracked by inverse dynamics",
}


@dataclass
class ControllerWiring:
    """What a controller factory gets to add and connect its systems.

    A factory ``f(wiring) -> (controller, constraint_system_or_None)`` adds its
    systems to ``builder`` (named), connects them to the ports below and to
    ``actuation_input_port``, and returns the controller, which must have a
    ``status`` output port ([code, count]), ``get_actuation_output_port()``,
    ``get_status_output_port()``, ``step_times_us()`` and ``redundancy``.
    """

    builder: DiagramBuilder
    plant: object
    arm: ArmKinematics
    scenario: Scenario
    state_port: object
    reference_port: object
    obstacles_port: object
    actuation_input_port: object
    options: dict


def _add_adaptive(wiring: ControllerWiring, with_constraints: bool = True):
    b, arm, scenario = wiring.builder, wiring.arm, wiring.scenario
    config = wiring.options.get("config") or AdaptiveControllerConfig(
        period=scenario.control_period
    )
    ctrl = b.AddNamedSystem("controller", AdaptiveConfigurationController(arm, config))
    connect_controller_inputs(wiring, ctrl)
    b.Connect(ctrl.get_actuation_output_port(), wiring.actuation_input_port)
    constraints = add_constraint_system(
        wiring,
        ctrl,
        max_rows=ctrl.redundancy,
        overload_policy=scenario.overload_policy,
        task_dimension=config.task_dimension,
        influence_distance=config.activation_zone,
        connect_rows=with_constraints,
    )
    return ctrl, constraints


def available_controllers() -> list[str]:
    """Controller names that can be built here, in :data:`CONTROLLERS` order."""
    factories = _factories()
    return [name for name in CONTROLLERS if name in factories]


def _factories() -> dict:
    factories = {
        "adaptive": _add_adaptive,
        "none": lambda wiring: _add_adaptive(wiring, with_constraints=False),
    }
    factories["qp"] = add_qp_controller
    factories["diffik"] = add_diffik_controller
    factories["potential"] = add_potential_controller
    return factories


@dataclass
class ScenarioDiagram:
    """The built diagram and the handles a caller needs to run and read it."""

    diagram: object
    plant: object
    scene_graph: object
    arm: ArmKinematics
    controller: object
    obstacle_source: ObstacleSource
    trajectory: MinimumJerkTrajectorySource
    loggers: dict
    scenario: Scenario
    controller_name: str

    def set_initial_state(self, root_context) -> None:
        """Puts the arm at the scenario's initial joint angles, at rest."""
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        q = np.zeros(self.arm.num_joints)
        q[self.arm.position_indices] = self.scenario.initial_positions
        self.plant.SetPositions(plant_context, self.arm.model_instance, q)
        self.plant.SetVelocities(
            plant_context, self.arm.model_instance, np.zeros(self.arm.num_joints)
        )


def obstacle_specs(scenario: Scenario) -> list[ObstacleSpec]:
    return [
        ObstacleSpec(
            center=o.center,
            soi_radius=o.soi_radius,
            physical_radius=o.radius,
            velocity=o.velocity,
            appear_time=o.appear_time,
            vanish_time=float("inf") if o.vanish_time is None else o.vanish_time,
        )
        for o in scenario.obstacles
    ]


def build_scenario_diagram(
    scenario: Scenario,
    controller: str = "adaptive",
    *,
    meshcat=None,
    controller_options: dict | None = None,
    log_period: float | None = None,
    monitors: bool = True,
) -> ScenarioDiagram:
    """Builds plant, obstacles, reference, constraint system and controller.

    Every system is named; the diagram exports ``state`` (the arm's state),
    ``actuation``, ``clearance`` (physical, per obstacle), ``min_soi_clearance``
    and ``controller_status``. Obstacles are drawn (and moved) in SceneGraph
    but exert no force. With ``meshcat`` given, the scene is drawn there, with
    the active constraints and the reference path over it (a
    "constraint_overlay", see :mod:`oac_drake.systems.meshcat_overlay`).

    Args:
        scenario: what to simulate.
        controller: one of :data:`CONTROLLERS`.
        meshcat: a ``pydrake.geometry.Meshcat`` or None.
        controller_options: keyword settings for the controller's factory
            (for "adaptive"/"none": ``config``, an AdaptiveControllerConfig;
            for "qp": ``config``, a QpControllerConfig).
        log_period: logging period; the control period if None.
        monitors: add the measuring systems (the SceneGraph clearance monitor
            and the signal loggers that :func:`oac_drake.simulation.run_scenario`
            reads). False builds only what a deployed loop has (plant,
            obstacles, reference, constraint module, controller): the
            ``clearance`` export and ``loggers`` are then absent.
    """
    if controller not in CONTROLLERS:
        raise InvalidInputError(
            f"unknown controller {controller!r}; choose one of {sorted(CONTROLLERS)}"
        )
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, scenario.time_step)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    instance, _ = add_arm(plant, scenario.arm_model, tip_frame=scenario.tip_frame, finalize=False)
    if scenario.payload_mass > 0:
        tip = plant.GetFrameByName(scenario.tip_frame, instance)
        payload = plant.AddRigidBody(
            "payload",
            instance,
            SpatialInertia.SolidSphereWithMass(scenario.payload_mass, 0.03),
        )
        plant.WeldFrames(tip, payload.body_frame(), RigidTransform())
    plant.Finalize()
    arm = arm_kinematics(plant, instance, scenario.tip_frame, scenario.arm_model or "oac_arm7")
    n = arm.num_joints
    if len(scenario.initial_positions) != n:
        raise InvalidInputError(
            f"scenario {scenario.name!r}: initial_positions has "
            f"{len(scenario.initial_positions)} values; the arm has {n} joints"
        )
    q0 = np.asarray(scenario.initial_positions, float)
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    outside = np.flatnonzero((q0 < lower) | (q0 > upper))
    if outside.size:
        i = int(outside[0])
        raise ScenarioError(
            f"scenario {scenario.name!r}: initial_positions[{i}] = {q0[i]} is outside "
            f"joint {i}'s limits [{lower[i]:.4g}, {upper[i]:.4g}]"
        )

    specs = obstacle_specs(scenario)
    obstacles = builder.AddNamedSystem("obstacles", ObstacleSource(specs))
    geometry = builder.AddNamedSystem(
        "obstacle_geometry",
        ObstacleGeometry(
            scene_graph, [s.physical_radius for s in specs], [s.soi_radius for s in specs]
        ),
    )
    builder.Connect(obstacles.get_obstacles_output_port(), geometry.get_obstacles_input_port())
    builder.Connect(
        geometry.get_geometry_pose_output_port(),
        scene_graph.get_source_pose_port(geometry.source_id),
    )

    start = arm.chain_points_at(scenario.initial_positions)[0][-1]
    trajectory = builder.AddNamedSystem(
        "ee_trajectory",
        MinimumJerkTrajectorySource(
            np.array([start, *scenario.waypoints]),
            scenario.durations,
            start_time=scenario.start_delay,
        ),
    )
    true_state_port = plant.get_state_output_port(instance)
    state_port, actuation_input = _add_faults(
        builder, scenario, arm, true_state_port, plant.get_actuation_input_port(instance)
    )
    wiring = ControllerWiring(
        builder=builder,
        plant=plant,
        arm=arm,
        scenario=scenario,
        state_port=state_port,
        reference_port=trajectory.get_ee_reference_output_port(),
        obstacles_port=obstacles.get_obstacles_output_port(),
        actuation_input_port=actuation_input,
        options=dict(controller_options or {}),
    )
    factories = _factories()
    if controller not in factories:
        raise InvalidInputError(f"controller {controller!r} is not available in this build")
    factory = factories[controller]
    ctrl, constraints = factory(wiring)

    arm_geometry = [
        gid
        for body_index in plant.GetBodyIndices(instance)
        for gid in plant.GetCollisionGeometriesForBody(plant.get_body(body_index))
    ]
    loggers = {}
    if monitors:
        monitor = builder.AddNamedSystem(
            "clearance_monitor", ClearanceMonitor(arm_geometry, len(specs))
        )
        builder.Connect(scene_graph.get_query_output_port(), monitor.get_query_object_input_port())
        builder.Connect(obstacles.get_obstacles_output_port(), monitor.get_obstacles_input_port())
        period = log_period or scenario.control_period
        reference_port = trajectory.get_ee_reference_output_port()
        loggers = {
            "state": LogVectorOutput(true_state_port, builder, period),
            "reference": LogVectorOutput(reference_port, builder, period),
            "actuation": LogVectorOutput(ctrl.get_actuation_output_port(), builder, period),
            "clearance": LogVectorOutput(monitor.get_clearance_output_port(), builder, period),
            "status": LogVectorOutput(ctrl.get_status_output_port(), builder, period),
        }
        for name, logger in loggers.items():
            logger.set_name(f"log_{name}")
        builder.ExportOutput(monitor.get_clearance_output_port(), "clearance")

    builder.ExportOutput(true_state_port, "state")
    builder.ExportOutput(ctrl.get_actuation_output_port(), "actuation")
    if constraints is not None:
        builder.ExportOutput(constraints.get_min_clearance_output_port(), "min_soi_clearance")
    builder.ExportOutput(ctrl.get_status_output_port(), "controller_status")

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        from oac_drake.systems.meshcat_overlay import add_overlay

        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
        # Critical points, their segments to the obstacles, the reference path.
        add_overlay(builder, meshcat, constraints, obstacles, trajectory)

    diagram = builder.Build()
    diagram.set_name(f"{scenario.name}_{controller}")
    _check_against_arm(scenario, arm, diagram, plant, scene_graph)
    return ScenarioDiagram(
        diagram,
        plant,
        scene_graph,
        arm,
        ctrl,
        obstacles,
        trajectory,
        loggers,
        scenario,
        controller,
    )


def _check_against_arm(scenario: Scenario, arm: ArmKinematics, diagram, plant, scene_graph):
    """Refuses waypoints out of reach and obstacles that overlap the fixed base.

    Raises:
        ScenarioError: naming the field, the value and what is allowed.
    """
    context = plant.CreateDefaultContext()
    points, _ = arm.chain_points(context)
    # Joint 1 turns about an axis through X_1, so X_2 stays put: the reach
    # is the chain's length from there.
    shoulder = points[1]
    reach = float(np.linalg.norm(np.diff(points[1:], axis=0), axis=1).sum())
    for i, waypoint in enumerate(scenario.waypoints):
        distance = float(np.linalg.norm(np.asarray(waypoint) - shoulder))
        if distance > reach:
            raise ScenarioError(
                f"scenario {scenario.name!r}: field 'waypoints[{i}]' = {waypoint} is "
                f"{distance:.3f} m from the shoulder; the arm reaches {reach:.3f} m"
            )
    if not scenario.obstacles:
        return
    root = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(root))
    fixed = {
        gid
        for body in plant.GetBodiesWeldedTo(plant.world_body())
        for gid in plant.GetCollisionGeometriesForBody(body)
    }
    for i, obstacle in enumerate(scenario.obstacles):
        for result in query.ComputeSignedDistanceToPoint(np.asarray(obstacle.center), 10.0):
            if result.id_G in fixed and result.distance < obstacle.radius:
                raise ScenarioError(
                    f"scenario {scenario.name!r}: field 'obstacles[{i}].center' = "
                    f"{obstacle.center} with radius {obstacle.radius} overlaps the arm's "
                    f"fixed base (clearance {result.distance - obstacle.radius:.3f} m); "
                    "obstacles must not intersect the base"
                )


def _add_faults(builder, scenario: Scenario, arm: ArmKinematics, state_port, actuation_port):
    """Inserts the scenario's injected faults; returns the ports controllers use.

    Controllers read the (noisy) measured state and drive the (delayed,
    saturated) actuation; metrics keep reading the plant's true state.
    """
    n = arm.num_joints
    if scenario.position_noise > 0 or scenario.velocity_noise > 0:
        noise = builder.AddNamedSystem(
            "measurement_noise",
            NoisyMeasurement(
                n,
                scenario.position_noise,
                scenario.velocity_noise,
                scenario.control_period,
                scenario.noise_seed,
            ),
        )
        builder.Connect(state_port, noise.get_state_input_port())
        state_port = noise.get_output_port()
    if scenario.torque_saturation:
        effort = arm.effort_limits()[np.argsort(arm.actuation_indices())]
        saturation = builder.AddNamedSystem("torque_saturation", Saturation(-effort, effort))
        builder.Connect(saturation.get_output_port(), actuation_port)
        actuation_port = saturation.get_input_port()
    if scenario.actuation_delay_steps > 0:
        delay = builder.AddNamedSystem(
            "actuation_delay",
            DiscreteTimeDelay(scenario.control_period, scenario.actuation_delay_steps, n),
        )
        builder.Connect(delay.get_output_port(), actuation_port)
        actuation_port = delay.get_input_port()
    return state_port, actuation_port
