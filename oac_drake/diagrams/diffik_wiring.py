"""Drake's own differential IK as a scenario controller (controller name "diffik").

The controller is ``pydrake.multibody.inverse_kinematics.DifferentialInverseKinematicsSystem``
with a recipe of four ingredients: a ``LeastSquaresCost`` on the velocity of
the end-effector frame (translation only: the angular axes are masked out,
in this cost and in the next, so the task is position-only like the other
controllers'), a ``JointCenteringCost`` toward the scenario's initial
posture in the null space of that task, a ``JointVelocityLimitConstraint``
with the model's position and velocity limits, and a ``CollisionConstraint``.
Its joint-velocity command is evaluated once per control period (a sampler
system evaluates, times and holds it) and tracked in joint space by
``add_joint_tracking`` (integrator, inverse dynamics on the nominal arm,
effort saturation). If the QP fails, Drake returns zero velocity: the
integrator then holds the arm where it is commanded, and the step reports
SOLVER_FAILED.

Collision model. The ``SceneGraphCollisionChecker`` has a robot diagram of
its own (``RobotDiagramBuilder``): the scenario's arm model, base welded to
the world as ``add_arm`` does, and one model instance per obstacle, a body
carrying a sphere of the obstacle's *physical* radius on three prismatic
joints (x, y, z; prismatic rather than floating because DiffIK requires
v = q̇). Only the arm's model instance is passed as
``robot_model_instances``, so every obstacle body is "environment": the
clearance rows pair an arm body with an obstacle, and their Jacobian columns
for the obstacle joints are zero (those are not active dofs; the command has
the arm's 7 velocities only). DiffIK's ``position`` input receives [measured
arm q; obstacle centres from the ObstacleSet]; obstacles absent at that time
are parked 100 m below the floor, beyond any influence distance. Arm
self-collision pairs, and the welded base (it cannot move away from
anything), are filtered out of the checker: like the other controllers, this
one only avoids obstacles.

Safety and influence distances. The CollisionConstraint acts on the signed
distance phi between an arm capsule and an obstacle sphere. Our sphere of
influence is measured from a link's centre line (the capsule's axis), so a
link of capsule radius r_c reaches the SOI of an obstacle of radius r at the
physical distance ``soi_radius - r - r_c``. The safety distance phi_s is the
smallest of these values over the obstacles and the arm's capsule radii
(read from the model: 0.07 m for links 1-4, 0.06 m link 5, 0.05 m links
6-7, so r_c = 0.07 sets it): 0.17 - 0.05 - 0.07 = 0.05 m in elbow_sphere,
two_spheres and moving_sphere, 0.15 - 0.04 - 0.07 = 0.04 m in crowded. For
each (link, obstacle) pair the remainder ``soi_radius - r - r_c - phi_s >= 0``
is set as the checker's padding between those two bodies (the checker
reports distance minus padding), so each pair is held at its own SOI
boundary: the slimmer wrist links, like the SOI-based controllers' centre
lines, may come 1-2 cm closer physically. The influence distance is phi_s +
5 cm: with the 50 ms constraint horizon below, a row starts to bind once the
approach speed exceeds (phi - phi_s) / 50 ms, which at the edge of the
influence zone is 1 m/s, faster than any link moves here, so no pair enters
the QP already binding.

Constraint horizon. DiffIK's time step Δt enters our recipe only through the
CollisionConstraint, ``phi + dphi/dq v Δt >= phi_s`` (the desired input is a
velocity, so no pose difference is divided by Δt). With Δt equal to the 1 ms
control period the constraint asks that any violation be undone within one
step; a violation of more than about a millimetre (a moving obstacle, the
tracking lag) makes the QP infeasible, DiffIK then returns zero velocity
and the arm stops while the obstacle keeps coming (moving_sphere: 859
failed steps, 3.9 cm into the SOI). We therefore set Δt = 50 ms while still
solving every 1 ms: the constraint becomes a velocity damper that lets a
pair approach its boundary at most at (phi - phi_s) / Δt and recovers a
violation over 50 ms. To account for the obstacle's own motion, which
DiffIK ignores (its Jacobian columns are zero), the checker gets each
obstacle's centre predicted Δt ahead at its current velocity (moving_sphere:
0.6 mm into the SOI instead of 6.7 mm without the prediction).

Desired input. DiffIK receives ``desired_cartesian_velocities``: one
``SpatialVelocity`` keyed by the fully scoped end-effector frame name (e.g.
``oac_arm7::ee``), in the world frame, with translational part
``dX_d + K (X_d - X)``, X the end-effector position at the measured joint
angles, K = 20 1/s, and zero (masked) angular part. With the pose input
DiffIK would command the pure proportional law ``K_VX (X_d - X) / Δt``,
which lags a moving reference by speed / gain; the feed-forward term
removes that lag.

Joint tracking. The inverse-dynamics controller's gains multiply the mass
matrix, so they are accelerations: kp = 900 1/s^2 on every joint and kd =
2 sqrt(kp) = 60 1/s (critically damped, 30 rad/s). The wrist's small inertia
is already in M(q), so it needs no lighter gain; the limit is the 1 ms
discrete step (kd h = 0.06, far from 2). Tapered gains (900 ... 30) tracked
worse (ee RMS 0.16 vs 0.12 mm in elbow_sphere, 2.1 vs 0.5 mm with a 2 kg
payload) at the same torque effort.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import Capsule, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsSystem
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia
from pydrake.planning import DofMask, JointLimits, RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.systems.primitives import ConstantVectorSource

from oac_drake.diagrams.joint_tracking import PipelineController, add_joint_tracking
from oac_drake.model.arm import ArmKinematics, add_arm, arm_kinematics
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.diffik_inputs import DiffIkInputs
from oac_drake.systems.diffik_sampler import DiffIkSampler
from oac_drake.systems.solver_output import drake_messages_dropped
from oac_drake.systems.timed_pass_through import TimedPassThrough, combine_step_times_us

#: Where obstacle j sits in the checker's model while it is absent: 100 m below.
PARK_DEPTH = 100.0

#: Angular/translational selector for the end-effector task: translation only.
POSITION_ONLY_MASK = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])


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
    scenario, capsule_radii, influence_margin: float = DiffIkConfig.influence_margin
) -> CollisionDistances:
    """Safety/influence distances matching each obstacle's SOI (module docstring)."""
    radii = np.asarray(capsule_radii, dtype=float)
    soi = np.array([o.soi_radius for o in scenario.obstacles], dtype=float)
    physical = np.array([o.radius for o in scenario.obstacles], dtype=float)
    if soi.size == 0:
        return CollisionDistances(0.0, influence_margin, np.zeros((0, radii.size)))
    boundary = (soi - physical)[:, None] - radii[None, :]
    safety = float(boundary.min())
    return CollisionDistances(safety, safety + influence_margin, boundary - safety)


def capsule_radii(plant, inspector, arm: ArmKinematics) -> np.ndarray:
    """Per chain link, the largest capsule (or sphere) radius of its collision shapes.

    0 for a link without such shapes. ``inspector`` is the SceneGraph's
    model inspector of ``plant``.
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
        checker: the SceneGraphCollisionChecker (owns ``diagram``).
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

    checker: object
    plant: object
    arm: ArmKinematics
    obstacle_bodies: list
    arm_position_indices: np.ndarray
    obstacle_position_indices: np.ndarray
    parked: np.ndarray
    command_order: np.ndarray
    distances: CollisionDistances

    def nominal_positions(self, scenario) -> np.ndarray:
        """Full positions: the scenario's initial arm posture, obstacles parked."""
        q = np.zeros(self.plant.num_positions())
        arm_q = np.zeros(self.arm.num_joints)
        arm_q[self.arm.position_indices] = scenario.initial_positions
        q[self.arm_position_indices] = arm_q
        if self.parked.size:
            q[self.obstacle_position_indices.ravel()] = self.parked.ravel()
        return q


def make_collision_model(
    scenario, influence_margin: float = DiffIkConfig.influence_margin
) -> CollisionModel:
    """Builds the checker's diagram: the arm plus one movable sphere per obstacle."""
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    instance, _ = add_arm(plant, scenario.arm_model, tip_frame=scenario.tip_frame, finalize=False)
    inertia = SpatialInertia.SolidSphereWithMass(0.1, 0.01)
    bodies, joints = [], []
    for j, obstacle in enumerate(scenario.obstacles):
        model = plant.AddModelInstance(f"obstacle_{j}")
        parent = plant.world_frame()
        axes_joints = []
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
            body, RigidTransform(), Sphere(obstacle.radius), f"obstacle_{j}", CoulombFriction()
        )
        bodies.append(body)
        joints.append(axes_joints)
    plant.Finalize()
    arm = arm_kinematics(plant, instance, scenario.tip_frame, scenario.arm_model or "oac_arm7")
    radii = capsule_radii(plant, builder.scene_graph().model_inspector(), arm)
    diagram = builder.Build()
    with drake_messages_dropped("Allocating contexts"):
        checker = SceneGraphCollisionChecker(
            model=diagram,
            robot_model_instances=[instance],
            edge_step_size=0.05,
            implicit_context_parallelism=Parallelism(1),
        )
    plant = checker.plant()
    robot_bodies = [plant.get_body(b) for b in plant.GetBodyIndices(instance)]
    for a, body_a in enumerate(robot_bodies):
        for body_b in robot_bodies[a + 1 :]:
            checker.SetCollisionFilteredBetween(body_a, body_b, True)
    moving = {b.index() for b in arm.bodies}
    for body in robot_bodies:
        if body.index() not in moving and plant.GetCollisionGeometriesForBody(body):
            checker.SetCollisionFilteredWithAllBodies(body)
    distances = collision_distances(scenario, radii, influence_margin)
    for j, obstacle_body in enumerate(bodies):
        for i, link in enumerate(arm.bodies):
            checker.SetPaddingBetween(link, obstacle_body, float(distances.padding[j, i]))
    marker = np.arange(plant.num_positions(), dtype=float)
    arm_indices = plant.GetPositionsFromArray(instance, marker).astype(int)
    obstacle_indices = np.array(
        [[joint.position_start() for joint in axes] for axes in joints], dtype=int
    ).reshape(-1, 3)
    parked = np.array(
        [[0.0, 0.0, -PARK_DEPTH - 10.0 * j] for j in range(len(bodies))], dtype=float
    ).reshape(-1, 3)
    active = DofMask.MakeFromModel(plant, instance)
    full_velocity = plant.GetVelocitiesFromArray(
        instance, np.arange(plant.num_velocities(), dtype=float)
    ).astype(int)
    selected = [int(i) for i in active.GetSelectedToFullIndex()]
    command_order = np.array([selected.index(int(f)) for f in full_velocity], dtype=int)
    return CollisionModel(
        checker=checker,
        plant=plant,
        arm=arm,
        obstacle_bodies=bodies,
        arm_position_indices=arm_indices,
        obstacle_position_indices=obstacle_indices,
        parked=parked,
        command_order=command_order,
        distances=distances,
    )


def make_diffik_system(
    model: CollisionModel, scenario, config: DiffIkConfig
) -> DifferentialInverseKinematicsSystem:
    """Drake's DiffIK with our recipe, over ``model``'s checker."""
    Dik = DifferentialInverseKinematicsSystem
    plant = model.plant
    key = model.arm.tip_frame.scoped_name().to_string()
    masks = {key: POSITION_ONLY_MASK}
    active = DofMask.MakeFromModel(plant, model.arm.model_instance)
    recipe = Dik.Recipe()
    recipe.AddIngredient(
        Dik.LeastSquaresCost(
            Dik.LeastSquaresCost.Config(
                cartesian_qp_weight=config.cartesian_qp_weight, cartesian_axis_masks=masks
            )
        )
    )
    recipe.AddIngredient(
        Dik.JointCenteringCost(
            Dik.JointCenteringCost.Config(
                posture_gain=config.posture_gain, cartesian_axis_masks=masks
            )
        )
    )
    recipe.AddIngredient(
        Dik.JointVelocityLimitConstraint(
            Dik.JointVelocityLimitConstraint.Config(
                min_margin=config.joint_limit_min_margin,
                influence_margin=config.joint_limit_influence_margin,
            ),
            JointLimits(plant, active),
        )
    )
    recipe.AddIngredient(
        Dik.CollisionConstraint(
            Dik.CollisionConstraint.Config(
                safety_distance=model.distances.safety,
                influence_distance=model.distances.influence,
            )
        )
    )
    limit = SpatialVelocity(np.full(3, 10.0), np.full(3, config.max_ee_speed))
    return Dik(
        recipe=recipe,
        task_frame=plant.world_frame().scoped_name().to_string(),
        collision_checker=model.checker,
        active_dof=active,
        time_step=config.collision_horizon or scenario.control_period,
        K_VX=1.0,
        Vd_TG_limit=limit,
    )


class DiffIkController(PipelineController):
    """The "diffik" pipeline as the builder expects a controller.

    Besides the :class:`PipelineController` interface it offers
    :meth:`solve_times_us` (the DiffIK evaluations alone) and the systems and
    collision model it is made of.
    """

    def __init__(self, actuation_port, status_port, redundancy, step_times, solve_times, parts):
        super().__init__(actuation_port, status_port, redundancy, step_times)
        self._solve_times = solve_times
        self.parts = parts

    def solve_times_us(self) -> np.ndarray:
        """Duration of each DiffIK evaluation (QP set-up and solve) [us]."""
        return np.asarray(self._solve_times(), dtype=float)


def add_diffik_controller(wiring):
    """Adds Drake's DiffIK, its sampler and joint tracking; returns (controller, None).

    Options (``wiring.options``): ``config``, a :class:`DiffIkConfig`.

    Systems added (named): ``diffik_inputs``, ``diffik_nominal_posture``,
    ``diffik`` (Drake's DifferentialInverseKinematicsSystem), ``diffik_sampler``,
    the joint tracking (``diffik_integrator``, ``diffik_inverse_dynamics``,
    ``diffik_to_actuation``, ``diffik_saturation``) and
    ``diffik_actuation_timer``. The controller's ``step_times_us()`` gives,
    per control period, the DiffIK evaluation plus the tracking computation
    [us]; its ``parts`` dict holds the systems and the collision model.
    There is no obstacle constraint system (the second element is None).
    """
    b, scenario, arm = wiring.builder, wiring.scenario, wiring.arm
    config = wiring.options.get("config") or DiffIkConfig()
    n = arm.num_joints
    period = scenario.control_period
    horizon = config.collision_horizon or period
    model = make_collision_model(scenario, config.influence_margin)
    nominal = model.nominal_positions(scenario)
    tip = model.arm.tip_frame

    diffik = b.AddNamedSystem("diffik", make_diffik_system(model, scenario, config))
    inputs = b.AddNamedSystem(
        "diffik_inputs",
        DiffIkInputs(
            model.plant,
            tip,
            tip.scoped_name().to_string(),
            model.arm_position_indices,
            model.obstacle_position_indices,
            model.parked,
            nominal,
            config.position_gain,
            config.max_ee_speed,
            lookahead=horizon if config.predict_obstacles else 0.0,
        ),
    )
    posture = b.AddNamedSystem("diffik_nominal_posture", ConstantVectorSource(nominal))
    sampler = b.AddNamedSystem("diffik_sampler", DiffIkSampler(n, period, model.command_order))
    timer = b.AddNamedSystem(
        "diffik_actuation_timer", TimedPassThrough(wiring.actuation_input_port.size())
    )
    kp, kd = config.tracking_gains(n)
    integrator, _ = add_joint_tracking(
        dataclasses.replace(wiring, actuation_input_port=timer.get_input_port()), "diffik", kp, kd
    )

    b.Connect(wiring.state_port, inputs.get_state_input_port())
    b.Connect(wiring.reference_port, inputs.get_ee_reference_input_port())
    b.Connect(wiring.obstacles_port, inputs.get_obstacles_input_port())
    b.Connect(inputs.get_position_output_port(), diffik.get_input_port_position())
    b.Connect(posture.get_output_port(), diffik.get_input_port_nominal_posture())
    b.Connect(
        inputs.get_desired_cartesian_velocities_output_port(),
        diffik.get_input_port_desired_cartesian_velocities(),
    )
    b.Connect(diffik.get_output_port_commanded_velocity(), sampler.get_diffik_velocity_input_port())
    b.Connect(wiring.state_port, sampler.get_state_input_port())
    b.Connect(wiring.reference_port, sampler.get_ee_reference_input_port())
    b.Connect(
        sampler.get_commanded_velocity_output_port(),
        integrator.get_commanded_velocity_input_port(),
    )
    b.Connect(timer.get_output_port(), wiring.actuation_input_port)

    def step_times():
        return combine_step_times_us(
            period, sampler.sample_times(), sampler.step_ns(), timer.sample_times(), timer.step_ns()
        )

    controller = DiffIkController(
        actuation_port=timer.get_output_port(),
        status_port=sampler.get_status_output_port(),
        redundancy=n - 3,
        step_times=step_times,
        solve_times=lambda: sampler.step_ns() / 1000.0,
        parts={
            "diffik": diffik,
            "inputs": inputs,
            "sampler": sampler,
            "integrator": integrator,
            "timer": timer,
            "collision_model": model,
        },
    )
    return controller, None
