"""Builders that wire plant, sources and controllers."""

from oac_drake.diagrams.controller_configs import (
    DEFAULT_CONFIGS,
    ControllerConfig,
    add_controller,
    controller_names,
    resolve_controller,
)
from oac_drake.diagrams.controller_wiring import AddedController, ControllerWiring
from oac_drake.diagrams.scenario_diagram import ScenarioDiagram, build_scenario_diagram

__all__ = [
    "DEFAULT_CONFIGS",
    "AddedController",
    "ControllerConfig",
    "ControllerWiring",
    "ScenarioDiagram",
    "add_controller",
    "build_scenario_diagram",
    "controller_names",
    "resolve_controller",
]
