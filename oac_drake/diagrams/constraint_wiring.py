"""Wiring shared by the controller factories: inputs and the constraint system."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any, TypeVar

from oac_drake.core.extra_rows import RowSource
from oac_drake.core.self_collision_rows import SelfCollisionSettings
from oac_drake.diagrams.controller_wiring import AddedController, ControllerWiring
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.nominal import nominal_arm
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.arm_limit_sources import PRUNE_MARGIN
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

ConfigT = TypeVar("ConfigT", bound=Any)


def connect_controller_inputs(
    wiring: ControllerWiring, controller: ArmController, full_pose: bool = False
) -> None:
    """Feeds the controller the measured arm state and the end-effector reference.

    ``full_pose``: the pose reference (m = 6) when the scenario has one, else
    the position reference.
    """
    reference = wiring.ee_reference
    if full_pose and wiring.ee_pose_reference is not None:
        reference = wiring.ee_pose_reference
    wiring.builder.Connect(wiring.state, controller.get_state_input_port())
    wiring.builder.Connect(reference, controller.get_ee_reference_input_port())


def add_constraint_system(
    wiring: ControllerWiring,
    controller: ArmController,
    *,
    max_rows: int,
    overload_policy: str = "closest",
    influence_distance: float = 0.0,
    task_dimension: int = 3,
    connect_rows: bool = True,
    share_kinematics: bool = True,
    extra_rows: Sequence[RowSource] = (),
) -> ObstacleConstraintSystem:
    """Adds "obstacle_constraints" on the scenario's arm and obstacles.

    Its ``active_constraints`` feed the controller (unless ``connect_rows`` is
    False: the "none" baseline), and its ``chain_kinematics`` too when
    ``share_kinematics``, so that one kinematics pass per step serves both.
    ``extra_rows`` (joint limits, self-collision) join its active set.
    """
    b = wiring.builder
    constraints = wiring.add(
        "obstacle_constraints",
        ObstacleConstraintSystem(
            wiring.arm,
            max_rows=max_rows,
            overload_policy=overload_policy,
            task_dimension=task_dimension,
            influence_distance=influence_distance,
            prune_margin=PRUNE_MARGIN,
            extra_rows=extra_rows,
        ),
    )
    b.Connect(wiring.state, constraints.get_state_input_port())
    b.Connect(wiring.obstacles, constraints.get_obstacles_input_port())
    if share_kinematics:
        b.Connect(
            constraints.get_chain_kinematics_output_port(),
            controller.get_chain_kinematics_input_port(),
        )
    if connect_rows:
        b.Connect(
            constraints.get_active_constraints_output_port(),
            controller.get_active_constraints_input_port(),
        )
    return constraints


def payload_free_arm(wiring: ControllerWiring) -> ArmKinematics | None:
    """The scenario's arm without its payload, or None when it has none.

    A controller's model of the arm: the payload a scenario adds to the plant
    is unknown to every controller.
    """
    scenario = wiring.scenario
    if scenario.payload_mass > 0:
        return nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
    return None


def wire_model_based_controller(
    wiring: ControllerWiring,
    controller: ArmController,
    *,
    max_rows: int,
    influence_distance: float,
    full_pose: bool = False,
    extra_rows: Sequence[RowSource] = (),
    **reports,
) -> AddedController:
    """Connects a controller that evaluates its own model of the arm.

    Its constraint system reports every pair with g below
    ``influence_distance``, closest first, up to ``max_rows`` (policy
    "closest": such a controller never aborts), and shares no kinematics (the
    controller evaluates its model, which may lack the payload).

    Args:
        wiring: where the controller plugs in.
        controller: the controller, already added to the builder.
        max_rows: rows of its constraint system.
        influence_distance: [m] beyond the SOI boundary.
        full_pose: the controller tracks the scenario's full pose (m = 6).
        extra_rows: the arm's own constraint rows (self-collision) for its
            constraint system.
        reports: optional AddedController reports (``solve_times_us``, ...).
    """
    connect_controller_inputs(wiring, controller, full_pose)
    actuation = controller.GetOutputPort("actuation")
    wiring.builder.Connect(actuation, wiring.actuation)
    constraints = add_constraint_system(
        wiring,
        controller,
        max_rows=max_rows,
        influence_distance=influence_distance,
        share_kinematics=False,
        extra_rows=extra_rows,
    )
    return AddedController(
        actuation=actuation,
        status=controller.get_status_output_port(),
        redundancy=controller.redundancy,
        step_times_us=controller.step_times_us,
        constraints=constraints,
        systems={"controller": controller, "obstacle_constraints": constraints},
        **reports,
    )


def with_arm_limit_rows(config: ConfigT, scenario: Scenario) -> ConfigT:
    """``config`` with the arm-limit rows its scenario asks for turned on.

    A scenario's ``arm_limit_rows`` adds rows to a controller's own settings
    and never removes any: ``joint_limits`` sets ``joint_limit_constraints``
    (where the config has it), ``self_collision`` gives a config without
    self-collision rows the default :class:`SelfCollisionSettings`.
    """
    changes: dict = {}
    if "joint_limits" in scenario.arm_limit_rows and hasattr(config, "joint_limit_constraints"):
        changes["joint_limit_constraints"] = True
    if "self_collision" in scenario.arm_limit_rows and config.self_collision is None:
        changes["self_collision"] = SelfCollisionSettings()
    return replace(config, **changes) if changes else config
