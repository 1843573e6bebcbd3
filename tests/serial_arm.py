"""Small serial-chain URDF arms for tests: n revolute joints, capsule links."""

from __future__ import annotations

from pathlib import Path

#: Joint axes, repeated along the chain: a yaw then alternating pitch/yaw.
AXES = ("0 0 1", "0 1 0", "0 0 1", "0 -1 0")
BASE_HEIGHT = 0.15


def _inertial(mass: float, length: float, radius: float) -> str:
    side = mass * (3 * radius**2 + length**2) / 12.0
    axial = mass * radius**2 / 2.0
    return (
        f'<inertial><origin xyz="0 0 {length / 2}"/><mass value="{mass}"/>'
        f'<inertia ixx="{side:.6e}" ixy="0" ixz="0" iyy="{side:.6e}" iyz="0" izz="{axial:.6e}"/>'
        "</inertial>"
    )


def _link(name: str, length: float, radius: float, mass: float) -> str:
    return (
        f'<link name="{name}">{_inertial(mass, length, radius)}'
        f'<collision><origin xyz="0 0 {length / 2}"/><geometry>'
        f'<drake:capsule radius="{radius}" length="{length}"/></geometry></collision></link>'
    )


def serial_arm_urdf(num_joints: int, reach: float = 1.1, axes: tuple[str, ...] = AXES) -> str:
    """The URDF text of a straight-up serial arm of ``num_joints`` revolute joints.

    Links share ``reach`` equally, get thinner and lighter towards the tip, and
    carry capsule collision geometry; the base is a short cylinder and the
    end-effector frame is ``ee``, at the tip of the last link. Joint i turns
    about ``axes[i % len(axes)]``.
    """
    length = reach / num_joints
    parts = [
        '<link name="base"><inertial><mass value="5"/>'
        '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>'
        f'<collision><origin xyz="0 0 {BASE_HEIGHT / 2}"/><geometry>'
        f'<cylinder radius="0.1" length="{BASE_HEIGHT}"/></geometry></collision></link>'
    ]
    parent, offset = "base", BASE_HEIGHT
    for i in range(num_joints):
        child = f"link{i + 1}"
        radius = 0.06 - 0.02 * i / max(num_joints - 1, 1)
        mass = 4.0 - 3.0 * i / max(num_joints - 1, 1)
        parts.append(_link(child, length, radius, mass))
        parts.append(
            f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {offset}"/>'
            f'<axis xyz="{axes[i % len(axes)]}"/>'
            '<limit lower="-2.9" upper="2.9" effort="150" velocity="2"/>'
            '<dynamics damping="0.5"/></joint>'
            f'<transmission name="joint{i + 1}_trans">'
            "<type>transmission_interface/SimpleTransmission</type>"
            f'<joint name="joint{i + 1}"/><actuator name="joint{i + 1}_motor">'
            "<mechanicalReduction>1</mechanicalReduction></actuator></transmission>"
        )
        parent, offset = child, length
    parts.append(
        '<link name="ee"/><joint name="ee_joint" type="fixed">'
        f'<parent link="{parent}"/><child link="ee"/><origin xyz="0 0 {length}"/></joint>'
    )
    return (
        f'<?xml version="1.0"?><robot name="serial_arm{num_joints}" '
        f'xmlns:drake="http://drake.mit.edu">{"".join(parts)}</robot>'
    )


def write_serial_arm(folder: Path, num_joints: int) -> Path:
    """Writes :func:`serial_arm_urdf` to ``folder``; returns the file's path."""
    path = Path(folder) / f"serial_arm{num_joints}.urdf"
    path.write_text(serial_arm_urdf(num_joints))
    return path


#: A bent start pose (the first n values for an n-joint arm).
BENT_START = (0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0, 0.3, 0.0, -0.3)


def side_move_scenario(folder: Path, num_joints: int, duration: float):
    """A scenario of the serial arm written to ``folder``: from a bent start, 0.2 m sideways.

    The move takes 1.5 s after 0.3 s at rest; the run lasts ``duration`` [s].
    """
    import numpy as np
    from pydrake.multibody.plant import MultibodyPlant

    from oac_drake.model import add_arm
    from oac_drake.scenarios.scenario import Scenario

    path = write_serial_arm(folder, num_joints)
    q0 = list(BENT_START[:num_joints])
    start = add_arm(MultibodyPlant(0.001), path)[1].chain_points_at(np.array(q0))[0][-1]
    return Scenario(
        name=f"serial{num_joints}",
        arm_model=str(path),
        tip_frame="ee",
        initial_positions=q0,
        waypoints=[list(start + [0.0, 0.2, 0.0])],
        durations=[1.5],
        start_delay=0.3,
        duration=duration,
    )
