"""Closed-loop runs of the built-in scenarios: the figures the README states."""

import numpy as np
import pytest

from oac_drake.errors import InvalidInputError, ScenarioError
from oac_drake.metrics import METRIC_KEYS
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario

_cache = {}


def run(name, controller, **changes):
    key = (name, controller, tuple(sorted(changes.items())))
    if key not in _cache:
        scenario = load_scenario(name)
        if changes:
            scenario = scenario.replace(**changes)
        _cache[key] = run_scenario(scenario, controller)
    return _cache[key]


def test_metrics_have_every_key():
    metrics = run("elbow_sphere", "adaptive").metrics
    for key in METRIC_KEYS:
        assert key in metrics
    assert all(np.isfinite(v) for v in metrics.values() if isinstance(v, float))


def test_a_run_reports_its_fastest_joint_against_its_limit():
    ratio = run("elbow_sphere", "adaptive").metrics["max_joint_speed_ratio"]
    # The minimum-jerk move is slow next to the arm's limits, but it moves.
    assert 0.05 < ratio < 1.0


def test_a_run_keeps_the_arms_state_it_measured():
    """The series' states are the logged [q; v]: the tip they put the arm at is ee_position's."""
    result = run("elbow_sphere", "adaptive")
    series, arm = result.series, result.built.arm
    n = arm.num_joints
    assert series.states.shape == (series.times.size, 2 * n)
    for i in (0, series.times.size // 2, series.times.size - 1):
        q = series.states[i, arm.position_indices]
        tip = arm.chain_points_at(q)[0][-1]
        np.testing.assert_allclose(tip, series.ee_position[i], atol=1e-9)
    speeds = np.abs(series.states[:, n + arm.velocity_indices]) / arm.velocity_limits()
    assert speeds.max(axis=1).max() == pytest.approx(result.metrics["max_joint_speed_ratio"])


def test_elbow_sphere_is_a_real_test_without_avoidance():
    assert run("elbow_sphere", "none").metrics["max_soi_penetration_m"] >= 0.020


def test_elbow_sphere_adaptive_avoids_and_tracks():
    result = run("elbow_sphere", "adaptive")
    m = result.metrics
    assert m["max_soi_penetration_m"] <= 0.002
    assert m["collisions"] == 0
    assert m["ee_rms_error_m"] <= 0.005
    assert m["ee_final_error_m"] <= 0.001
    # The constraint row held the elbow (within the activation zone, outside the SOI).
    assert result.constraint_counts.max() >= 1


def test_elbow_sphere_with_unknown_payload():
    m = run("elbow_sphere", "adaptive", payload_mass=2.0).metrics
    assert m["max_soi_penetration_m"] <= 0.002
    assert m["collisions"] == 0
    assert m["ee_rms_error_m"] <= 0.005
    assert m["ee_final_error_m"] <= 0.001


@pytest.mark.parametrize("name", ["two_spheres", "moving_sphere"])
def test_adaptive_holds_two_and_moving_obstacles(name):
    m = run(name, "adaptive").metrics
    assert m["collisions"] == 0
    assert m["max_soi_penetration_m"] <= 0.005
    assert m["ee_rms_error_m"] <= 0.010


def test_two_spheres_holds_two_constraints_at_once():
    result = run("two_spheres", "adaptive")
    assert result.constraint_counts.max() >= 2


def test_moving_sphere_moves_fast_enough():
    scenario = load_scenario("moving_sphere")
    assert max(np.linalg.norm(o.velocity) for o in scenario.obstacles) >= 0.2
    assert run("moving_sphere", "none").metrics["max_soi_penetration_m"] > 0.005


def test_crowded_abort_holds_the_arm_at_rest():
    result = run("crowded", "adaptive")
    assert result.metrics["status"] == "aborted"
    assert result.metrics["max_active_constraints"] > 4
    velocities = result.series.kinetic_energy
    assert np.isfinite(result.series.torques).all()
    # At rest by the end: kinetic energy under 1 mJ over the last 0.5 s.
    assert velocities[-500:].max() < 1e-3


def test_crowded_closest_runs_to_the_end_and_reports():
    result = run("crowded", "adaptive", overload_policy="closest")
    assert result.metrics["status"] == "overloaded"
    assert result.series.times[-1] == pytest.approx(load_scenario("crowded").duration, abs=2e-3)
    assert result.metrics["collisions"] == 0
    assert np.isfinite(result.series.torques).all()


def test_run_scenario_refuses_a_diagram_without_monitors():
    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="monitors"):
        run_scenario(load_scenario("elbow_sphere"), "adaptive", monitors=False)


@pytest.mark.parametrize("duration", [-1.0, 0.0, float("nan"), float("inf")])
def test_a_duration_that_cannot_end_well_is_refused(duration):
    with pytest.raises(InvalidInputError, match="duration"):
        run_scenario(load_scenario("elbow_sphere"), "none", duration=duration)


def test_a_numpy_duration_is_a_duration():
    metrics = run_scenario(load_scenario("elbow_sphere"), "none", duration=np.float32(0.05)).metrics
    assert metrics["status"] == "ok"


@pytest.mark.parametrize("duration", [0.05, 0.051, 0.0515])
def test_a_run_takes_the_step_due_at_its_end(duration):
    """51 steps of 1 ms end at 51 * 0.001 = 0.051000000000000004 > 0.051: still taken."""
    result = run_scenario(load_scenario("elbow_sphere"), "none", duration=duration)
    steps = int(round(duration / 0.001, 6))  # the steps due by the end
    assert result.series.times.size == steps + 1
    assert result.series.times[-1] == pytest.approx(steps * 0.001, abs=1e-12)
    if duration != 0.0515:  # an end on the grid: no step at it, whose output nobody logs
        assert result.built.controller.step_times_us().size == steps


def test_no_waypoints_holds_the_start():
    scenario = load_scenario("elbow_sphere").replace(waypoints=[], durations=[])
    metrics = run_scenario(scenario, "adaptive", duration=0.5).metrics
    assert metrics["status"] == "ok" and metrics["ee_final_error_m"] < 0.01


def test_a_start_outside_the_joint_limits_is_refused():
    scenario = load_scenario("elbow_sphere")
    start = list(scenario.initial_positions)
    start[1] = 3.0
    with pytest.raises(ScenarioError, match=r"initial_positions\[1\] = 3.0 is outside"):
        run_scenario(scenario.replace(initial_positions=start), "none", duration=0.1)


def test_status_counts_are_control_steps_whatever_the_sample_period():
    """A status sample stands for time_step / control_period steps."""
    from types import SimpleNamespace

    from oac_drake.simulation import _controller_report
    from oac_drake.systems.controller_status import ControllerStatus

    codes = np.array([int(ControllerStatus.BARRIERS_RELAXED)] * 10 + [0] * 10)
    controller = SimpleNamespace(relaxed_steps=None, solve_times_us=None)
    assert _controller_report(controller, codes)["steps_barriers_relaxed"] == 10
    assert _controller_report(controller, codes, 0.5)["steps_barriers_relaxed"] == 5
    assert _controller_report(controller, codes, 2.0)["steps_barriers_relaxed"] == 20


def test_a_run_reports_its_redundancy():
    from oac_drake.scenarios.scenario import load_scenario

    metrics = run_scenario(load_scenario("elbow_sphere"), "none", duration=0.05).metrics
    assert metrics["redundancy"] == 4
