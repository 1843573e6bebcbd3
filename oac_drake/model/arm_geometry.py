"""The arm's own bodies and collision geometry: what is never an obstacle to it."""

from __future__ import annotations

from oac_drake.model.arm import ArmKinematics
from oac_drake.model.chain import welded_bodies


def arm_bodies(arm: ArmKinematics) -> list:
    """The bodies that move with the arm or are its base, in index order.

    Its model instance's bodies, and every body welded to one of its moving
    links, whatever the model instance: a tool or gripper added as a model of
    its own and welded to the flange is part of the arm, not an obstacle to
    it. The world body is not.
    """
    plant = arm.plant
    indices = set(plant.GetBodyIndices(arm.model_instance))
    for body in arm.bodies:
        indices |= welded_bodies(plant, body)
    indices.discard(plant.world_body().index())
    return [plant.get_body(index) for index in sorted(indices)]


def arm_geometry_ids(arm: ArmKinematics) -> list:
    """The collision geometry of :func:`arm_bodies`: for excluding the arm from the obstacles.

    E.g. ``proximity_geometry_except(scene_graph, arm_geometry_ids(arm))``
    (``oac_drake.systems``) for a ``SceneGraphObstacles`` of everything else.
    """
    plant = arm.plant
    return [gid for body in arm_bodies(arm) for gid in plant.GetCollisionGeometriesForBody(body)]
