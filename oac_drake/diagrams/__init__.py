"""Builders that wire plant, sources and controllers."""

from oac_drake.diagrams.scenario_diagram import (
    CONTROLLERS,
    ScenarioDiagram,
    available_controllers,
    build_scenario_diagram,
)

__all__ = [
    "CONTROLLERS",
    "ScenarioDiagram",
    "available_controllers",
    "build_scenario_diagram",
]
