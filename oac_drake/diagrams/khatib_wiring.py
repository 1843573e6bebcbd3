"""Adds Khatib's operational-space controller to a scenario diagram (controller name "khatib")."""

from __future__ import annotations

from oac_drake.diagrams.constraint_wiring import payload_free_arm, wire_model_based_controller
from oac_drake.diagrams.controller_wiring import (
    AddedController,
    ControllerWiring,
    with_scenario_period,
)
from oac_drake.systems.khatib_controller import KhatibController, KhatibControllerConfig


def add_khatib_controller(
    wiring: ControllerWiring, config: KhatibControllerConfig
) -> AddedController:
    """Adds "obstacle_constraints" and the operational-space "controller" and connects them.

    The controller's model is the arm alone (a scenario's payload is unknown
    to it). The constraint system reports every pair with g below the
    configured influence distance, closest first, up to
    ``max_obstacle_rows`` (policy "closest": the controller never aborts).

    Args:
        wiring: where the controller plugs in.
        config: its settings; a period of None is the scenario's.

    Returns:
        The controller's ports and handles; ``systems["controller"]`` is the
        KhatibController.

    Raises:
        InvalidInputError: the config's period is not the scenario's, or a
            setting is invalid.
    """
    config = with_scenario_period(config, wiring.scenario)
    ctrl = wiring.add(
        "controller", KhatibController(payload_free_arm(wiring) or wiring.arm, config)
    )
    return wire_model_based_controller(
        wiring,
        ctrl,
        max_rows=config.max_obstacle_rows,
        influence_distance=config.influence_distance,
    )
