"""The built-in scenarios of the arm's own limits, against their must-show figures."""

from __future__ import annotations

import pytest

from oac_drake.scenarios import load_scenario
from oac_drake.simulation import run_scenario


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["none", "adaptive", "qp"])
def test_joint_limit(controller):
    metrics = run_scenario(load_scenario("joint_limit"), controller).metrics
    if controller == "none":
        assert metrics["min_joint_limit_margin_rad"] <= 0.0  # joint 1 at its limit
    else:
        assert metrics["min_joint_limit_margin_rad"] >= 0.0
        assert metrics["ee_rms_error_m"] <= 0.005


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["adaptive", "qp"])
def test_pose_elbow(controller):
    metrics = run_scenario(load_scenario("pose_elbow"), controller).metrics
    assert metrics["max_soi_penetration_m"] <= 0.005
    assert metrics["ee_rms_error_m"] <= 0.005
    assert metrics["ee_rot_rms_error_rad"] <= 0.02


def test_pose_scenario_is_a_full_pose_task():
    scenario = load_scenario("pose_elbow")
    assert scenario.task_dimension == 6
    assert load_scenario("elbow_sphere").task_dimension == 3


@pytest.mark.parametrize("controller", ["diffik", "potential", "khatib", "adaptive", "qp"])
def test_a_full_pose_under_a_position_controller_is_said_to_leave_the_orientation_free(
    controller, caplog
):
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram

    with caplog.at_level("WARNING", logger="oac_drake.diagrams.scenario_warnings"):
        build_scenario_diagram(load_scenario("pose_elbow"), controller)
    said = [r.getMessage() for r in caplog.records if "full pose" in r.getMessage()]
    if controller in ("adaptive", "qp"):  # they track it
        assert not said
    else:
        assert len(said) == 1 and controller in said[0] and "orientation free" in said[0]


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["none", "adaptive"])
def test_self_collision(controller):
    metrics = run_scenario(load_scenario("self_collision"), controller).metrics
    if controller == "none":
        assert metrics["min_self_clearance_m"] < 0.0  # the hand meets the base
        return
    assert metrics["min_self_clearance_m"] > 0.0
    assert metrics["min_joint_limit_margin_rad"] >= 0.0
    assert metrics["status"] == "ok"
    # The target is out of reach with the hand held off the base: a bounded
    # error, and the torques smooth (a row past its damping bound chatters at
    # 1e5 N m/s).
    assert metrics["ee_rms_error_m"] <= 0.03
    assert metrics["torque_rate_p99_Nm_per_s"] <= 2000.0


@pytest.mark.slow
def test_joint_limit_rows_brake_a_fast_joint_early_not_hard():
    # Trial 24 of the 200-trial sweep drives joint 1 at 3-4 rad/s toward its
    # upper limit. Weighed in by distance only, its row met the joint inside
    # the zone's few millimetres and braked it at ~95,000 N m/s.
    from dataclasses import replace

    from oac_drake.analysis.sweep import random_scenario
    from oac_drake.systems.adaptive_config import AdaptiveControllerConfig

    scenario = replace(
        random_scenario(24, 1, "none"), arm_limit_rows=("joint_limits", "self_collision")
    )
    rates = {}
    for braked in (True, False):
        # Without the speed governor, which brakes the joint before its row does.
        settings = {} if braked else {"joint_limit_braking": None}
        config = AdaptiveControllerConfig(speed_governor=None, **settings)
        metrics = run_scenario(scenario, config).metrics
        # No governor: the joint passes its velocity limit, and the status says so.
        assert metrics["max_joint_speed_ratio"] > 1.5 and metrics["status"] == "overspeed"
        assert metrics["collisions"] == 0
        assert metrics["min_joint_limit_margin_rad"] > 0.0
        rates[braked] = metrics["torque_rate_max_Nm_per_s"]
    assert rates[True] < 0.2 * rates[False]  # the default brakes
