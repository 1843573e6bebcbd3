"""Bad scenarios are refused before simulating, naming the field and the value."""

import pytest

from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.errors import InvalidModelError, ScenarioError
from oac_drake.scenarios.scenario import ObstacleConfig, load_scenario, scenario_from_dict

BASE = load_scenario("elbow_sphere")


def test_waypoint_out_of_reach():
    with pytest.raises(ScenarioError, match=r"waypoints\[0\].*reaches 0\.946"):
        build_scenario_diagram(BASE.replace(waypoints=[[1.4, 0.0, 0.6]]), "adaptive")


def test_obstacle_overlapping_the_base():
    obstacle = ObstacleConfig(center=[0.12, 0.0, 0.08], radius=0.05, soi_radius=0.1)
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.center.*base"):
        build_scenario_diagram(BASE.replace(obstacles=[obstacle]), "adaptive")


def test_missing_model_file_names_its_path(tmp_path):
    missing = tmp_path / "nowhere.urdf"
    with pytest.raises(InvalidModelError, match="nowhere.urdf"):
        build_scenario_diagram(BASE.replace(arm_model=str(missing)), "adaptive")


def test_model_that_is_not_a_chain_names_its_path(tmp_path):
    path = tmp_path / "branch.urdf"
    link = '<link name="{0}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'  # noqa: E501
    joint = '<joint name="{0}" type="revolute"><parent link="base"/><child link="{1}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'  # noqa: E501
    path.write_text(
        '<robot name="branch">'
        + link.format("base")
        + link.format("a")
        + link.format("ee")
        + joint.format("j1", "a")
        + joint.format("j2", "ee")
        + "</robot>"
    )
    with pytest.raises(InvalidModelError, match="branch.urdf"):
        build_scenario_diagram(BASE.replace(arm_model=str(path), initial_positions=[0, 0]), "none")


@pytest.mark.parametrize(
    "field, value, allowed",
    [
        ("position_noise", -1.0, ">= 0"),
        ("actuation_delay_steps", 1.5, "integer"),
        ("torque_saturation", "yes", "true or false"),
        ("payload_mass", -2.0, ">= 0"),
        ("start_delay", "soon", "number"),
    ],
)
def test_fault_fields_are_checked(field, value, allowed):
    data = dict(BASE.to_dict(), **{field: value})
    with pytest.raises(ScenarioError, match=field) as raised:
        scenario_from_dict(data)
    assert allowed in str(raised.value)
    assert repr(value) in str(raised.value) or str(value) in str(raised.value)
