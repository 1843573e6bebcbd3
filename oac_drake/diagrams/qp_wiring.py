"""Factory that adds the OSQP controller to a scenario diagram (controller name "qp")."""

from __future__ import annotations

from oac_drake.diagrams.constraint_wiring import add_constraint_system, connect_controller_inputs
from oac_drake.model.arm import nominal_arm
from oac_drake.systems.qp_controller import QpControllerConfig, QpObstacleController


def add_qp_controller(wiring):
    """Adds "obstacle_constraints" and the QP "controller" and connects them.

    Options (``wiring.options``): ``config``, a :class:`QpControllerConfig`
    (default: the defaults with the scenario's control period).

    The constraint system reports every pair with g below the configured
    influence distance, closest first, up to ``max_obstacle_rows`` (policy
    "closest": the QP never aborts).

    Returns:
        (controller, constraint system).
    """
    b, scenario = wiring.builder, wiring.scenario
    config = wiring.options.get("config") or QpControllerConfig(period=scenario.control_period)
    model = (
        nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
        if scenario.payload_mass > 0
        else wiring.arm
    )
    ctrl = b.AddNamedSystem("controller", QpObstacleController(model, config))
    connect_controller_inputs(wiring, ctrl)
    b.Connect(ctrl.get_actuation_output_port(), wiring.actuation_input_port)
    # The QP computes its own kinematics (on its nominal model when the
    # scenario has a payload): no shared chain.
    constraints = add_constraint_system(
        wiring,
        ctrl,
        max_rows=config.max_obstacle_rows,
        influence_distance=config.influence_distance,
        share_kinematics=False,
    )
    return ctrl, constraints
