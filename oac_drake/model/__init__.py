"""The arm description: a serial chain in a MultibodyPlant, as the method sees it."""

from oac_drake.model.arm import (
    ArmKinematics,
    add_arm,
    arm_kinematics,
    default_arm_path,
    nominal_arm,
)

__all__ = ["ArmKinematics", "add_arm", "arm_kinematics", "default_arm_path", "nominal_arm"]
