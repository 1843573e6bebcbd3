"""Adds the adaptive configuration controller (controller names "adaptive" and "none")."""

from __future__ import annotations

from oac_drake.diagrams.constraint_wiring import (
    add_constraint_system,
    connect_controller_inputs,
    payload_free_arm,
    with_arm_limit_rows,
)
from oac_drake.diagrams.controller_wiring import (
    AddedController,
    ControllerWiring,
    with_scenario_period,
    with_scenario_task,
)
from oac_drake.systems.adaptive_controller import (
    AdaptiveController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.arm_limit_sources import adaptive_arm_limit_sources


def add_adaptive_controller(
    wiring: ControllerWiring, config: AdaptiveControllerConfig
) -> AddedController:
    """Adds "obstacle_constraints" and the adaptive "controller" and connects them.

    The constraint system has r = n - m rows and the scenario's overload
    policy, and the arm's joint-limit and self-collision rows that the config
    and the scenario ask for (none for the "none" baseline, blind to every
    row); it shares its chain kinematics with the controller. With
    ``config.obstacle_constraints`` False its rows are left unconnected: the
    controller is blind to the obstacles (the "none" baseline), and the
    constraint system only measures.

    Args:
        wiring: where the controller plugs in.
        config: its settings; a period of None is the scenario's.

    Returns:
        The controller's ports and handles; ``systems["controller"]`` is the
        AdaptiveController.

    Raises:
        InvalidInputError: the config's period is not the scenario's, or a
            setting is invalid for the arm.
    """
    b = wiring.builder
    config = with_scenario_task(with_scenario_period(config, wiring.scenario), wiring.scenario)
    # The default gains are derived from the arm alone: the payload is unknown.
    nominal = payload_free_arm(wiring)
    if config.obstacle_constraints:  # the "none" baseline is blind to every row
        config = with_arm_limit_rows(config, wiring.scenario)
    ctrl = wiring.add("controller", AdaptiveController(wiring.arm, config, nominal))
    connect_controller_inputs(wiring, ctrl, full_pose=config.task_dimension == 6)
    b.Connect(ctrl.get_actuation_output_port(), wiring.actuation)
    constraints = add_constraint_system(
        wiring,
        ctrl,
        max_rows=ctrl.redundancy,
        overload_policy=wiring.scenario.overload_policy,
        task_dimension=wiring.scenario.task_dimension,
        influence_distance=ctrl.activation_zone,
        connect_rows=config.obstacle_constraints,
        extra_rows=adaptive_arm_limit_sources(config, wiring.arm, wiring.scene_graph, nominal),
    )
    return AddedController(
        actuation=ctrl.get_actuation_output_port(),
        status=ctrl.get_status_output_port(),
        redundancy=ctrl.redundancy,
        step_times_us=ctrl.step_times_us,
        constraints=constraints,
        systems={"controller": ctrl, "obstacle_constraints": constraints},
    )
