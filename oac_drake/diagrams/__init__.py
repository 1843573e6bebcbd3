"""Builders that wire plant, sources and controllers."""

from oac_drake.diagrams.adaptive_wiring import add_adaptive_controller
from oac_drake.diagrams.constraint_wiring import add_constraint_system
from oac_drake.diagrams.controller_configs import (
    DEFAULT_CONFIGS,
    ControllerConfig,
    add_controller,
    controller_names,
    resolve_controller,
)
from oac_drake.diagrams.controller_wiring import AddedController, ControllerWiring
from oac_drake.diagrams.diffik_wiring import add_diffik_controller
from oac_drake.diagrams.khatib_wiring import add_khatib_controller
from oac_drake.diagrams.potential_wiring import add_potential_controller
from oac_drake.diagrams.qp_wiring import add_qp_controller
from oac_drake.diagrams.scenario_diagram import ScenarioDiagram, build_scenario_diagram

__all__ = [
    "DEFAULT_CONFIGS",
    "AddedController",
    "ControllerConfig",
    "ControllerWiring",
    "ScenarioDiagram",
    "add_adaptive_controller",
    "add_constraint_system",
    "add_controller",
    "add_diffik_controller",
    "add_khatib_controller",
    "add_potential_controller",
    "add_qp_controller",
    "build_scenario_diagram",
    "controller_names",
    "resolve_controller",
]
