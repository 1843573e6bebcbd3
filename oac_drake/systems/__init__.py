"""Drake LeafSystems wrapping the core."""

from oac_drake.systems.adaptive_controller import (
    AdaptiveController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.arm_limit_sources import adaptive_arm_limit_sources, qp_arm_limit_sources
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.khatib_config import KhatibControllerConfig
from oac_drake.systems.khatib_controller import KhatibController
from oac_drake.systems.meshcat_overlay import ConstraintOverlay
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles, PointCloudSettings
from oac_drake.systems.potential_config import PotentialControllerConfig
from oac_drake.systems.potential_controller import PotentialController
from oac_drake.systems.qp_controller import QpController, QpControllerConfig
from oac_drake.systems.scene_graph_obstacles import (
    SceneGraphObstacles,
    proximity_geometry_except,
)
from oac_drake.systems.self_clearance_monitor import SelfClearanceMonitor
from oac_drake.systems.trajectory_source import MinimumJerkTrajectorySource

__all__ = [
    "AdaptiveController",
    "AdaptiveControllerConfig",
    "ArmController",
    "ClearanceMonitor",
    "ConstraintOverlay",
    "ControllerStatus",
    "KhatibController",
    "KhatibControllerConfig",
    "MinimumJerkTrajectorySource",
    "ObstacleConstraintSystem",
    "ObstacleGeometry",
    "ObstacleSource",
    "PointCloudObstacles",
    "PointCloudSettings",
    "PotentialController",
    "PotentialControllerConfig",
    "QpController",
    "QpControllerConfig",
    "SceneGraphObstacles",
    "SelfClearanceMonitor",
    "adaptive_arm_limit_sources",
    "proximity_geometry_except",
    "qp_arm_limit_sources",
]
