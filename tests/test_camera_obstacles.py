"""obstacle_source: camera: the controllers see the depth camera's points, never the list."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario


def _obstacles_seen(built, time: float = 0.0):
    """The ObstacleSet on the constraint system's input, and where that input comes from."""
    constraints = built.controller.constraints
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_state(context)
    simulator.Initialize()
    simulator.AdvanceTo(time)
    seen = constraints.get_obstacles_input_port().Eval(constraints.GetMyContextFromRoot(context))
    source, _ = built.diagram.connection_map()[
        (constraints, constraints.get_obstacles_input_port().get_index())
    ]
    return seen, source


@pytest.mark.parametrize("controller", ["adaptive", "qp"])
def test_the_controller_sees_the_cameras_points_on_the_ball(controller):
    scenario = load_scenario("camera_ball")
    built = build_scenario_diagram(scenario, controller, monitors=False)
    seen, source = _obstacles_seen(built)
    assert source.get_name() == "camera_obstacles"
    ball = scenario.obstacles[0]
    assert seen.count > 10
    # Points of the ball's surface (within a voxel), each with the camera's SOI.
    gaps = np.linalg.norm(seen.centers - ball.center, axis=1) - ball.physical_radius
    assert np.abs(gaps).max() < scenario.camera.voxel_size
    np.testing.assert_allclose(seen.soi_radii, scenario.camera.point_soi)
    # The arm is in view too, and none of its points is left.
    assert np.unique(seen.shape_ids).size == 1


def test_a_ball_the_camera_cannot_see_reaches_no_controller():
    scenario = load_scenario("camera_ball")
    above = dataclasses.replace(scenario.obstacles[0], center=[0.42, 0.55, 1.5])
    hidden = scenario.replace(obstacles=[above])
    assert scenario.camera.workspace_max[2] < 1.5 - above.physical_radius
    built = build_scenario_diagram(hidden, "adaptive", monitors=False)
    seen, _ = _obstacles_seen(built)
    # The list holds the ball; the camera's view of it is outside the workspace.
    assert len(hidden.obstacles) == 1 and seen.count == 0


@pytest.mark.slow
def test_camera_ball_the_adaptive_controller_avoids_what_none_hits():
    scenario = load_scenario("camera_ball")
    none = run_scenario(scenario, "none", duration=2.4).metrics
    adaptive = run_scenario(scenario, "adaptive", duration=2.4).metrics
    assert none["collisions"] > 0
    assert adaptive["collisions"] == 0 and adaptive["min_clearance_m"] > 0.01


def test_the_cameras_velocity_memory_reaches_the_point_cloud_and_is_checked():
    from oac_drake.diagrams.camera_wiring import point_cloud_settings
    from oac_drake.errors import ScenarioError

    camera = load_scenario("camera_ball").camera
    assert point_cloud_settings(camera).velocity_memory == camera.velocity_memory == 0.5
    smoother = dataclasses.replace(camera, velocity_memory=0.8)
    assert point_cloud_settings(smoother).velocity_memory == 0.8
    with pytest.raises(ScenarioError, match=r"camera.velocity_memory' must be in \[0, 0.95\]"):
        dataclasses.replace(camera, velocity_memory=1.0)
