"""Adding a serial-chain arm to a MultibodyPlant and describing its chain."""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    Frame,
    ModelInstanceIndex,
    PrismaticJoint,
    RevoluteJoint,
    RigidBody,
)
from pydrake.systems.framework import Context

from oac_drake.core.forward_kinematics import SerialChainKinematics
from oac_drake.core.link_segments import LinkSegments
from oac_drake.errors import InvalidModelError
from oac_drake.model.chain import (
    check_chain_joint,
    find_frame,
    instance_indices,
    order_chain,
    tip_off_the_chain,
    weld_base,
    welded_bodies,
)
from oac_drake.model.robots import model_not_found, robot_spec
from oac_drake.model.urdf_copy import loadable_source
from oac_drake.model.urdf_limits import check_urdf_limits

DEFAULT_ARM_MODEL = "oac_arm7"
UNNAMED_MODEL = "the model"  # arm_kinematics' name for a model of no given source
#: What :func:`add_arm` loaded each instance from and its link volumes' settings, per plant
#: (weak), for a later arm_kinematics.
_ADDED_FROM: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def default_arm_path() -> Path:
    """Path of the 7-DOF arm shipped with oac-drake."""
    return Path(str(resources.files("oac_drake") / "model" / "data" / "oac_arm7.urdf"))


@dataclass(frozen=True)
class ArmKinematics:
    """What the method needs to know of a serial chain in a plant (eq. 17 in docs/method.md).

    Joint i (0-based, chain order) moves body ``bodies[i]``; its origin is the
    chain point X_i, fixed in that body at ``joint_origins_in_body[i]``, and its
    axis is ``joint_axes_in_body[i]`` in that body's frame. The tip X_{n+1} is
    the origin of ``tip_frame``, fixed in the last body at ``tip_in_body``.
    Link i is the segment X_i -> X_{i+1}, rigidly attached to ``bodies[i]``.

    ``position_indices[i]`` and ``velocity_indices[i]`` locate joint i in the
    model instance's own position and velocity vectors (the order of the plant's
    per-instance state port), so chain-order arrays map to port order.

    ``model_source`` is the file the model was loaded from (what the default
    gains recognise the shipped arm by, :func:`is_shipped_arm`), and ``home`` a configuration in
    chain order that the gains are derived around: a registry arm's ``q0``,
    else None (the middle of the joint limits is used).

    ``link_segments`` are the link volumes the critical points are taken on:
    capsules fixed on the links (see :mod:`oac_drake.model.link_volumes`), or
    None for the chain's own segments X_i X_{i+1} with radius 0.
    """

    plant: MultibodyPlant
    model_instance: ModelInstanceIndex
    joints: tuple[RevoluteJoint | PrismaticJoint, ...]
    bodies: tuple[RigidBody, ...]
    joint_origins_in_body: np.ndarray
    joint_axes_in_body: np.ndarray
    prismatic: np.ndarray
    tip_frame: Frame
    tip_in_body: np.ndarray
    position_indices: np.ndarray
    velocity_indices: np.ndarray
    forward: SerialChainKinematics
    model_source: str = ""
    home: np.ndarray | None = None
    link_segments: LinkSegments | None = None

    @property
    def num_joints(self) -> int:
        """n, the number of joints (and links) of the chain."""
        return len(self.joints)

    def chain_points(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """World chain points X (n+1, 3) and joint axes (n, 3) in ``context``.

        ``context`` is a context of :attr:`plant` whose positions are set.
        Drake computes these; :attr:`forward` gives the same from joint angles
        alone at half the cost, for the per-step path.
        """
        poses = np.array(
            [self.plant.EvalBodyPoseInWorld(context, b).GetAsMatrix34() for b in self.bodies]
        )
        rotations, translations = poses[:, :, :3], poses[:, :, 3]
        points = np.empty((self.num_joints + 1, 3))
        points[:-1] = translations + np.einsum("nij,nj->ni", rotations, self.joint_origins_in_body)
        points[-1] = translations[-1] + rotations[-1] @ self.tip_in_body
        axes = np.einsum("nij,nj->ni", rotations, self.joint_axes_in_body)
        return points, axes

    def chain_points_at(self, positions: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`chain_points` at joint angles given in chain order.

        Makes a context of its own each call: for set-up and analysis, not for
        a per-step path (there, keep a context and call :meth:`chain_points`).
        """
        context = self.plant.CreateDefaultContext()
        q = np.zeros(self.num_joints)
        q[self.position_indices] = positions
        self.plant.SetPositions(context, self.model_instance, q)  # type: ignore[arg-type]  # pydrake stub
        return self.chain_points(context)

    def state_selectors(self) -> tuple[slice | np.ndarray, slice | np.ndarray]:
        """Selectors of q and v, in chain order, from the instance's [q; v] state.

        Plain slices (which give views) when the instance's order is the chain
        order, as it is for the shipped arm; index arrays otherwise.
        """
        n = self.num_joints
        chain = np.arange(n)
        if np.array_equal(self.position_indices, chain) and np.array_equal(
            self.velocity_indices, chain
        ):
            return slice(0, n), slice(n, 2 * n)
        return self.position_indices, n + self.velocity_indices

    def signature(self) -> tuple:
        """Its joints' names and position limits: what row sources record of their arm."""
        lower, upper = self.lower_position_limits(), self.upper_position_limits()
        return tuple(
            (joint.name(), float(lo), float(hi))
            for joint, lo, hi in zip(self.joints, lower, upper, strict=True)
        )

    def lower_position_limits(self) -> np.ndarray:
        """Joint position lower limits in chain order."""
        return np.array([j.position_lower_limits()[0] for j in self.joints])

    def upper_position_limits(self) -> np.ndarray:
        """Joint position upper limits in chain order."""
        return np.array([j.position_upper_limits()[0] for j in self.joints])

    def velocity_limits(self) -> np.ndarray:
        """Joint velocity limits (upper) in chain order."""
        return np.array([j.velocity_upper_limits()[0] for j in self.joints])

    def actuation_indices(self) -> np.ndarray:
        """For each chain joint, its index in the instance's actuation vector.

        Raises:
            InvalidModelError: a joint of the chain has no actuator.
        """
        plant = self.plant
        joint_to_actuator = {
            plant.get_joint_actuator(index).joint().index(): position
            for position, index in enumerate(plant.GetJointActuatorIndices(self.model_instance))
        }
        missing = [j.name() for j in self.joints if j.index() not in joint_to_actuator]
        if missing:
            raise InvalidModelError(
                f"{self.model_source or 'the model'}: joints without an actuator: {missing} "
                "(an actuator needs an effort limit > 0: Drake skips a joint's transmission "
                "at effort 0)"
            )
        return np.array([joint_to_actuator[j.index()] for j in self.joints])

    def joint_inertias(self, samples: int = 16, seed: int = 0) -> np.ndarray:
        """Typical diagonal of the arm's joint-space mass matrix, chain order.

        The median over ``samples`` configurations drawn within the joint
        limits (at most +-pi), with a fixed seed: one pose where an axis runs
        through the arm does not decide it. For gains derived from the arm's
        own inertia [kg m^2 for revolute joints, kg for prismatic ones].
        """
        plant, n = self.plant, self.num_joints
        lower = np.maximum(self.lower_position_limits(), -np.pi)
        upper = np.minimum(self.upper_position_limits(), np.pi)
        columns = np.array([joint.velocity_start() for joint in self.joints])
        context = plant.CreateDefaultContext()
        q = plant.GetPositions(context, self.model_instance)
        diagonals = np.empty((samples, n))
        for i, chain_q in enumerate(
            np.random.default_rng(seed).uniform(lower, upper, (samples, n))
        ):
            q[self.position_indices] = chain_q
            plant.SetPositions(context, self.model_instance, q)
            diagonals[i] = np.diag(plant.CalcMassMatrix(context))[columns]
        return np.median(diagonals, axis=0)

    def home_positions(self) -> np.ndarray:
        """:attr:`home`, or the middle of the joint limits (at most +-pi), chain order."""
        if self.home is not None:
            return np.array(self.home, dtype=float)
        lower = np.maximum(self.lower_position_limits(), -np.pi)
        upper = np.minimum(self.upper_position_limits(), np.pi)
        return 0.5 * (lower + upper)

    def effort_limits(self) -> np.ndarray:
        """Actuator effort limits in chain order (inf for unactuated joints)."""
        limits = np.full(self.num_joints, np.inf)
        for actuator_index in self.plant.GetJointActuatorIndices(self.model_instance):
            actuator = self.plant.get_joint_actuator(actuator_index)
            for i, joint in enumerate(self.joints):
                if actuator.joint().index() == joint.index():
                    limits[i] = actuator.effort_limit()
        return limits


def _add_packages(package_map, source: str) -> None:
    """Registers the ROS packages a user's model may refer to as package://."""
    try:
        package_map.PopulateFromRosPackagePath()
    except RuntimeError as error:
        raise InvalidModelError(f"ROS_PACKAGE_PATH is unusable: {error}") from error
    if "://" in source and not source.startswith("file://"):
        return  # a package:// (or remote) URL: only the package map resolves it
    for folder in Path(source.removeprefix("file://")).resolve().parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            try:
                package_map.AddPackageXml(str(manifest))
            except RuntimeError:  # a package of that name is known already
                continue


def add_arm(
    plant: MultibodyPlant,
    model: str | Path | None = None,
    *,
    base_frame: str | None = None,
    tip_frame: str = "ee",
    X_WBase: RigidTransform | None = None,
    model_name: str | None = None,
    finalize: bool = True,
    tip_in_body: tuple[str, Sequence[float]] | None = None,
    link_volumes: str = "auto",
) -> tuple[ModelInstanceIndex, ArmKinematics | None]:
    """Adds an arm model to ``plant`` and welds its base to the world.

    Args:
        plant: a plant that is not finalized yet.
        model: a URDF/SDF path, a ``package://`` or ``file://`` URL, a name of
            :data:`~oac_drake.model.robots.ROBOTS` (``"panda"``; needs
            ``pip install 'oac-drake[robots]'``), or None for the shipped
            7-DOF arm. ``package://`` references (in the URL or in the model's
            meshes) resolve through ``ROS_PACKAGE_PATH`` and the
            ``package.xml`` files in the model file's folder and the folders
            above it, as in a ROS description package. A URDF with STL or DAE
            meshes, which Drake cannot read, and a registry arm are loaded
            from a processed copy in ``$XDG_CACHE_HOME/oac-drake`` (or
            ``~/.cache/oac-drake``), meshes converted to OBJ once per source
            content (see :mod:`oac_drake.model.urdf_copy`).
        base_frame: the frame to weld; defaults to the model's root body frame.
        tip_frame: name of the end-effector frame, the chain's last point. For
            a registry arm whose model lacks a frame of this name (such as the
            default ``"ee"``), it is added at the registry's tip.
        X_WBase: pose of the base in the world; identity if None.
        model_name: rename the model instance (to add two copies of an arm).
        finalize: finalize the plant and describe the chain. Pass False to add
            more to the plant first; then call :func:`arm_kinematics` after
            ``plant.Finalize()`` (Drake knows joint indices only then), and the
            second element returned is None.
        tip_in_body: (body name, position in that body's frame [m]): add the
            frame ``tip_frame`` there, for a model without a frame at its
            flange or tool point; the file is not edited.
        link_volumes: what the critical points are taken on (see
            :func:`~oac_drake.model.link_volumes.attach_link_volumes`):
            "auto" (capsules fitted to the collision geometry, except for the
            shipped arm, whose chain is exact), "capsules" or "chain"; with
            ``finalize=False``, for the arm :func:`arm_kinematics` describes
            later.

    Raises:
        InvalidModelError: the file is missing, cannot be parsed, or is not a
            serial chain.
        InvalidFrameError: ``base_frame`` or ``tip_frame`` does not exist.
    """
    if plant.is_finalized():
        raise InvalidModelError("add_arm needs a plant that is not finalized yet")
    parser = Parser(plant, model_name) if model_name else Parser(plant)
    robot = robot_spec(model)
    source = str(robot.urdf_path() if robot else default_arm_path() if model is None else model)
    _add_packages(parser.package_map(), source)
    if "://" not in source and not Path(source).is_file():
        raise InvalidModelError(model_not_found(source))
    check_urdf_limits(source, parser.package_map(), robot.fixed_joints if robot else ())
    # Messages and model_source name the user's file, not a processed copy's.
    loadable = loadable_source(source, parser.package_map(), robot)
    try:
        if "://" in loadable:
            instances = parser.AddModelsFromUrl(loadable)
        else:
            instances = parser.AddModels(Path(loadable))
    except RuntimeError as error:
        raise InvalidModelError(f"cannot load arm model {source}: {error}") from error
    if len(instances) != 1:
        raise InvalidModelError(
            f"arm model {source} must hold exactly one model; it holds {len(instances)}"
        )
    (instance,) = instances
    weld_base(plant, instance, base_frame, X_WBase, source)
    if robot and tip_in_body is None and not plant.HasFrameNamed(tip_frame, instance):
        tip_in_body = (robot.tip_body, robot.tip_offset)
    if tip_in_body is not None:
        body = find_frame(plant, instance, tip_in_body[0], source).body()
        X_BT = RigidTransform(np.asarray(tip_in_body[1], float))  # type: ignore[arg-type]  # pydrake stub
        plant.AddFrame(FixedOffsetFrame(tip_frame, body.body_frame(), X_BT))
    find_frame(plant, instance, tip_frame, source)
    loaded_from = robot.name if robot else source
    volumes = (link_volumes, model, base_frame, tip_frame, tip_in_body)
    if not finalize:
        from oac_drake.model.link_volumes import prefit_link_volumes

        prefit_link_volumes(*volumes)
        _ADDED_FROM.setdefault(plant, {})[int(instance)] = (loaded_from, volumes)
        return instance, None
    plant.Finalize()
    return instance, _with_volumes(arm_kinematics(plant, instance, tip_frame, loaded_from), volumes)


def _with_volumes(arm: ArmKinematics, volumes: tuple) -> ArmKinematics:
    # link_volumes fits its capsules with add_arm, in a plant of its own.
    from oac_drake.model.link_volumes import attach_link_volumes

    return attach_link_volumes(arm, *volumes)


def arm_kinematics(
    plant: MultibodyPlant,
    model_instance: ModelInstanceIndex,
    tip_frame: str = "ee",
    source: str = UNNAMED_MODEL,
) -> ArmKinematics:
    """Describes the serial chain of ``model_instance`` in a finalized plant.

    ``source`` names the model: a registry name or a file ("oac_arm7": the
    shipped arm) sets its ``model_source`` and ``home``. Left at its default,
    an instance :func:`add_arm` added to this plant takes what it was loaded
    from (the shipped arm keeps its hand-tuned gains, a registry arm its
    home) and the link volumes its ``link_volumes`` asked for, as with
    ``finalize=True``.

    Raises:
        InvalidModelError: the moving joints do not form one serial chain of
            revolute or prismatic joints ending at ``tip_frame``.
        InvalidFrameError: ``tip_frame`` does not exist.
    """
    if not plant.is_finalized():
        raise InvalidModelError("arm_kinematics needs a finalized plant")
    added = _ADDED_FROM.get(plant, {}).get(int(model_instance)) if source == UNNAMED_MODEL else None
    arm = _chain_of(plant, model_instance, tip_frame, added[0] if added else source)
    return arm if added is None else _with_volumes(arm, added[1])


def _chain_of(
    plant: MultibodyPlant, model_instance: ModelInstanceIndex, tip_frame: str, source: str
) -> ArmKinematics:
    """:func:`arm_kinematics`' chain, without link volumes."""
    joints = [
        plant.get_joint(index)
        for index in plant.GetJointIndices(model_instance)
        if plant.get_joint(index).num_velocities() > 0
    ]
    if not joints:
        raise InvalidModelError(f"{source} has no moving joints")
    for joint in joints:
        check_chain_joint(joint, source)
    ordered = order_chain(plant, joints, source)
    tip = find_frame(plant, model_instance, tip_frame, source)
    last_body = ordered[-1].child_body()
    if tip.body().index() not in welded_bodies(plant, last_body):
        raise InvalidModelError(tip_off_the_chain(plant, ordered, tip, tip_frame, source))
    model_file, home = _model_file_and_home(source)
    context = plant.CreateDefaultContext()
    origins, axes, fixed, joint_axes = [], [], [], []
    previous = plant.world_frame()
    for joint in ordered:
        # F_i and the previous M are welded together, so this is constant.
        fixed.append(
            plant.CalcRelativeTransform(context, previous, joint.frame_on_parent()).GetAsMatrix4()
        )
        previous = joint.frame_on_child()
        body = joint.child_body()
        X_BM = plant.CalcRelativeTransform(context, body.body_frame(), joint.frame_on_child())
        axis_M = (
            joint.revolute_axis() if isinstance(joint, RevoluteJoint) else joint.translation_axis()
        )
        origins.append(X_BM.translation())
        axes.append(X_BM.rotation().matrix() @ axis_M)  # type: ignore[misc, operator]  # pydrake stub
        joint_axes.append(axis_M)
    X_BT = plant.CalcRelativeTransform(context, last_body.body_frame(), tip)
    prismatic = np.array([isinstance(j, PrismaticJoint) for j in ordered])
    forward = SerialChainKinematics(
        np.array(fixed),
        np.array(joint_axes),
        prismatic,
        plant.CalcRelativeTransform(context, previous, tip).translation(),
    )
    position_indices, velocity_indices = instance_indices(plant, model_instance, ordered)
    return ArmKinematics(
        plant=plant,
        model_instance=model_instance,
        joints=tuple(ordered),
        bodies=tuple(j.child_body() for j in ordered),
        joint_origins_in_body=np.array(origins),
        joint_axes_in_body=np.array(axes),
        prismatic=prismatic,
        tip_frame=tip,
        tip_in_body=X_BT.translation().copy(),  # type: ignore[arg-type]  # pydrake stub
        position_indices=position_indices,
        velocity_indices=velocity_indices,
        forward=forward,
        model_source=model_file,
        home=home,
    )


def _model_file_and_home(source: str) -> tuple[str, np.ndarray | None]:
    """The model file ``source`` names (a registry name, the shipped arm's, a path) and its home."""
    robot = robot_spec(source)
    if robot is not None:
        return str(robot.urdf_path()), np.array(robot.q0, dtype=float)
    if source == DEFAULT_ARM_MODEL:
        return str(default_arm_path()), None
    return source, None


def is_shipped_arm(arm: ArmKinematics) -> bool:
    """Whether ``arm`` was loaded from the shipped ``oac_arm7`` model file."""
    try:
        return Path(arm.model_source).resolve() == default_arm_path().resolve()
    except (OSError, ValueError):
        return False
