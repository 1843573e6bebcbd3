"""The arm description: a serial chain in a MultibodyPlant, as the method sees it."""

from oac_drake.model.arm import (
    ArmKinematics,
    add_arm,
    arm_kinematics,
    default_arm_path,
)
from oac_drake.model.arm_geometry import arm_bodies, arm_geometry_ids
from oac_drake.model.capsules import LinkCapsule, fit_link_capsules
from oac_drake.model.link_inertias import chain_link_inertias
from oac_drake.model.link_volumes import LINK_VOLUME_MODES, attach_link_volumes
from oac_drake.model.nominal import nominal_arm
from oac_drake.model.robots import ROBOTS, RobotSpec, robot_names

__all__ = [
    "LINK_VOLUME_MODES",
    "ROBOTS",
    "ArmKinematics",
    "LinkCapsule",
    "RobotSpec",
    "add_arm",
    "arm_bodies",
    "arm_geometry_ids",
    "arm_kinematics",
    "attach_link_volumes",
    "chain_link_inertias",
    "default_arm_path",
    "fit_link_capsules",
    "nominal_arm",
    "robot_names",
]
