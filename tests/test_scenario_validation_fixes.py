"""Scenarios Drake cannot run, or that read other than written, are refused when loaded or built.

A capsule of length 0 and a one-pixel camera image would abort inside Drake;
YAML 1.1's sexagesimal, octal and yes/no forms would load other values than
YAML 1.2 readers see; an obstacle moving through the fixed base would charge
the arm with collisions it cannot avoid.
"""

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest

from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.errors import ScenarioError
from oac_drake.scenarios.obstacle_config import CameraConfig, ObstacleConfig
from oac_drake.scenarios.scenario import (
    arm_scenarios,
    builtin_scenarios,
    load_scenario,
)
from oac_drake.scenarios.strict_yaml import read_yaml

ELBOW = load_scenario("elbow_sphere")


def _capsule(length: float) -> ObstacleConfig:
    return ObstacleConfig(
        kind="capsule", center=[0.3, 0.2, 0.75], size=[0.05, length], soi_margin=0.1
    )


# --- capsules ---------------------------------------------------------------


def test_a_capsule_of_length_zero_is_refused_when_loaded(tmp_path):
    path = tmp_path / "flat_capsule.yaml"
    path.write_text(
        "name: flat\ninitial_positions: [0, 0.6, 0, -1.4, 0, 0.9, 0]\n"
        "waypoints: [[0.55, 0.3, 0.5]]\ndurations: [3.0]\nduration: 4.0\n"
        "obstacles:\n  - {kind: capsule, center: [0.3, 0.2, 0.75], size: [0.05, 0], "
        "soi_margin: 0.1}\n"
    )
    with pytest.raises(
        ScenarioError,
        match=r"flat_capsule\.yaml: obstacles\[0\]: a capsule's length .*must be > 0; "
        r"got 0\.0 \(for length 0 use a sphere",
    ):
        load_scenario(path)


@pytest.mark.parametrize("length", [0.0, -0.1])
def test_a_capsule_needs_a_positive_length(length):
    with pytest.raises(ScenarioError, match="capsule"):
        _capsule(length)


def test_a_capsule_of_positive_length_still_loads():
    obstacle = _capsule(1e-3)
    assert obstacle.physical_radius >= 0.05


# --- camera image size ------------------------------------------------------


@pytest.mark.parametrize("size", [{"width": 1}, {"height": 1}, {"width": 4097}])
def test_a_camera_image_is_2_to_4096_pixels_a_side(size):
    with pytest.raises(ScenarioError, match=r"'camera\.width' and 'camera\.height' .*\[2, 4096\]"):
        CameraConfig(position=[0.5, -1.4, 1.3], target=[0.4, 0.2, 0.6], **size)


def test_a_camera_error_names_the_file(tmp_path):
    path = tmp_path / "one_pixel.yaml"
    shipped = resources.files("oac_drake") / "scenarios" / "builtin" / "camera_ball.yaml"
    path.write_text(shipped.read_text().replace("width: 320", "width: 1"))
    with pytest.raises(ScenarioError, match=r"one_pixel\.yaml: field 'camera': .*got 1 x 240"):
        load_scenario(path)


def test_a_two_pixel_camera_builds():
    scenario = load_scenario("camera_ball")
    assert scenario.camera is not None
    small = dataclasses.replace(scenario.camera, width=2, height=2)
    build_scenario_diagram(scenario.replace(camera=small), "none", monitors=False)


# --- YAML 1.2 scalars -------------------------------------------------------


def test_scalars_read_as_yaml_1_2_core_schema(tmp_path):
    path = tmp_path / "scalars.yaml"
    path.write_text(
        "sexagesimal: 1:30\noctal_looking: 010\noctal: 0o10\nhex: 0x1f\n"
        "on: on\noff: off\nyes: yes\nno: no\ny: y\n"
        "t1: true\nt2: True\nt3: TRUE\nf1: false\nf2: FALSE\nmixed: tRUE\n"
        "plus_dot: +.5\nbinary: 0b11\ndate: 2001-12-14\nnull1: ~\nnull2: Null\n"
        "inf: -.inf\ngrouped: 1_000\n"
    )
    data = read_yaml(path)
    assert data.pop("inf") == -math.inf
    assert data == {
        "sexagesimal": "1:30",
        "octal_looking": 10,
        "octal": 8,
        "hex": 31,
        "on": "on",
        "off": "off",
        "yes": "yes",
        "no": "no",
        "y": "y",
        "t1": True,
        "t2": True,
        "t3": True,
        "f1": False,
        "f2": False,
        "mixed": "tRUE",
        "plus_dot": 0.5,
        "binary": "0b11",
        "date": "2001-12-14",
        "null1": None,
        "null2": None,
        "grouped": 1000,
    }


def _scenario_file(tmp_path, **fields) -> str:
    lines = [f"{key}: {value}" for key, value in fields.items()]
    path = tmp_path / "quirks.yaml"
    path.write_text(
        "name: quirks\ninitial_positions: [0, 0.6, 0, -1.4, 0, 0.9, 0]\n"
        "waypoints: [[0.55, 0.3, 0.5]]\ndurations: [3.0]\n" + "\n".join(lines) + "\n"
    )
    return str(path)


def test_a_sexagesimal_duration_is_a_string_and_refused(tmp_path):
    path = _scenario_file(tmp_path, duration="1:30")
    with pytest.raises(ScenarioError, match=r"field 'duration' must be a number; got '1:30'"):
        load_scenario(path)


def test_leading_zeros_are_decimal(tmp_path):
    assert load_scenario(_scenario_file(tmp_path, duration=4, noise_seed="010")).noise_seed == 10
    assert load_scenario(_scenario_file(tmp_path, duration=4, noise_seed="0o10")).noise_seed == 8


@pytest.mark.parametrize("word", ["on", "off", "yes", "no"])
def test_only_true_and_false_are_booleans(tmp_path, word):
    path = _scenario_file(tmp_path, duration=4, torque_saturation=word)
    with pytest.raises(
        ScenarioError, match=rf"field 'torque_saturation' must be true or false; got '{word}'"
    ):
        load_scenario(path)


@pytest.mark.parametrize("word", ["true", "True", "TRUE"])
def test_true_in_each_case_yaml_allows(tmp_path, word):
    path = _scenario_file(tmp_path, duration=4, torque_saturation=word)
    assert load_scenario(path).torque_saturation is True


# --- moving obstacles and the fixed base -------------------------------------


def _build(*obstacles: ObstacleConfig, duration: float = 4.0):
    scenario = ELBOW.replace(obstacles=list(obstacles), duration=duration)
    return build_scenario_diagram(scenario, "none", monitors=False)


def test_an_obstacle_moving_through_the_base_is_refused():
    through = ObstacleConfig(
        center=[0.5, 0.0, 0.1], velocity=[-0.5, 0, 0], radius=0.05, soi_radius=0.1
    )
    with pytest.raises(
        ScenarioError,
        match=r"field 'obstacles\[0\]\.velocity' = \[-0\.5, 0\.0, 0\.0\] moves it .*"
        r"into the arm's fixed base: at t = \d\.\d+ s .*obstacles must not intersect the base "
        r"while they exist \(0 to 4 s\)",
    ):
        _build(through)


def test_an_obstacle_reaching_the_base_only_after_appearing_late_is_refused():
    # At rest until it appears at 1 s, then 1 s to the base.
    late = ObstacleConfig(
        center=[0.5, 0.0, 0.1],
        velocity=[-0.5, 0, 0],
        radius=0.05,
        soi_radius=0.1,
        appear_time=1.0,
    )
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.velocity.*\(1 to 4 s\)"):
        _build(late)


@pytest.mark.parametrize(
    "timing",
    [
        {"vanish_time": 0.5},  # gone before it gets there
        {"appear_time": -1.0, "vanish_time": -0.5},  # never there during the run
        {"appear_time": 5.0},  # appears after the run
    ],
)
def test_an_obstacle_not_there_when_its_path_crosses_the_base_is_allowed(timing):
    _build(
        ObstacleConfig(
            center=[0.5, 0.0, 0.1], velocity=[-0.5, 0, 0], radius=0.05, soi_radius=0.1, **timing
        )
    )


def test_an_obstacle_inside_the_base_but_never_there_is_allowed():
    inside = ObstacleConfig(
        center=[0.0, 0.0, 0.1], radius=0.05, soi_radius=0.1, appear_time=-1.0, vanish_time=-0.5
    )
    _build(inside)


def test_the_run_ends_before_the_obstacle_reaches_the_base():
    _build(
        ObstacleConfig(center=[0.5, 0.0, 0.1], velocity=[-0.5, 0, 0], radius=0.05, soi_radius=0.1),
        duration=0.5,
    )


def test_a_path_that_only_grazes_is_found_between_far_apart_ends():
    # A centre passing 1 mm inside a ball of radius 1 at the origin, for ~9 cm
    # of a 200 m path: the ends and the first midpoints are far clear of it.
    obstacle = ObstacleConfig(
        center=[-100.0, 0.999, 0.0], velocity=[1.0, 0, 0], radius=0.01, soi_radius=0.01
    )

    def clearance(point):
        return float(np.linalg.norm(point)) - 1.0

    hit = obstacle.first_overlap(clearance, duration=200.0)
    assert hit is not None
    t, gap = hit
    assert gap < 0 and abs(t - 100.0) < 0.05
    assert obstacle.first_overlap(lambda p: clearance(p) + 0.002, duration=200.0) is None
    assert obstacle.first_overlap(clearance, duration=99.0) is None


@pytest.mark.parametrize("name", builtin_scenarios() + arm_scenarios())
def test_every_shipped_scenario_builds(name):
    build_scenario_diagram(load_scenario(name), "none", monitors=False)


def test_a_run_longer_than_its_scenario_checks_the_obstacles_paths_over_the_run():
    from oac_drake.simulation import run_scenario

    late = ObstacleConfig(
        center=[0.5, 0.0, 0.1], velocity=[-0.5, 0, 0], radius=0.05, soi_radius=0.1
    )
    scenario = ELBOW.replace(obstacles=[late], duration=0.5)  # at the base only from 0.8 s
    assert run_scenario(scenario, "none", duration=0.2).metrics["collisions"] == 0
    with pytest.raises(ScenarioError, match="into the arm's fixed base"):
        run_scenario(scenario, "none", duration=1.5)
