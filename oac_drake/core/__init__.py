"""The Drake-free numpy core of the method."""

from oac_drake.core.active_set import OVERLOAD_POLICIES, ActiveSet, check_policy, select_active
from oac_drake.core.adaptive_law import AdaptiveGains, adaptive_forces
from oac_drake.core.constraint_rows import ConstraintRows, constraint_rows
from oac_drake.core.critical_points import CriticalPoints, critical_points
from oac_drake.core.evaluation import ActiveConstraints, ConstraintEvaluation, evaluate_constraints
from oac_drake.core.forward_kinematics import SerialChainKinematics
from oac_drake.core.jacobians import point_jacobians
from oac_drake.core.min_jerk import MinimumJerkPath
from oac_drake.core.obstacles import ObstacleSet

__all__ = [
    "OVERLOAD_POLICIES",
    "ActiveConstraints",
    "ActiveSet",
    "AdaptiveGains",
    "ConstraintEvaluation",
    "ConstraintRows",
    "CriticalPoints",
    "MinimumJerkPath",
    "ObstacleSet",
    "SerialChainKinematics",
    "adaptive_forces",
    "check_policy",
    "constraint_rows",
    "critical_points",
    "evaluate_constraints",
    "point_jacobians",
    "select_active",
]
