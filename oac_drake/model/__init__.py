"""The arm description: a serial chain in a MultibodyPlant, as the method sees it."""

from oac_drake.model.arm import (
    ArmKinematics,
    add_arm,
    arm_kinematics,
    default_arm_path,
    nominal_arm,
)
from oac_drake.model.capsules import LinkCapsule, fit_link_capsules
from oac_drake.model.robots import ROBOTS, RobotSpec, robot_names

__all__ = [
    "ROBOTS",
    "ArmKinematics",
    "LinkCapsule",
    "RobotSpec",
    "add_arm",
    "arm_kinematics",
    "default_arm_path",
    "fit_link_capsules",
    "nominal_arm",
    "robot_names",
]
