"""Scenarios as data."""

from oac_drake.scenarios.scenario import (
    ObstacleConfig,
    Scenario,
    builtin_scenarios,
    load_scenario,
    scenario_from_dict,
)

__all__ = ["ObstacleConfig", "Scenario", "builtin_scenarios", "load_scenario", "scenario_from_dict"]
