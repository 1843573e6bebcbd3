"""The collision model of the "diffik" controller: a robot diagram for Drake's checker.

DiffIK's CollisionConstraint reads a ``SceneGraphCollisionChecker``, which
needs a robot diagram of its own: here the scenario's arm (base welded as
:func:`~oac_drake.model.arm.add_arm` welds it) and one body per obstacle on
three prismatic joints, so that DiffIK's ``position`` input can place the
obstacles. The body carries the obstacle's influence region: the sphere of
influence the other controllers see (a sphere's SOI, or the union of the
SOIs of the spheres covering a box, cylinder or capsule), grown by the
inflation of :func:`collision_distances`. Only the arm is a robot model
instance; obstacles are environment, arm self-collision and the base are
filtered out, and each (link, obstacle) pair is padded so that the checker's
distance is the link's centre line's signed distance to the SOI less the
influence margin, with no padding positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import Box, Capsule, Cylinder, SceneGraphInspector, Shape, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    Joint,
    ModelInstanceIndex,
    PrismaticJoint,
    RigidBody,
    SpatialInertia,
)
from pydrake.planning import DofMask, RobotDiagramBuilder, SceneGraphCollisionChecker

from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics, add_arm, arm_kinematics
from oac_drake.model.link_volumes import attach_link_volumes
from oac_drake.scenarios.obstacle_config import ObstacleConfig
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.solver_output import drake_messages_dropped

#: Where obstacle j sits in the checker's model while it is absent: 100 m below.
PARK_DEPTH = 100.0


@dataclass(frozen=True)
class CollisionDistances:
    """The CollisionConstraint's distances and the checker's per-pair padding.

    A link's checker distance to an obstacle is ``e - influence_margin``,
    where e is the signed distance from the link's centre line to the
    obstacle's SOI (negative inside): the constraint holds e >= 0 and acts
    while e <= influence_margin.

    Attributes:
        safety: phi_s = -influence_margin [m].
        influence: 0 [m]: a pair enters the QP once its padded distance is
            at most 0, i.e. e <= influence_margin.
        padding: (k, n) padding between obstacle j and chain link i:
            ``influence_margin - r_capsule_i - inflation`` (<= 0).
        inflation: how far each influence region reaches beyond its SOI [m]:
            ``max(0, influence_margin - r)`` for the thinnest link's capsule
            radius r, so that no padding is positive.
    """

    safety: float
    influence: float
    padding: np.ndarray
    inflation: float


def collision_distances(
    scenario: Scenario,
    capsule_radii: np.ndarray,
    influence_margin: float = DiffIkConfig.influence_margin,
    shaped: np.ndarray | None = None,
) -> CollisionDistances:
    """The distances that hold each link's centre line outside every SOI.

    The checker's signed distance between a link's capsule (radius r_c) and
    an SOI of radius s grown by the inflation x is ``e + s - r_c - (s + x)``;
    with padding ``m - r_c - x`` it is ``e - m`` for the margin m. With no
    padding positive, every pair the constraint sees (padded distance <= 0)
    is a penetration of the influence region, where Drake's distance gradient
    has the right sign: ``SceneGraphCollisionChecker`` signs the gradient
    with the padded distance, which reverses it for a pair that is apart
    but closer than a positive padding.

    Args:
        scenario: the scenario whose obstacles are avoided.
        capsule_radii: (n,) per chain link, its capsule radius [m] (0 for
            shapes other than capsules and spheres).
        influence_margin: the band beyond the SOI in which a pair is
            constrained [m], > 0.
        shaped: (n,) which links have collision shapes; all if None. A link
            without shapes has no pairs: it sets no inflation and gets
            padding 0.

    Returns:
        The safety and influence distances, the (k, n) paddings and the
        influence regions' inflation.

    Raises:
        InvalidInputError: ``influence_margin`` is not a finite number > 0.
    """
    if not (np.isfinite(influence_margin) and influence_margin > 0):
        raise InvalidInputError(
            f"DiffIkConfig.influence_margin must be a finite distance > 0 [m]; "
            f"got {influence_margin!r}"
        )
    margin = float(influence_margin)
    radii = np.asarray(capsule_radii, dtype=float)
    mask = np.ones(radii.size, dtype=bool) if shaped is None else np.asarray(shaped, dtype=bool)
    inflation = max(0.0, margin - float(radii[mask].min())) if mask.any() else margin
    row = np.where(mask, margin - radii - inflation, 0.0)
    padding = np.broadcast_to(row, (len(scenario.obstacles), radii.size)).copy()
    return CollisionDistances(-margin, 0.0, padding, inflation)


def influence_shapes(
    obstacle: ObstacleConfig, inflation: float
) -> list[tuple[RigidTransform, Shape]]:
    """An obstacle's influence region, as Drake shapes whose union it is.

    The region holds the points inside, or within ``inflation`` of, the SOI
    the other controllers see: a sphere's SOI, or the union of the SOIs of
    the spheres covering a shape
    (:meth:`~oac_drake.scenarios.obstacle_config.ObstacleConfig.cover`). A
    box's cover is a grid of equal spheres, so that union is, but for
    millimetre scallops, the grid's box grown by the radius: a rounded
    box, made of up to three boxes, twelve cylinders and eight spheres. A
    capsule's cover is equal spheres along its axis, whose union is a
    capsule. A cylinder's cover spheres are registered one by one.

    Args:
        obstacle: a scenario obstacle of any kind.
        inflation: how far the region reaches beyond the SOI [m].

    Returns:
        (X_BG, shape) pairs: each shape's pose in the obstacle's body frame
        (world axes, origin at the obstacle's centre).
    """
    if obstacle.kind == "sphere":
        return [(RigidTransform(), Sphere(obstacle.sphere_soi_radius + inflation))]
    rotation = RotationMatrix(obstacle.rotation)
    cover = obstacle.cover()
    radii = np.asarray(obstacle.soi_of(cover), dtype=float) + inflation
    half = np.abs(np.asarray(cover.centers, dtype=float)).max(axis=0)
    if obstacle.kind == "box":
        local = _rounded_box(half, float(radii.max()))
    elif obstacle.kind == "capsule" and half[2] > 0:
        local = [(RigidTransform(), Capsule(float(radii.max()), 2.0 * float(half[2])))]
    else:
        local = [(RigidTransform(c), Sphere(float(r))) for c, r in zip(cover.centers, radii)]
    pose = RigidTransform(rotation, np.zeros(3))  # type: ignore[arg-type]  # pydrake stub
    return [(pose @ X, shape) for X, shape in local]


#: Rotations taking a cylinder's z axis to the x, y and z axes.
_AXIS_ROTATIONS = (
    RotationMatrix.MakeYRotation(np.pi / 2),
    RotationMatrix.MakeXRotation(-np.pi / 2),
    RotationMatrix(),
)


def _rounded_box(half: np.ndarray, radius: float) -> list[tuple[RigidTransform, Shape]]:
    # The points within ``radius`` of the box |x_a| <= half_a: per axis a slab
    # grown along a, per edge a cylinder, per corner a sphere; pieces of zero
    # volume (a zero half width) lie inside the others and are left out.
    pieces: list[tuple[RigidTransform, Shape]] = []
    flat = half <= 1e-12
    for a in range(3):
        grown = half.copy()
        grown[a] += radius
        if not np.any(flat & (np.arange(3) != a)):
            pieces.append((RigidTransform(), Box(*(2.0 * grown))))
    signs = [np.array([1.0]) if flat[a] else np.array([-1.0, 1.0]) for a in range(3)]
    for a in range(3):
        if flat[a]:
            continue
        b, c = (k for k in range(3) if k != a)
        for sb in signs[b]:
            for sc in signs[c]:
                offset = np.zeros(3)
                offset[b], offset[c] = sb * half[b], sc * half[c]
                shape = Cylinder(radius, 2.0 * float(half[a]))
                pieces.append((RigidTransform(_AXIS_ROTATIONS[a], offset), shape))  # type: ignore[arg-type]  # pydrake stub
    corners = np.stack(np.meshgrid(*signs, indexing="ij"), axis=-1).reshape(-1, 3) * half
    pieces.extend((RigidTransform(corner), Sphere(radius)) for corner in corners)
    return pieces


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
        obstacle_bodies: body of obstacle j (carries its influence region).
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
    plant: MultibodyPlant, scenario: Scenario, inflation: float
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
        for k, (pose, shape) in enumerate(influence_shapes(obstacle, inflation)):
            plant.RegisterCollisionGeometry(
                body, pose, shape, f"obstacle_{j}_{k}", CoulombFriction()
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


def _chain_capsule_radii(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Per chain link, its capsule radius beyond the controllers' link volume; which have shapes.

    The controllers' g is taken on the scenario builder's link volumes
    (``attach_link_volumes(..., "auto")``): the shipped arm's centre lines,
    another arm's capsules fitted to its collision shapes. The checker
    measures the shapes themselves; padding each pair by the radius they add
    beyond those volumes holds the same volumes outside the SOIs.
    """
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    instance, _ = add_arm(plant, scenario.arm_model, tip_frame=scenario.tip_frame, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance, scenario.tip_frame, scenario.arm_model or "oac_arm7")
    radii = capsule_radii(plant, builder.scene_graph().model_inspector(), arm)
    segments = attach_link_volumes(
        arm, "auto", scenario.arm_model, None, scenario.tip_frame, None
    ).link_segments
    if segments is not None and segments.count:
        modelled = np.zeros(arm.num_joints)
        np.maximum.at(modelled, segments.link, segments.radius)
        radii = np.maximum(radii - modelled, 0.0)
    shaped = np.array([bool(plant.GetCollisionGeometriesForBody(b)) for b in arm.bodies])
    return radii, shaped


def make_collision_model(
    scenario: Scenario, influence_margin: float = DiffIkConfig.influence_margin
) -> CollisionModel:
    """Builds the checker's diagram: the arm plus one movable body per obstacle.

    Args:
        scenario: the scenario whose arm and obstacles are modelled.
        influence_margin: the band beyond the SOI in which a pair is
            constrained [m], > 0.

    Returns:
        The checker, its plant and the indices DiffIK's inputs and output use.
    """
    # The inflation depends on the links' capsule radii, and geometry is
    # registered before Finalize: the arm alone is read first.
    radii, shaped = _chain_capsule_radii(scenario)
    distances = collision_distances(scenario, radii, influence_margin, shaped)
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    instance, _ = add_arm(plant, scenario.arm_model, tip_frame=scenario.tip_frame, finalize=False)
    bodies, joints = _add_obstacle_bodies(plant, scenario, distances.inflation)
    plant.Finalize()
    arm = arm_kinematics(plant, instance, scenario.tip_frame, scenario.arm_model or "oac_arm7")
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
