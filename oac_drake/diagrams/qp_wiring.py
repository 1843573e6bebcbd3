"""Adds the OSQP controller to a scenario diagram (controller name "qp")."""

from __future__ import annotations

from oac_drake.diagrams.constraint_wiring import add_constraint_system, connect_controller_inputs
from oac_drake.diagrams.controller_wiring import (
    AddedController,
    ControllerWiring,
    with_scenario_period,
)
from oac_drake.model.arm import nominal_arm
from oac_drake.systems.qp_controller import QpController, QpControllerConfig


def add_qp_controller(wiring: ControllerWiring, config: QpControllerConfig) -> AddedController:
    """Adds "obstacle_constraints" and the QP "controller" and connects them.

    The constraint system reports every pair with g below the configured
    influence distance, closest first, up to ``max_obstacle_rows`` (policy
    "closest": the QP never aborts).

    Args:
        wiring: where the controller plugs in.
        config: its settings; a period of None is the scenario's.

    Returns:
        The controller's ports and handles; ``systems["controller"]`` is the
        QpController.

    Raises:
        InvalidInputError: the config's period is not the scenario's, or a
            setting is invalid.
    """
    b, scenario = wiring.builder, wiring.scenario
    config = with_scenario_period(config, scenario)
    model = (
        nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
        if scenario.payload_mass > 0
        else wiring.arm
    )
    ctrl = wiring.add("controller", QpController(model, config))
    connect_controller_inputs(wiring, ctrl)
    b.Connect(ctrl.get_actuation_output_port(), wiring.actuation)
    # The QP computes its own kinematics (on its nominal model when the
    # scenario has a payload): no shared chain.
    constraints = add_constraint_system(
        wiring,
        ctrl,
        max_rows=config.max_obstacle_rows,
        influence_distance=config.influence_distance,
        share_kinematics=False,
    )
    return AddedController(
        actuation=ctrl.get_actuation_output_port(),
        status=ctrl.get_status_output_port(),
        redundancy=ctrl.redundancy,
        step_times_us=ctrl.step_times_us,
        constraints=constraints,
        solve_times_us=ctrl.solve_times_us,
        relaxed_steps=ctrl.relaxed_steps,
        systems={"controller": ctrl, "obstacle_constraints": constraints},
    )
