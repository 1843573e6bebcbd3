"""Scenario files: built-ins load, bad files are refused with the field named."""

import pytest
import yaml

from oac_drake.errors import ScenarioError
from oac_drake.scenarios.obstacle_config import ObstacleConfig
from oac_drake.scenarios.scenario import builtin_scenarios, load_scenario, scenario_from_dict
from oac_drake.scenarios.strict_yaml import read_yaml

BASE = load_scenario("elbow_sphere").to_dict()


def test_builtins_load():
    names = builtin_scenarios()
    for name in ("elbow_sphere", "two_spheres", "moving_sphere", "crowded"):
        assert name in names
        assert load_scenario(name).name == name


def test_file_round_trip(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(BASE))
    assert load_scenario(path) == load_scenario("elbow_sphere")


@pytest.mark.parametrize(
    "change, field",
    [
        ({"speed": 3}, "speed"),
        ({"duration": "long"}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"durations": [0.0]}, "durations[0]"),
        ({"overload_policy": "pray"}, "overload_policy"),
        ({"waypoints": [[0.1, 0.2]]}, "waypoints[0]"),
        ({"noise_seed": -1}, "noise_seed"),
    ],
)
def test_bad_fields_are_named(change, field):
    data = dict(BASE, **change)
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        scenario_from_dict(data)


def test_missing_field_is_named():
    data = dict(BASE)
    del data["duration"]
    with pytest.raises(ScenarioError, match="duration"):
        scenario_from_dict(data)


def test_obstacle_radius_larger_than_soi():
    data = dict(BASE, obstacles=[{"center": [0, 0, 1], "radius": 0.3, "soi_radius": 0.2}])
    with pytest.raises(ScenarioError, match="radius"):
        scenario_from_dict(data)


def test_unknown_obstacle_field():
    data = dict(
        BASE, obstacles=[{"center": [0, 0, 1], "radius": 0.1, "soi_radius": 0.2, "mass": 1}]
    )
    with pytest.raises(ScenarioError, match="mass"):
        scenario_from_dict(data)


def test_unknown_name_lists_builtins():
    with pytest.raises(ScenarioError, match="elbow_sphere"):
        load_scenario("no_such_scenario")


def test_a_relative_model_path_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    data = load_scenario("elbow_sphere").to_dict()
    data["arm_model"] = "models/my_arm.urdf"
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "mine.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.chdir(tmp_path)  # elsewhere than the file's folder
    scenario = load_scenario("scenarios/mine.yaml")
    assert scenario.arm_model == str((folder / "models" / "my_arm.urdf").resolve())
    data["arm_model"] = "package://somewhere/arm.urdf"  # URLs are left as they are
    (folder / "url.yaml").write_text(yaml.safe_dump(data))
    assert load_scenario(folder / "url.yaml").arm_model == "package://somewhere/arm.urdf"


def test_numbers_in_exponent_form_are_numbers(tmp_path):
    path = tmp_path / "numbers.yaml"
    path.write_text("a: 1e-3\nb: -2E+4\nc: 1.5e0\nd: '1e-3'\ne: 1e3x\nf: .5e-2\ng: 2.E0\n")
    assert read_yaml(path) == {
        "a": 0.001,
        "b": -20000.0,
        "c": 1.5,
        "d": "1e-3",
        "e": "1e3x",
        "f": 0.005,
        "g": 2.0,
    }


def test_a_shape_radius_must_bound_the_shape():
    box = dict(center=[0.25, 0.0, 0.1], kind="box", size=[0.3, 0.3, 0.2], soi_margin=0.05)
    bounding = ObstacleConfig(**box).physical_radius
    assert ObstacleConfig(**box, radius=bounding).physical_radius == bounding
    # A smaller radius would let the base-overlap check pass a box through the base.
    for radius in (float("nan"), -5.0, 0.001, 0.9 * bounding):
        with pytest.raises(ScenarioError, match="'radius' of a box"):
            ObstacleConfig(**box, radius=radius)


def test_a_sphere_refuses_fields_it_would_ignore():
    with pytest.raises(ScenarioError, match="not 'size'"):
        ObstacleConfig(center=[0.5, 0.0, 0.5], radius=0.1, soi_radius=0.2, size=[1.0, 2.0, 3.0])
    with pytest.raises(ScenarioError, match="not both"):
        ObstacleConfig(center=[0.5, 0.0, 0.5], radius=0.1, soi_radius=0.25, soi_margin=0.1)


@pytest.mark.parametrize("margin", [-0.01, float("nan")])
def test_a_sphere_margin_under_zero_is_named_as_the_margin(margin):
    """It was refused as radius > soi_radius, a field the user had not written."""
    with pytest.raises(ScenarioError, match="field 'soi_margin' of a sphere must be a distance"):
        ObstacleConfig(center=[0.5, 0.0, 0.5], radius=0.05, soi_margin=margin)


def test_a_sphere_given_by_its_margin_survives_a_copy_and_a_file():
    import dataclasses

    sphere = ObstacleConfig(center=[0.5, 0.0, 0.3], radius=0.05, soi_margin=0.03)
    assert dataclasses.replace(sphere, center=[0.4, 0.0, 0.3]).sphere_soi_radius == 0.08
    scenario = load_scenario("elbow_sphere").replace(obstacles=[sphere])
    again = scenario_from_dict(yaml.safe_load(yaml.safe_dump(scenario.to_dict())))
    assert again.obstacles[0].sphere_soi_radius == pytest.approx(0.08)


@pytest.mark.parametrize(
    "kind, size, bound",
    [
        ("box", [0.3, 0.1, 0.05], 0.5 * (0.3**2 + 0.1**2 + 0.05**2) ** 0.5),
        ("cylinder", [0.05, 0.2], (0.05**2 + 0.1**2) ** 0.5),
        ("capsule", [0.05, 0.2], 0.15),
    ],
)
def test_a_shape_radius_may_be_its_exact_bounding_sphere(kind, size, bound):
    shape = dict(center=[0.5, 0.0, 0.5], kind=kind, size=size, soi_margin=0.05)
    assert ObstacleConfig(**shape, radius=bound).physical_radius == bound
    with pytest.raises(ScenarioError, match=f"at least {bound:.4g} m"):
        ObstacleConfig(**shape, radius=0.99 * bound)


@pytest.mark.parametrize("name", ["two\nlines", "tab\there", "bell\x07"])
def test_a_name_is_one_printable_line(name):
    data = load_scenario("elbow_sphere").to_dict() | {"name": name}
    with pytest.raises(ScenarioError, match="field 'name'"):
        scenario_from_dict(data)


def test_an_obstacle_error_names_the_file_and_the_obstacle(tmp_path):
    data = load_scenario("elbow_sphere").to_dict()
    data["obstacles"] = data["obstacles"] + [
        {"center": [0.5, 0.3, 0.5], "kind": "box", "size": [0.1, 0.1], "soi_margin": 0.05}
    ]
    path = tmp_path / "bad_box.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r"bad_box\.yaml: obstacles\[1\]: field 'size'"):
        load_scenario(path)
