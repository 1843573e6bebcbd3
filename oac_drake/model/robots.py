"""Published arm models loadable by name, from the ``example-robot-data`` package."""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from oac_drake.errors import InvalidModelError

#: The package that ships the models, and the extra of oac-drake that installs it.
ROBOT_DATA_DISTRIBUTION = "example-robot-data"
ROBOTS_EXTRA_HINT = "pip install 'oac-drake[robots]'"


@dataclass(frozen=True)
class RobotSpec:
    """A published arm: where its URDF is and what the model does not say.

    Attributes:
        name: registry name, as passed to :func:`~oac_drake.model.add_arm`.
        description: maker and model.
        urdf: path of the URDF inside the ``example-robot-data`` share folder.
        tip_body: body the tip frame is fixed in.
        tip_offset: the tip's position in ``tip_body``'s frame [m]: the flange
            or tool point.
        q0: home configuration in chain order [rad]: inside the joint limits,
            away from singularities, the end effector in front of the base.
        fixed_joints: joints outside the arm chain (gripper fingers), made
            fixed in the processed copy at their zero position.
    """

    name: str
    description: str
    urdf: str
    tip_body: str
    tip_offset: tuple[float, float, float]
    q0: tuple[float, ...]
    fixed_joints: tuple[str, ...] = ()

    @property
    def num_joints(self) -> int:
        """Joints of the arm chain."""
        return len(self.q0)

    def urdf_path(self) -> Path:
        """The installed URDF file.

        Raises:
            InvalidModelError: ``example-robot-data`` is not installed, or its
                installation lacks this model.
        """
        path = robot_data_root() / self.urdf
        if not path.is_file():
            raise InvalidModelError(
                f"arm {self.name!r}: {path} is missing from the installed "
                f"{ROBOT_DATA_DISTRIBUTION}; reinstall it ({ROBOTS_EXTRA_HINT})"
            )
        return path


ROBOTS: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in (
        RobotSpec(
            name="panda",
            description="Franka Emika Panda, 7-DOF",
            urdf="robots/panda_description/urdf/panda.urdf",
            tip_body="panda_hand_tcp",
            tip_offset=(0.0, 0.0, 0.0),
            q0=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
            fixed_joints=("panda_finger_joint1", "panda_finger_joint2"),
        ),
        RobotSpec(
            name="xarm7",
            description="UFactory xArm7, 7-DOF",
            urdf="robots/xarm_description/urdf/xarm7.urdf",
            tip_body="link_eef",
            tip_offset=(0.0, 0.0, 0.0),
            q0=(0.0, -0.4, 0.0, 1.1, 0.0, 1.5, 0.0),
        ),
        RobotSpec(
            name="ur5",
            description="Universal Robots UR5, 6-DOF",
            urdf="robots/ur_description/urdf/ur5_robot.urdf",
            tip_body="tool0",
            tip_offset=(0.0, 0.0, 0.0),
            q0=(0.0, -1.8, 1.8, -1.57, -1.57, 0.0),
        ),
        RobotSpec(
            name="z1",
            description="Unitree Z1, 6-DOF",
            urdf="robots/z1_description/urdf/z1.urdf",
            # The model has no flange frame: the gripper stator mounts 51 mm
            # along link06's x axis.
            tip_body="link06",
            tip_offset=(0.051, 0.0, 0.0),
            q0=(0.0, 1.2, -1.2, -0.3, 0.0, 0.0),
            fixed_joints=("jointGripper",),
        ),
    )
}


def robot_names() -> list[str]:
    """Names of the registry's arms."""
    return sorted(ROBOTS)


def robot_spec(model) -> RobotSpec | None:
    """The registry entry ``model`` names, or None if it is not a bare registry name.

    A name has no path separator and no suffix; anything else is a path or
    URL and is left to the caller.
    """
    if not isinstance(model, str) or "/" in model or "\\" in model or "." in model:
        return None
    return ROBOTS.get(model)


def robot_data_root() -> Path:
    """The installed ``share/example-robot-data`` folder (a cmeel prefix).

    Raises:
        InvalidModelError: ``example-robot-data`` is not installed.
    """
    try:
        distribution = importlib.metadata.distribution(ROBOT_DATA_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise InvalidModelError(
            f"the registry arms ({', '.join(robot_names())}) need the "
            f"{ROBOT_DATA_DISTRIBUTION} package, which is not installed: {ROBOTS_EXTRA_HINT}"
        ) from None
    for file in distribution.files or ():
        if file.name == "package.xml" and file.parent.name == "example-robot-data":
            return Path(str(distribution.locate_file(file))).parent
    raise InvalidModelError(
        f"the installed {ROBOT_DATA_DISTRIBUTION} has no share/example-robot-data "
        f"folder; reinstall it ({ROBOTS_EXTRA_HINT})"
    )


def registry_name_of(source: str) -> str | None:
    """The registry arm whose installed model file ``source`` is, or None."""
    try:
        path = Path(source).resolve()
        root = robot_data_root().resolve()
    except (InvalidModelError, OSError, ValueError):
        return None
    for spec in ROBOTS.values():
        if (root / spec.urdf).resolve() == path:
            return spec.name
    return None


def fixed_joints_hint(source: str) -> str:
    """What to do about joints that branch a chain or move past its tip (a gripper's)."""
    hint = "make those joints fixed in the model"
    name = registry_name_of(source)
    if name is not None:
        hint += (
            f", or load the arm by its registry name ({name!r}: add_arm(plant, {name!r}), "
            f"or arm_model: {name} in a scenario), which fixes its gripper's joints"
        )
    return hint


def model_not_found(source: str) -> str:
    """Why ``source`` loads nothing; a bare name is taken for a mistyped registry arm."""
    if robot_spec(source) is None and not any(c in source for c in "/\\."):
        return (
            f"arm model {source!r} is neither a registry arm ({', '.join(robot_names())}) "
            "nor a model file; give one of those names or a URDF/SDF path"
        )
    return f"arm model file not found: {source}"
