"""One builder: a scenario and a controller name in, a runnable diagram out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.geometry import Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    LogVectorOutput,
    MatrixGain,
)

from oac_drake.core.rotations import rotation_vector
from oac_drake.diagrams.camera_wiring import add_camera_obstacles
from oac_drake.diagrams.controller_configs import (
    ControllerConfig,
    add_controller,
    resolve_controller,
)
from oac_drake.diagrams.controller_wiring import AddedController, ControllerWiring
from oac_drake.diagrams.fault_wiring import add_faults, fill_actuation_delay
from oac_drake.diagrams.scenario_warnings import (
    warn_if_gravity_exceeds_effort,
    warn_if_obstacle_overlaps_arm,
    warn_if_position_only,
)
from oac_drake.errors import InvalidInputError, ScenarioError, excerpt
from oac_drake.model.arm import ArmKinematics, add_arm, arm_kinematics
from oac_drake.model.arm_geometry import arm_geometry_ids
from oac_drake.model.link_volumes import attach_link_volumes
from oac_drake.model.self_pairs import self_collision_geometry_pairs
from oac_drake.scenarios.obstacle_config import CameraConfig
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.faults import NoisyMeasurement
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.scene_graph_obstacles import (
    SceneGraphObstacles,
    proximity_geometry_except,
)
from oac_drake.systems.self_clearance_monitor import SelfClearanceMonitor
from oac_drake.systems.trajectory_source import (
    MinimumJerkReference,
    MinimumJerkTrajectorySource,
)


@dataclass
class ScenarioDiagram:
    """The built diagram and the handles a caller needs to run and read it.

    ``controller`` is what the controller's add function returned: its ports,
    step times, optional solver reports and the systems it added.
    ``obstacles`` is the ObstacleSet port the controllers read.
    ``trajectory`` is the reference, its ``system`` Drake's TrajectorySource.
    ``clearance_monitor`` and ``self_clearance_monitor`` are the measuring
    systems (None without monitors).
    """

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ArmKinematics
    controller: AddedController
    obstacle_source: ObstacleSource
    trajectory: MinimumJerkReference | MinimumJerkTrajectorySource
    loggers: dict
    scenario: Scenario
    controller_name: str
    obstacles: OutputPort
    clearance_monitor: ClearanceMonitor | None = None
    self_clearance_monitor: SelfClearanceMonitor | None = None

    def set_initial_state(self, root_context) -> None:
        """Puts the arm at the scenario's initial joint angles, at rest."""
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        q = np.zeros(self.arm.num_joints)
        q[self.arm.position_indices] = self.scenario.initial_positions
        instance = self.arm.model_instance
        self.plant.SetPositions(plant_context, instance, q)  # type: ignore[arg-type]  # pydrake stub
        rest = np.zeros(self.arm.num_joints)
        self.plant.SetVelocities(plant_context, instance, rest)  # type: ignore[arg-type]  # pydrake stub

    def fill_actuation_delay(self, root_context) -> None:
        """:func:`~oac_drake.diagrams.fault_wiring.fill_actuation_delay` of this diagram.

        Call after ``Simulator.Initialize``: the delay, if the scenario has
        one, then holds the controller's start torque instead of zeros.
        """
        fill_actuation_delay(self.diagram, root_context)


def _tip_rotation_vector(arm: ArmKinematics, q: np.ndarray) -> np.ndarray:
    """The world rotation vector of the tip frame at joint angles q (chain order)."""
    context = arm.plant.CreateDefaultContext()
    positions = np.zeros(arm.num_joints)
    positions[arm.position_indices] = q
    arm.plant.SetPositions(context, arm.model_instance, positions)  # type: ignore[arg-type]  # pydrake stub
    return rotation_vector(np.asarray(arm.tip_frame.CalcRotationMatrixInWorld(context).matrix()))


def build_scenario_diagram(
    scenario: Scenario,
    controller: str | ControllerConfig = "adaptive",
    *,
    meshcat=None,
    log_period: float | None = None,
    monitors: bool = True,
    log_clearance: bool = False,
    obstacle_geometry: bool | None = None,
) -> ScenarioDiagram:
    """Builds plant, obstacles, reference, constraint system and controller.

    Every system is named; the diagram exports ``state`` (the arm's state),
    ``actuation``, ``clearance`` (physical, per obstacle), ``min_soi_clearance``
    and ``controller_status``. Obstacles are moved in SceneGraph (see
    ``obstacle_geometry``) but exert no force. With ``meshcat`` given, the
    scene is drawn there, with the active constraints and the reference path
    over it (a "constraint_overlay", see :mod:`oac_drake.systems.meshcat_overlay`).

    Args:
        scenario: what to simulate.
        controller: a name of
            :data:`~oac_drake.diagrams.controller_configs.DEFAULT_CONFIGS`
            (its default config), or a config of one of those controllers; a
            config period of None is the scenario's control period.
        meshcat: a ``pydrake.geometry.Meshcat`` or None.
        log_period: logging period; the plant's time step if None (the
            metrics then do not depend on how often the controller runs).
        monitors: add the measuring systems (the SceneGraph clearance
            monitors and the signal loggers that
            :func:`oac_drake.simulation.run_scenario` reads). False builds
            only what a deployed loop has (plant, obstacles, reference,
            constraint module, controller): the ``clearance`` export and
            ``loggers`` are then absent.
        log_clearance: also log the monitors' outputs every sample
            ("clearance", "self_clearance"). Without it nothing evaluates
            them during the run, and ``run_scenario`` measures the clearance
            afterwards (:mod:`oac_drake.measured_clearance`).
        obstacle_geometry: register the obstacles' shapes with SceneGraph.
            None: when something reads them there (Meshcat, a camera or
            scene source, a shape other than a sphere), since otherwise their
            poses would cost a Python call every step for nothing. False
            with such a reader is refused.

    Raises:
        InvalidInputError: an unknown controller, a config period other
            than the scenario's, or a scenario that does not fit the arm.
    """
    controller_name, config = resolve_controller(controller)
    if not isinstance(scenario, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario; got {excerpt(scenario)}")
    scenario = scenario.checked()
    warn_if_position_only(scenario, controller_name, config)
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
    arm = attach_link_volumes(arm, "auto", scenario.arm_model, None, scenario.tip_frame, None)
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
    warn_if_gravity_exceeds_effort(scenario, arm, q0)

    specs = scenario.obstacles
    obstacles = ObstacleSource(specs)
    # Fixed obstacles as an ObstacleSource, not a ConstantValueSource (docs/design.md).
    builder.AddNamedSystem("obstacles", obstacles)
    obstacles_port = obstacles.get_obstacles_output_port()
    # Only these read the obstacles' shapes from SceneGraph: a sphere is
    # measured from its centre, and the plant's contact query filters them.
    readers = [
        reason
        for reason, reads in (
            ("Meshcat", meshcat is not None),
            (f"the {scenario.obstacle_source} source", scenario.obstacle_source != "list"),
            ("a non-sphere obstacle", any(spec.kind != "sphere" for spec in specs)),
        )
        if reads
    ]
    if obstacle_geometry is None:
        obstacle_geometry = bool(readers)
    elif not obstacle_geometry and readers:
        raise InvalidInputError(
            f"scenario {scenario.name!r}: obstacle_geometry=False, but {readers[0]} reads "
            "the obstacles from SceneGraph; leave it None or True"
        )
    geometry = None
    if obstacle_geometry:
        geometry = ObstacleGeometry(
            scene_graph, obstacles=specs, sphere_offsets=obstacles.sphere_offsets
        )
        builder.AddNamedSystem("obstacle_geometry", geometry)
        builder.Connect(obstacles_port, geometry.get_obstacles_input_port())
        builder.Connect(
            geometry.get_geometry_pose_output_port(),
            scene_graph.get_source_pose_port(geometry.source_id),
        )

    start = arm.chain_points_at(scenario.initial_positions)[0][-1]
    orientations = None
    if scenario.orientations is not None:  # the full pose, from the initial orientation
        orientations = np.array([_tip_rotation_vector(arm, q0), *scenario.orientations])
    positions = np.array([start, *scenario.waypoints])
    trajectory: MinimumJerkReference | MinimumJerkTrajectorySource
    if orientations is None:  # a polynomial: Drake's TrajectorySource emits it
        trajectory = MinimumJerkReference(
            positions, scenario.durations, start_time=scenario.start_delay
        )
        builder.AddNamedSystem("ee_trajectory", trajectory.system)
    else:  # rotation vectors along the shortest rotation: not a polynomial
        trajectory = MinimumJerkTrajectorySource(
            positions, scenario.durations, orientations, start_time=scenario.start_delay
        )
        builder.AddNamedSystem("ee_trajectory", trajectory)
    position_reference = pose_reference = trajectory.get_ee_reference_output_port()
    if orientations is not None:
        # [p; rv; v; w; a; alpha] -> [p; v; a], for the controllers of the position only.
        select = np.zeros((9, 18))
        select[np.arange(9), [0, 1, 2, 6, 7, 8, 12, 13, 14]] = 1.0
        selector = builder.AddNamedSystem("ee_position_reference", MatrixGain(select))  # type: ignore[arg-type]  # pydrake stub
        builder.Connect(pose_reference, selector.get_input_port())
        position_reference = selector.get_output_port()
    true_state_port = plant.get_state_output_port(instance)
    state_port, actuation_input = add_faults(
        builder, scenario, arm, true_state_port, plant.get_actuation_input_port(instance)
    )
    arm_geometry = arm_geometry_ids(arm)
    controller_obstacles = obstacles_port
    if scenario.obstacle_source == "camera" and not isinstance(config, DiffIkConfig):
        # Only the camera's view reaches the controller; DiffIK keeps its
        # own collision model of the scene's shapes.
        camera = cast(CameraConfig, scenario.camera)
        controller_obstacles = add_camera_obstacles(
            builder, scene_graph, arm, camera, state_port
        ).get_obstacles_output_port()
    if scenario.obstacle_source == "scene":
        controller_obstacles = _add_scene_obstacles(
            builder, scene_graph, scenario, geometry, arm, controller_obstacles
        )
    wiring = ControllerWiring(
        builder=builder,
        plant=plant,
        arm=arm,
        scenario=scenario,
        state=state_port,
        ee_reference=position_reference,
        obstacles=controller_obstacles,
        actuation=actuation_input,
        scene_graph=scene_graph,
        ee_pose_reference=None if orientations is None else pose_reference,
        # Finite by construction: the plant's state, or it plus Gaussian noise.
        state_is_finite=isinstance(state_port.get_system(), (MultibodyPlant, NoisyMeasurement)),
    )
    added = add_controller(wiring, config)
    constraints = added.constraints

    loggers = {}
    shape_ids = [None] * len(specs) if geometry is None else geometry.geometry_ids
    monitor: ClearanceMonitor | None = None
    self_monitor: SelfClearanceMonitor | None = None
    if monitors:
        monitor = ClearanceMonitor(
            arm_geometry,
            len(specs),
            obstacle_geometry_ids=[
                None if spec.kind == "sphere" else gid for spec, gid in zip(specs, shape_ids)
            ],
        )
        builder.AddNamedSystem("clearance_monitor", monitor)
        builder.Connect(scene_graph.get_query_output_port(), monitor.get_query_object_input_port())
        builder.Connect(obstacles_port, monitor.get_obstacles_input_port())
        self_monitor = SelfClearanceMonitor(self_collision_geometry_pairs(arm))
        builder.AddNamedSystem("self_clearance_monitor", self_monitor)
        builder.Connect(
            scene_graph.get_query_output_port(), self_monitor.get_query_object_input_port()
        )
        period = log_period or scenario.time_step
        reference_port = trajectory.get_ee_reference_output_port()
        loggers = {
            "state": LogVectorOutput(true_state_port, builder, period),
            "reference": LogVectorOutput(reference_port, builder, period),
            "actuation": LogVectorOutput(added.actuation, builder, period),
            "status": LogVectorOutput(added.status, builder, period),
        }
        if log_clearance:
            loggers["clearance"] = LogVectorOutput(
                monitor.get_clearance_output_port(), builder, period
            )
            loggers["self_clearance"] = LogVectorOutput(
                self_monitor.get_self_clearance_output_port(), builder, period
            )
        for name, logger in loggers.items():
            logger.set_name(f"log_{name}")
        builder.ExportOutput(monitor.get_clearance_output_port(), "clearance")

    builder.ExportOutput(true_state_port, "state")
    builder.ExportOutput(added.actuation, "actuation")
    if constraints is not None:
        builder.ExportOutput(constraints.get_min_clearance_output_port(), "min_soi_clearance")
    builder.ExportOutput(added.status, "controller_status")

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        from oac_drake.systems.meshcat_overlay import add_overlay

        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
        # Critical points, their segments to the obstacles, the reference path.
        add_overlay(builder, meshcat, constraints, obstacles_port, trajectory)

    diagram = builder.Build()
    diagram.set_name(f"{scenario.name}_{controller_name}")
    _check_against_arm(scenario, arm, diagram, plant, scene_graph)
    warn_if_obstacle_overlaps_arm(scenario, arm, diagram, scene_graph, geometry)
    return ScenarioDiagram(
        diagram,
        plant,
        scene_graph,
        arm,
        added,
        obstacles,
        trajectory,
        loggers,
        scenario,
        controller_name,
        obstacles_port,
        monitor,
        self_monitor,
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

    def clearance(point: np.ndarray, radius: float) -> float:
        found = query.ComputeSignedDistanceToPoint(point, np.inf)
        return min((r.distance for r in found if r.id_G in fixed), default=np.inf) - radius

    for i, obstacle in enumerate(scenario.obstacles):
        # Over its whole path in the run, not only where it starts.
        hit = obstacle.first_overlap(
            lambda p, r=obstacle.physical_radius: clearance(p, r), scenario.duration
        )
        if hit is None:
            continue
        t, gap = hit
        first, last = obstacle.lifetime(scenario.duration) or (t, t)
        where, r = f"scenario {scenario.name!r}: field 'obstacles[{i}]", obstacle.physical_radius
        if t == first:
            raise ScenarioError(
                f"{where}.center' = {obstacle.center} with radius {r} overlaps the arm's fixed "
                f"base (clearance {gap:.3f} m); obstacles must not intersect the base"
            )
        raise ScenarioError(
            f"{where}.velocity' = {obstacle.velocity} moves it (radius {r}, centre "
            f"{obstacle.center} at t = {first:g} s) into the arm's fixed base: at t = {t:.3f} s "
            f"its centre is at {np.round(obstacle.center_at(t), 3).tolist()} "
            f"(clearance {gap:.3f} m); "
            f"obstacles must not intersect the base while they exist ({first:g} to {last:g} s)"
        )


def _add_scene_obstacles(
    builder, scene_graph, scenario: Scenario, geometry, arm: ArmKinematics, listed
):
    """SceneGraphObstacles over every proximity geometry but the arm's; returns its output.

    A scenario shape keeps its SOI margin (a sphere's ``soi_radius - radius``);
    other geometry gets 0.1 m. A scene with no such geometry (free space)
    keeps the scenario's own obstacle port ``listed``, whose set is empty.
    """
    named = proximity_geometry_except(scene_graph, arm_geometry_ids(arm))
    if not named:
        return listed
    margins_of = {
        gid: (o.shape_soi_margin if o.kind != "sphere" else o.sphere_soi_radius - o.physical_radius)
        for gid, o in zip(geometry.geometry_ids, scenario.obstacles)
    }
    margins = [margins_of.get(gid, 0.1) for gid in named]
    cover_of = {gid: o.cover_margin for gid, o in zip(geometry.geometry_ids, scenario.obstacles)}
    cover_margin = min(cover_of.values(), default=0.01)
    scene = SceneGraphObstacles(
        scene_graph, named, scenario.control_period, margins, cover_margin, arm=arm
    )
    builder.AddNamedSystem("scene_graph_obstacles", scene)
    builder.Connect(scene_graph.get_query_output_port(), scene.get_query_object_input_port())
    return scene.get_obstacles_output_port()
