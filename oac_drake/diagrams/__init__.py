"""Builders that wire plant, sources and controllers."""

from oac_drake.diagrams.arm import ArmKinematics, add_arm, arm_kinematics, default_arm_path
from oac_drake.diagrams.scenario_diagram import (
    CONTROLLERS,
    ScenarioDiagram,
    available_controllers,
    build_scenario_diagram,
)

__all__ = [
    "CONTROLLERS",
    "ArmKinematics",
    "ScenarioDiagram",
    "add_arm",
    "arm_kinematics",
    "available_controllers",
    "build_scenario_diagram",
    "default_arm_path",
]
