"""The constant inertias of a serial chain's links in their joint frames, read from the plant."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import BodyIndex

from oac_drake.model.arm import ArmKinematics
from oac_drake.model.chain import welded_bodies


def chain_link_inertias(arm: ArmKinematics) -> tuple[np.ndarray, np.ndarray]:
    """Each link's mass, centre of mass and inertia in its frame M'_i; the reflected inertias.

    Link i is joint i's child body with every body welded to it (a flange,
    a tool, a payload), lumped by Drake's ``CalcSpatialInertia`` at the zero
    configuration and expressed in the chain's joint frame M'_i (the
    ``SerialChainKinematics.poses`` frame, rigid on that link), so that
    :func:`~oac_drake.core.chain_mass.chain_mass_matrix` gives the plant's
    own mass matrix of the chain's joints.

    Returns:
        (n, 13): mass, centre of mass (3), rotational inertia about it (3 x 3
        row-major); and (n,) the joints' reflected rotor inertias (0 without
        an actuator).
    """
    plant, n = arm.plant, arm.num_joints
    context = plant.CreateDefaultContext()
    positions = plant.GetPositions(context, arm.model_instance)
    positions[arm.position_indices] = 0.0
    plant.SetPositions(context, arm.model_instance, positions)
    poses = arm.forward.poses(np.zeros(n))
    world = plant.world_body().index()
    inertias = np.zeros((n, 13))
    for link, joint in enumerate(arm.joints):
        bodies = [BodyIndex(int(b)) for b in sorted(welded_bodies(plant, joint.child_body()))]
        spatial = plant.CalcSpatialInertia(
            context, plant.world_frame(), [b for b in bodies if b != world]
        )
        com = spatial.get_com()
        about_com = spatial.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
        rotation, origin = poses[link, :3, :3], poses[link, :3, 3]
        inertias[link, 0] = spatial.get_mass()
        inertias[link, 1:4] = rotation.T @ (com - origin)
        inertias[link, 4:] = (rotation.T @ about_com @ rotation).ravel()
    reflected = np.zeros(n)
    joint_of = {joint.index(): i for i, joint in enumerate(arm.joints)}
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        i = joint_of.get(actuator.joint().index())
        if i is not None:
            reflected[i] = actuator.default_reflected_inertia()
    return inertias, reflected
