"""A user's own URDF: what hand-written models leave out, and what the errors name."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.errors import InvalidModelError
from oac_drake.model import add_arm
from tests.serial_arm import serial_arm_urdf


def _write(tmp_path, text: str, name: str = "mine.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _without_transmissions(text: str) -> str:
    return re.sub(r"<transmission.*?</transmission>", "", text)


def test_a_urdf_without_transmissions_gets_an_actuator_on_every_joint(tmp_path):
    path = _write(tmp_path, _without_transmissions(serial_arm_urdf(7)))
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, path)
    assert arm is not None
    assert sorted(arm.actuation_indices()) == list(range(7))
    assert arm.model_source == str(path)  # the user's file, not the processed copy
    assert np.isclose(arm.effort_limits(), 150.0).all()


def test_a_joint_at_zero_effort_is_named_with_why_it_has_no_actuator(tmp_path):
    text = serial_arm_urdf(7).replace('effort="150"', 'effort="0"', 1)
    path = _write(tmp_path, text)
    _, arm = add_arm(MultibodyPlant(0.001), path)
    with pytest.raises(InvalidModelError, match=r"mine\.urdf: joints without an actuator.*effort"):
        arm.actuation_indices()


def test_a_urdf_that_joins_its_base_to_a_world_link_loads_where_it_put_it(tmp_path):
    text = serial_arm_urdf(7).replace(
        '<link name="base">',
        '<link name="world"/><joint name="world_joint" type="fixed"><parent link="world"/>'
        '<child link="base"/><origin xyz="0.3 0 0"/></joint><link name="base">',
    )
    path = _write(tmp_path, text)
    _, arm = add_arm(MultibodyPlant(0.001), path)
    assert arm is not None
    points, _ = arm.chain_points_at(np.zeros(7))
    assert np.isclose(points[0][0], 0.3)  # the model's own base pose
    with pytest.raises(InvalidModelError, match="joins its base to the world itself"):
        add_arm(MultibodyPlant(0.001), path, X_WBase=RigidTransform([0, 0, 1.0]))
    with pytest.raises(InvalidModelError, match="joins its base to the world itself"):
        add_arm(MultibodyPlant(0.001), path, base_frame="base")


def test_errors_about_a_converted_model_name_the_users_file(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    trimesh.creation.icosphere(radius=0.05).export(tmp_path / "ball.stl")
    text = serial_arm_urdf(7).replace(
        '<link name="ee"/>',
        '<link name="ee"><visual><geometry><mesh filename="ball.stl"/></geometry></visual></link>',
    )
    path = _write(tmp_path, text)
    _, arm = add_arm(MultibodyPlant(0.001), path)
    assert arm is not None and arm.model_source == str(path)
    with pytest.raises(InvalidModelError, match=re.escape(str(path)) + " has no frame named 'tcp'"):
        add_arm(MultibodyPlant(0.001), path, tip_frame="tcp")


def test_a_registry_arm_loads_by_its_file_too():
    """Its meshes name package://example-robot-data, which its package.xml does not."""
    import importlib.metadata

    from oac_drake.model.robots import robot_spec

    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")

    ur5 = robot_spec("ur5")
    _, arm = add_arm(MultibodyPlant(0.001), ur5.urdf_path(), tip_frame=ur5.tip_body)
    assert arm is not None and arm.num_joints == 6


@pytest.mark.parametrize(
    ("name", "kwargs", "what"),
    [
        ("panda", {"tip_frame": "panda_hand_tcp"}, "mimics joint 'panda_finger_joint1'"),
        ("z1", {"tip_in_body": ("link06", (0.051, 0.0, 0.0))}, "['jointGripper'] move past"),
    ],
)
def test_a_registry_arm_by_its_file_with_its_gripper_says_to_load_it_by_name(name, kwargs, what):
    """Its gripper's joints branch the chain or move past the tip; the registry fixes them."""
    import importlib.metadata

    from oac_drake.model.robots import robot_spec

    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")

    with pytest.raises(InvalidModelError, match=re.escape(what)) as error:
        add_arm(MultibodyPlant(0.001), robot_spec(name).urdf_path(), **kwargs)
    assert f"add_arm(plant, {name!r})" in str(error.value)
    _, arm = add_arm(MultibodyPlant(0.001), name)  # as the message says
    assert arm is not None


def test_a_mimic_joint_in_the_chain_is_refused_naming_both_joints(tmp_path):
    """Drake couples the two; the controllers would drive them as independent joints."""
    text = serial_arm_urdf(7).replace(
        '<joint name="joint4" type="revolute">',
        '<joint name="joint4" type="revolute"><mimic joint="joint2" multiplier="-2"/>',
    )
    with pytest.raises(InvalidModelError, match="'joint4' mimics joint 'joint2'"):
        add_arm(MultibodyPlant(0.001), _write(tmp_path, text))


@pytest.mark.parametrize(("effort", "warned"), [("5", True), ("150", False)])
def test_an_arm_too_weak_to_hold_its_start_pose_is_said_to_be(tmp_path, caplog, effort, warned):
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import Scenario

    text = serial_arm_urdf(7).replace('effort="150"', f'effort="{effort}"')
    scenario = Scenario(
        name="weak",
        arm_model=str(_write(tmp_path, text)),
        tip_frame="ee",
        initial_positions=[0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0],
        waypoints=[],
        durations=[],
        duration=0.1,
    )
    with caplog.at_level("WARNING", logger="oac_drake.diagrams.scenario_warnings"):
        build_scenario_diagram(scenario, "adaptive")
    said = [r.getMessage() for r in caplog.records if "against gravity" in r.getMessage()]
    assert bool(said) == warned
    if warned:  # joint 2 carries the most of the arm's weight at that pose
        assert "joint joint2 needs" in said[0] and "effort limit is 5 N m" in said[0]


def test_a_link_far_lighter_than_the_rest_is_named_as_such(tmp_path):
    from oac_drake.systems.default_gains import arm_samples

    text = serial_arm_urdf(7)
    last = text.rindex("<mass value=")
    end = text.index("</inertial>", last)
    light = (
        '<mass value="1e-6"/><inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>'
    )
    text = text[:last] + light + text[end:]
    _, arm = add_arm(MultibodyPlant(0.001), _write(tmp_path, text))
    with pytest.raises(InvalidModelError, match="ill-conditioned.*lightest joint"):
        arm_samples(arm)
