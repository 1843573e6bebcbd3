"""The collision model of the "diffik" controller: a robot diagram for Drake's checker.

DiffIK's CollisionConstraint reads a ``SceneGraphCollisionChecker``, which
needs a robot diagram of its own: here the scenario's arm (base welded as
:func:`~oac_drake.model.arm.add_arm` welds it) and one sphere of each
obstacle's physical radius on three prismatic joints, so that DiffIK's
``position`` input can place the obstacles. Only the arm is a robot model
instance; obstacles are environment, arm self-collision and the base are
filtered out, and each (link, obstacle) pair is padded so that it is held at
that obstacle's sphere of influence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import Capsule, SceneGraphInspector, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    Joint,
    ModelInstanceIndex,
    PrismaticJoint,
    RigidBody,
    SpatialInertia,
)
from pydrake.planning import DofMask, RobotDiagramBuilder, SceneGraphCollisionChecker

from oac_drake.model.arm import ArmKinematics, add_arm, arm_kinematics
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.solver_output import drake_messages_dropped

#: Where obstacle j sits in the checker's model while it is absent: 100 m below.
PARK_DEPTH = 100.0


@dataclass(frozen=True)
class CollisionDistances:
    """The CollisionConstraint's distances and the checker's per-pair padding.

    Attributes:
        safety: phi_s, min over obstacles j and links i of
            ``soi_j - r_j - r_capsule_i`` [m] (0 without obstacles).
        influence: safety + the configured margin [m].
        padding: (k, n) padding between chain link i and obstacle j:
            ``soi_j - r_j - r_capsule_i - safety`` (>= 0).
    """

    safety: float
    influence: float
    padding: np.ndarray


def collision_distances(
    scenario: Scenario,
    capsule_radii: np.ndarray,
    influence_margin: float = DiffIkConfig.influence_margin,
) -> CollisionDistances:
    """The distances that hold each (link, obstacle) pair at the obstacle's SOI boundary.

    A link of capsule radius r_c reaches the sphere of influence of an
    obstacle of radius r at the physical distance ``soi_radius - r - r_c``;
    the safety distance is the smallest of these, and each pair's remainder
    becomes its padding.

    Args:
        scenario: the scenario whose obstacles are avoided.
        capsule_radii: (n,) per chain link, its capsule radius [m].
        influence_margin: influence distance minus safety distance [m].

    Returns:
        The safety and influence distances and the (k, n) paddings.
    """
    radii = np.asarray(capsule_radii, dtype=float)
    # A shape that is not a sphere is modelled by its bounding sphere here.
    soi = np.array(
        [
            o.sphere_soi_radius if o.kind == "sphere" else o.physical_radius + o.shape_soi_margin
            for o in scenario.obstacles
        ],
        dtype=float,
    )
    physical = np.array([o.physical_radius for o in scenario.obstacles], dtype=float)
    if soi.size == 0:
        return CollisionDistances(0.0, influence_margin, np.zeros((0, radii.size)))
    boundary = (soi - physical)[:, None] - radii[None, :]
    safety = float(boundary.min())
    return CollisionDistances(safety, safety + influence_margin, boundary - safety)


def capsule_radii(
    plant: MultibodyPlant, inspector: SceneGraphInspector, arm: ArmKinematics
) -> np.ndarray:
    """Per chain link, the largest capsule (or sphere) radius of its collision shapes.

    Args:
        plant: a plant holding the arm, registered with a SceneGraph.
        inspector: that SceneGraph's model inspector.
        arm: the arm's chain in ``plant``.

    Returns:
        (n,) radii [m]; 0 for a link without such shapes.
    """
    radii = np.zeros(arm.num_joints)
    for i, body in enumerate(arm.bodies):
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(geometry_id)
            if isinstance(shape, (Capsule, Sphere)):
                radii[i] = max(radii[i], shape.radius())
    return radii


@dataclass
class CollisionModel:
    """The checker's robot diagram and where things are in its plant.

    Attributes:
        checker: the SceneGraphCollisionChecker (owns the robot diagram).
        plant: the checker's plant.
        arm: the arm's chain in that plant.
        obstacle_bodies: body of obstacle j (carries its sphere).
        arm_position_indices: (n,) full-vector index of each instance-ordered arm position.
        obstacle_position_indices: (k, 3) full-vector indices of obstacle j's x, y, z.
        parked: (k, 3) positions of absent obstacles.
        command_order: (n,) for each instance-ordered arm velocity, its index in
            DiffIK's command (which follows the plant's active-dof order).
        distances: the CollisionConstraint's distances and the padding applied.
    """

    checker: SceneGraphCollisionChecker
    plant: MultibodyPlant
    arm: ArmKinematics
    obstacle_bodies: list[RigidBody]
    arm_position_indices: np.ndarray
    obstacle_position_indices: np.ndarray
    parked: np.ndarray
    command_order: np.ndarray
    distances: CollisionDistances

    def nominal_positions(self, scenario: Scenario) -> np.ndarray:
        """Full positions of the checker's plant: the initial arm posture, obstacles parked.

        Args:
            scenario: the scenario this model was made for.

        Returns:
            (nq,) positions.
        """
        q = np.zeros(self.plant.num_positions())
        arm_q = np.zeros(self.arm.num_joints)
        arm_q[self.arm.position_indices] = scenario.initial_positions
        q[self.arm_position_indices] = arm_q
        if self.parked.size:
            q[self.obstacle_position_indices.ravel()] = self.parked.ravel()
        return q


def _add_obstacle_bodies(
    plant: MultibodyPlant, scenario: Scenario
) -> tuple[list[RigidBody], list[list[Joint]]]:
    # Prismatic x, y, z joints rather than a floating body: DiffIK requires v = q̇.
    inertia = SpatialInertia.SolidSphereWithMass(0.1, 0.01)
    bodies: list[RigidBody] = []
    joints: list[list[Joint]] = []
    for j, obstacle in enumerate(scenario.obstacles):
        model = plant.AddModelInstance(f"obstacle_{j}")
        parent = plant.world_frame()
        axes_joints: list[Joint] = []
        for k, axis in enumerate("xyz"):
            name = f"obstacle_{j}" if axis == "z" else f"obstacle_{j}_carriage_{axis}"
            body = plant.AddRigidBody(name, model, inertia)
            joint = plant.AddJoint(
                PrismaticJoint(
                    f"obstacle_{j}_{axis}", parent, body.body_frame(), np.eye(3)[k], -1e3, 1e3
                )
            )
            axes_joints.append(joint)
            parent = body.body_frame()
        plant.RegisterCollisionGeometry(
            body,
            RigidTransform(),
            Sphere(obstacle.physical_radius),
            f"obstacle_{j}",
            CoulombFriction(),
        )
        bodies.append(body)
        joints.append(axes_joints)
    return bodies, joints


def _filter_arm_pairs(
    checker: SceneGraphCollisionChecker, instance: ModelInstanceIndex, arm: ArmKinematics
) -> None:
    # Like the other controllers, this one avoids obstacles only: no arm
    # self-collision, and the welded base cannot move away from anything.
    plant = checker.plant()
    robot_bodies = [plant.get_body(b) for b in plant.GetBodyIndices(instance)]
    for a, body_a in enumerate(robot_bodies):
        for body_b in robot_bodies[a + 1 :]:
            checker.SetCollisionFilteredBetween(body_a, body_b, True)
    moving = {b.index() for b in arm.bodies}
    for body in robot_bodies:
        if body.index() not in moving and plant.GetCollisionGeometriesForBody(body):
            checker.SetCollisionFilteredWithAllBodies(body)


def _command_order(plant: MultibodyPlant, instance: ModelInstanceIndex) -> np.ndarray:
    active = DofMask.MakeFromModel(plant, instance)
    full_velocity = plant.GetVelocitiesFromArray(
        instance,
        np.arange(plant.num_velocities(), dtype=float),  # type: ignore[arg-type]  # pydrake stub
    ).astype(int)
    selected = [int(i) for i in active.GetSelectedToFullIndex()]
    return np.array([selected.index(int(f)) for f in full_velocity], dtype=int)


def make_collision_model(
    scenario: Scenario, influence_margin: float = DiffIkConfig.influence_margin
) -> CollisionModel:
    """Builds the checker's diagram: the arm plus one movable sphere per obstacle.

    Args:
        scenario: the scenario whose arm and obstacles are modelled.
        influence_margin: influence distance minus safety distance [m].

    Returns:
        The checker, its plant and the indices DiffIK's inputs and output use.
    """
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    instance, _ = add_arm(plant, scenario.arm_model, tip_frame=scenario.tip_frame, finalize=False)
    bodies, joints = _add_obstacle_bodies(plant, scenario)
    plant.Finalize()
    arm = arm_kinematics(plant, instance, scenario.tip_frame, scenario.arm_model or "oac_arm7")
    radii = capsule_radii(plant, builder.scene_graph().model_inspector(), arm)
    diagram = builder.Build()
    with drake_messages_dropped("Allocating contexts"):
        # Only the arm is a robot instance: every obstacle body is environment,
        # so its joints are no active dofs of DiffIK's command.
        # The stub lacks the keyword overload (model=..., **params) that pydrake has.
        checker = SceneGraphCollisionChecker(  # type: ignore[call-arg]  # pydrake stub
            model=diagram,
            robot_model_instances=[instance],
            edge_step_size=0.05,
            implicit_context_parallelism=Parallelism(1),
        )
    plant = checker.plant()
    _filter_arm_pairs(checker, instance, arm)
    distances = collision_distances(scenario, radii, influence_margin)
    for j, obstacle_body in enumerate(bodies):
        for i, link in enumerate(arm.bodies):
            checker.SetPaddingBetween(link, obstacle_body, float(distances.padding[j, i]))
    marker = np.arange(plant.num_positions(), dtype=float)
    arm_indices = np.asarray(
        plant.GetPositionsFromArray(instance, marker),  # type: ignore[arg-type]  # pydrake stub
        dtype=np.int_,
    )
    obstacle_indices = np.array(
        [[joint.position_start() for joint in axes] for axes in joints], dtype=int
    ).reshape(-1, 3)
    parked = np.array(
        [[0.0, 0.0, -PARK_DEPTH - 10.0 * j] for j in range(len(bodies))], dtype=float
    ).reshape(-1, 3)
    return CollisionModel(
        checker=checker,
        plant=plant,
        arm=arm,
        obstacle_bodies=bodies,
        arm_position_indices=arm_indices,
        obstacle_position_indices=obstacle_indices,
        parked=parked,
        command_order=_command_order(plant, instance),
        distances=distances,
    )
