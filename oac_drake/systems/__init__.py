"""Drake LeafSystems wrapping the core."""

from oac_drake.systems.adaptive_controller import (
    AdaptiveController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.qp_controller import QpController, QpControllerConfig
from oac_drake.systems.trajectory_source import MinimumJerkTrajectorySource

__all__ = [
    "AdaptiveController",
    "AdaptiveControllerConfig",
    "ClearanceMonitor",
    "ControllerStatus",
    "MinimumJerkTrajectorySource",
    "ObstacleConstraintSystem",
    "ObstacleGeometry",
    "ObstacleSource",
    "QpControllerConfig",
    "QpController",
]
