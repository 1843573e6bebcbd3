"""Factory that adds the OSQP controller to a scenario diagram (controller name "qp")."""

from __future__ import annotations

from oac_drake.diagrams.joint_tracking import nominal_arm_model
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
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
    model = nominal_arm_model(scenario) if scenario.payload_mass > 0 else wiring.arm
    ctrl = b.AddNamedSystem("controller", QpObstacleController(model, config))
    b.Connect(wiring.state_port, ctrl.get_state_input_port())
    b.Connect(wiring.reference_port, ctrl.get_ee_reference_input_port())
    b.Connect(ctrl.get_actuation_output_port(), wiring.actuation_input_port)
    constraints = b.AddNamedSystem(
        "obstacle_constraints",
        ObstacleConstraintSystem(
            wiring.arm,
            max_rows=config.max_obstacle_rows,
            overload_policy="closest",
            influence_distance=config.influence_distance,
            prune_margin=0.1,
        ),
    )
    b.Connect(wiring.state_port, constraints.get_state_input_port())
    b.Connect(wiring.obstacles_port, constraints.get_obstacles_input_port())
    b.Connect(
        constraints.get_active_constraints_output_port(),
        ctrl.get_active_constraints_input_port(),
    )
    return ctrl, constraints
