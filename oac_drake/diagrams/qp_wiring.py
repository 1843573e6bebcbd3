"""Adds the OSQP controller to a scenario diagram (controller name "qp")."""

from __future__ import annotations

from oac_drake.diagrams.constraint_wiring import (
    payload_free_arm,
    wire_model_based_controller,
    with_arm_limit_rows,
)
from oac_drake.diagrams.controller_wiring import (
    AddedController,
    ControllerWiring,
    with_scenario_period,
    with_scenario_task,
)
from oac_drake.systems.arm_limit_sources import qp_arm_limit_sources
from oac_drake.systems.qp_controller import QpController, QpControllerConfig


def add_qp_controller(wiring: ControllerWiring, config: QpControllerConfig) -> AddedController:
    """Adds "obstacle_constraints" and the QP "controller" and connects them.

    The constraint system reports every pair with g below the configured
    influence distance, closest first, up to ``max_obstacle_rows`` (policy
    "closest": the QP never aborts), the arm's self-collision pairs among
    them unless ``config.self_collision`` is None. The QP's joint limits are
    its own bounds, not rows.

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
    config = with_arm_limit_rows(with_scenario_period(config, wiring.scenario), wiring.scenario)
    config = with_scenario_task(config, wiring.scenario)
    ctrl = wiring.add("controller", QpController(payload_free_arm(wiring) or wiring.arm, config))
    return wire_model_based_controller(
        wiring,
        ctrl,
        max_rows=config.max_obstacle_rows,
        influence_distance=config.influence_distance,
        full_pose=config.task_dimension == 6,
        extra_rows=qp_arm_limit_sources(config, wiring.arm, wiring.scene_graph),
        solve_times_us=ctrl.solve_times_us,
        relaxed_steps=ctrl.relaxed_steps,
    )
