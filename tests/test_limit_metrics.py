"""The metrics of the arm's own limits: joint-limit margin, self clearance, rotation error."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from oac_drake.core.extra_rows import ChainState
from oac_drake.metrics import TimeSeries, joint_limit_margins, joint_speed_ratios, summarize
from oac_drake.model.arm import add_arm, arm_kinematics
from oac_drake.model.self_pairs import (
    default_skipped_pairs,
    link_pairs,
    self_collision_geometry_pairs,
    self_collision_rows,
)
from oac_drake.systems.self_clearance_monitor import SelfClearanceMonitor


@pytest.fixture(scope="module")
def scene():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance)
    monitor = builder.AddSystem(SelfClearanceMonitor(self_collision_geometry_pairs(arm)))
    builder.Connect(scene_graph.get_query_output_port(), monitor.get_query_object_input_port())
    return builder.Build(), plant, scene_graph, arm, monitor


def test_joint_limit_margins_are_the_nearest_limit(arm):
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    states = np.zeros((3, 14))
    states[1, 3] = upper[3] - 0.25
    states[2, 0] = lower[0] - 0.01  # past a limit: negative
    margins = joint_limit_margins(arm, states)
    np.testing.assert_allclose(margins, [np.min(upper), 0.25, -0.01], atol=1e-12)


def test_joint_speed_ratios_are_the_fastest_joint_against_its_limit(arm):
    limits = arm.velocity_limits()
    states = np.zeros((3, 14))
    states[1, 7 + 2] = -0.5 * limits[2]
    states[2, 7 + 1] = 2.0 * limits[1]  # past its limit, the other joints slower
    states[2, 7 + 5] = 1.5 * limits[5]
    np.testing.assert_allclose(joint_speed_ratios(arm, states), [0.0, 0.5, 2.0], atol=1e-12)


def test_joints_without_a_velocity_limit_are_left_out(arm, monkeypatch):
    limits = arm.velocity_limits().copy()
    limits[1] = np.inf
    monkeypatch.setattr(type(arm), "velocity_limits", lambda self: limits)
    states = np.zeros((1, 14))
    states[0, 7 + 1] = 100.0  # no limit: not counted
    states[0, 7 + 3] = 0.25 * limits[3]
    np.testing.assert_allclose(joint_speed_ratios(arm, states), [0.25])
    monkeypatch.setattr(type(arm), "velocity_limits", lambda self: np.zeros(7))
    assert joint_speed_ratios(arm, states) is None


def test_summary_reports_the_new_figures_and_none_where_not_measured():
    samples = 4
    series = TimeSeries(
        times=np.arange(samples) * 1e-3,
        soi_clearance=np.full(samples, 0.05),
        physical_clearance=np.full(samples, 0.1),
        ee_error=np.full(samples, 1e-3),
        ee_position=np.zeros((samples, 3)),
        torques=np.zeros((samples, 7)),
        kinetic_energy=np.zeros(samples),
        active_count=np.zeros(samples, dtype=int),
        joint_limit_margin=np.array([0.3, 0.2, 0.1, 0.4]),
        self_clearance=np.array([np.inf, 0.05, -0.01, 0.02]),
        rotation_error=np.array([0.0, 0.03, 0.04, 0.0]),
        joint_speed_ratio=np.array([0.2, 1.3, 0.9, 0.0]),
    )
    metrics = summarize(series, "ok", np.zeros(0), 1.0)
    assert metrics["min_joint_limit_margin_rad"] == pytest.approx(0.1)
    assert metrics["max_joint_speed_ratio"] == pytest.approx(1.3)
    assert metrics["min_self_clearance_m"] == pytest.approx(-0.01)
    assert metrics["ee_rot_rms_error_rad"] == pytest.approx(np.sqrt((0.03**2 + 0.04**2) / 4))
    assert metrics["ee_rot_final_error_rad"] == 0.0
    plain = TimeSeries(*[getattr(series, f) for f in ("times", "soi_clearance",
                         "physical_clearance", "ee_error", "ee_position", "torques",
                         "kinetic_energy", "active_count")])  # fmt: skip
    metrics = summarize(plain, "ok", np.zeros(0), 1.0)
    for key in (
        "min_joint_limit_margin_rad",
        "max_joint_speed_ratio",
        "min_self_clearance_m",
        "ee_rot_rms_error_rad",
    ):
        assert metrics[key] is None


def test_link_pairs_skip_adjacent_links_or_the_given_ones():
    assert link_pairs([-1, 0, 1, 2]) == [(-1, 1), (-1, 2), (0, 2)]
    assert link_pairs([-1, 0, 1, 2], skip=[(2, 0)]) == [(-1, 0), (-1, 1), (-1, 2), (0, 1), (1, 2)]


def test_default_skips_the_wrist_pair_that_always_overlaps(scene):
    _, _, scene_graph, arm, _ = scene
    skipped = default_skipped_pairs(arm, scene_graph.model_inspector())
    assert (4, 6) in skipped  # links 5 and 7 overlap across the 8 cm link 6
    assert all((a, a + 1) in skipped for a in range(-1, arm.num_joints - 1))
    rows = self_collision_rows(arm, scene_graph.model_inspector())
    home = arm.home_positions()
    poses = arm.forward.poses(home)
    state = ChainState(home, np.zeros(7), poses, poses[:, :3, 3], poses[:-1, :3, 2])
    assert rows.values(state).min() > 0.0  # no row is active at home


def test_self_clearance_monitor_leaves_out_pairs_overlapping_at_initialization(scene):
    diagram, plant, scene_graph, arm, monitor = scene
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, arm.model_instance, np.array([0, 0.6, 0, -1.4, 0, 0.9, 0]))
    diagram.ExecuteInitializationEvents(context)
    monitor_context = monitor.GetMyContextFromRoot(context)
    measured = monitor_context.get_discrete_state(0).value()
    assert 0 < measured.sum() < measured.size  # the wrist pair (links 5, 7) is out
    clearance = monitor.get_self_clearance_output_port().Eval(monitor_context)[0]
    # The straight arm: the upper arm's link 3 and the forearm's link 5, 5.45 cm apart.
    assert clearance == pytest.approx(0.0545, abs=1e-6)
