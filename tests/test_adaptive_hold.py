"""The adaptive controller's hold after an abort: it keeps the arm where it stopped."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.analysis.sweep import random_scenario
from oac_drake.core.joint_hold import HoldGains, capture_hold, hold_torque
from oac_drake.core.rotations import rotation_matrix, rotation_vector
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.adaptive_controller import AdaptiveController, AdaptiveControllerConfig
from oac_drake.systems.controller_status import ControllerStatus
from tests.test_robots import needs_robot_data

DT = 0.001

#: The adaptive controller without its speed governor (docs/smooth_avoidance.md).
UNGOVERNED = AdaptiveControllerConfig(speed_governor=None)


def test_capture_starts_from_the_model_gravity():
    q = np.array([0.1, -0.2, 0.3])
    holding, hold_q, bias = np.zeros(1), np.zeros(3), np.array([9.0, 9.0, 9.0])
    capture_hold(holding, hold_q, bias, q, lambda at: 2.0 * at)
    assert holding[0] == 1.0
    np.testing.assert_array_equal(hold_q, q)
    np.testing.assert_array_equal(bias, 2.0 * q)


def test_capture_keeps_the_last_measured_angle_of_a_lost_joint():
    hold_q, bias = np.array([0.5, 0.6, 0.7]), np.zeros(3)
    capture_hold(np.zeros(1), hold_q, bias, np.array([0.1, np.nan, 0.3]), lambda at: -at)
    np.testing.assert_array_equal(hold_q, [0.1, 0.6, 0.3])
    np.testing.assert_array_equal(bias, [-0.1, -0.6, -0.3])


def test_capture_without_any_measurement_falls_back_to_a_finite_bias():
    never = np.full(2, np.nan)
    learned = np.array([1.0, 2.0])
    capture_hold(np.zeros(1), never.copy(), learned, never, lambda at: at)
    np.testing.assert_array_equal(learned, [1.0, 2.0])
    broken = np.array([np.inf, 2.0])
    capture_hold(np.zeros(1), never.copy(), broken, never, lambda at: at)
    np.testing.assert_array_equal(broken, [0.0, 0.0])


def _hold_one_joint(load: float, ki: float, effort: float, seconds: float = 4.0):
    """A 1 kg m^2 joint under a constant load the hold's bias does not know.

    Returns the angles and the hold's biases over time (semi-implicit Euler).
    """
    inertia = 1.0
    gains = HoldGains(np.array([100.0]), np.array([20.0]), np.array([ki * DT]), 100)
    holding, hold_q, bias = np.ones(1), np.zeros(1), np.zeros(1)
    q, v, mass = np.zeros(1), np.zeros(1), np.eye(1)
    angles, biases = [], []
    for _ in range(int(seconds / DT)):
        torque = hold_torque(holding, hold_q, bias, q, v, mass, gains, np.array([effort]))
        v = v + DT * (torque - load) / inertia
        q = q + DT * v
        angles.append(q[0])
        biases.append(bias[0])
    return np.array(angles), np.array(biases)


def test_integral_takes_the_load_the_model_missed():
    load = 5.0
    angles, biases = _hold_one_joint(load, ki=200.0, effort=50.0)
    assert abs(angles[-1]) < 1e-4
    assert biases[-1] == pytest.approx(load, rel=1e-3)
    # Without it the spring alone carries the load: a sag of load / kp.
    sagging, _ = _hold_one_joint(load, ki=0.0, effort=50.0)
    assert sagging[-1] == pytest.approx(-load / 100.0, rel=1e-3)


def test_integral_does_not_wind_up_against_the_effort_limit():
    gains = HoldGains(np.full(2, 100.0), np.full(2, 20.0), np.full(2, 0.2), 100)
    bias, at_rest = np.array([1.0, 1.0]), np.ones(1)
    # Joint 0 is 1 rad off (clipped at 50 N m), joint 1 0.01 rad (not clipped).
    off = np.array([-1.0, -0.01])
    torque = hold_torque(at_rest, np.zeros(2), bias, off, np.zeros(2), np.eye(2), gains, 50.0)
    np.testing.assert_allclose(torque, [50.0, 2.0])
    np.testing.assert_allclose(bias, [1.0, 1.002])
    # A load beyond the limit: the bias stays within it.
    _, biases = _hold_one_joint(load=80.0, ki=200.0, effort=50.0, seconds=2.0)
    assert np.all(np.abs(biases) <= 50.0)


def test_integral_waits_until_the_arm_has_braked():
    gains = HoldGains(np.full(2, 100.0), np.full(2, 20.0), np.full(2, 0.2), 3)
    holding, bias, mass = np.ones(1), np.zeros(2), np.eye(2)
    off, turning, still = np.array([-0.01, -0.01]), np.array([0.1, 0.0]), np.array([0.01, 0.0])

    def step(v):
        hold_torque(holding, np.zeros(2), bias, off, v, mass, gains, 50.0)

    # Braking: one joint still turns at 0.1 rad/s.
    step(turning)
    np.testing.assert_array_equal(bias, [0.0, 0.0])
    # At rest: the braking is over, and the integral goes on when it moves again.
    step(still)
    np.testing.assert_allclose(bias, [0.002, 0.002])
    step(turning)
    np.testing.assert_allclose(bias, [0.004, 0.004])
    # Never at rest: the braking ends after its steps.
    holding[0], bias[:] = 1.0, 0.0
    for expected in (0.0, 0.0, 0.002, 0.004):
        step(turning)
        np.testing.assert_allclose(bias, [expected, expected])


def _brake_two_joints(mass_seen_by_hold, seconds=1.0, integral=0.0):
    """Two joints whose counter-rotation has 1 % of either one's inertia, braked from 1 rad/s.

    The torque reaches the joints a period after its sample, as in a scenario.
    Returns the largest speed over the last 0.1 s and the number of steps whose
    torque changed sign on a joint.
    """
    mass = np.array([[1.0, 0.99], [0.99, 1.0]])
    gains = HoldGains(np.full(2, 100.0), np.full(2, 20.0), np.full(2, integral * DT), 0)
    holding, hold_q, bias = np.ones(1), np.zeros(2), np.zeros(2)
    q, v, applied = np.zeros(2), np.array([1.0, -1.0]), np.zeros(2)
    speeds, torques = [], []
    for _ in range(int(seconds / DT)):
        torque = hold_torque(holding, hold_q, bias, q, v, mass_seen_by_hold(mass), gains, 1e3)
        v = v + DT * np.linalg.solve(mass, applied)
        q = q + DT * v
        applied = torque
        speeds.append(np.abs(v).max())
        torques.append(torque)
    flips = np.count_nonzero(np.diff(np.sign(np.array(torques)), axis=0))
    return max(speeds[-100:]), flips


def test_hold_brakes_a_mode_with_a_small_inertia():
    # Through the mass matrix: the mode brakes at the joints' own rate.
    speed, flips = _brake_two_joints(lambda mass: mass)
    assert speed < 1e-3
    assert flips <= 4
    # A diagonal PD with the same per-joint gains (what the hold was): D dt is
    # 0.02 on each joint and 2 on the light mode, which rings and grows.
    speed, flips = _brake_two_joints(lambda mass: np.diag(np.diag(mass)))
    assert speed > 1.0
    assert flips > 100


def test_hold_integral_is_stable_on_a_light_mode():
    # The integral through the mass matrix too: the light mode sees the rates
    # P = 100, D = 20, I = 200 (D > I / P), and comes to rest in 3 s.
    speed, _ = _brake_two_joints(lambda mass: mass, seconds=3.0, integral=200.0)
    assert speed < 1e-3


def test_hold_gains_are_rates_of_the_arm_inertia(arm):
    kp, kd = (200.0, 5.0, 0.0, 1, 1, 1, 1), (40.0, 0.5, 9.0, 0, 0, 0, 0)
    controller = AdaptiveController(arm, AdaptiveControllerConfig(hold_kp=kp, hold_kd=kd))
    gains = controller._hold_law.gains
    inertia = arm.joint_inertias()
    np.testing.assert_allclose(gains.stiffness_rate, np.array(kp) / inertia)
    np.testing.assert_allclose(
        gains.damping_rate, np.minimum(np.array(kd) / inertia, 0.5 / controller._dt)
    )
    np.testing.assert_allclose(gains.integral_step, np.array(kp) / 0.5 / inertia * controller._dt)
    # The braking: 4 times the slowest stiff joint's D / (2 P) = kd / (2 kp).
    assert gains.braking_steps == round(4.0 * 40.0 / 400.0 / controller._dt)


def test_refuses_negative_hold_gains(arm):
    for name in ("hold_kp", "hold_kd", "hold_ki"):
        with pytest.raises(InvalidInputError, match=name):
            AdaptiveController(arm, AdaptiveControllerConfig(**{name: -1.0}))


def _drift_after_abort(result) -> np.ndarray:
    """The tip's distance [m] from where it was when the controller aborted, from then on."""
    codes = result.status_codes
    aborted = np.flatnonzero(codes == int(ControllerStatus.ABORTED))
    assert aborted.size, "the run did not abort"
    tip = result.series.ee_position[aborted[0] :]
    return np.linalg.norm(tip - tip[0], axis=1)


def test_shipped_arm_stays_where_it_aborted():
    # Sweep trial 7 (start inside an SOI): the arm aborts at 1.41 s while
    # moving. A hold resting on the rows' learned bias carried it 0.4 m on.
    # Without the speed governor, which slows the arm enough not to abort here.
    scenario = random_scenario(7, 1, "start_inside_soi")
    result = run_scenario(scenario, UNGOVERNED, duration=2.4)
    drift = _drift_after_abort(result)
    assert drift.max() < 0.005
    assert drift[-1] < 0.002
    assert result.metrics["collisions"] == 0


@needs_robot_data
def test_full_pose_on_xarm7_stays_where_it_aborted():
    # xarm7 with an orientation task (a 0.3 rad turn about z from the
    # start): two pairs for its one redundant row abort the task at 2.31 s.
    # A hold on the learned bias drove the tip 0.15 m on into the obstacle;
    # this one holds it within about 1 mm.
    base = load_scenario("xarm7_elbow")
    arm = run_scenario(base, "none", duration=0.002).built.arm
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, arm.model_instance, np.array(base.initial_positions))
    start = arm.tip_frame.CalcRotationMatrixInWorld(context).matrix()
    turned = rotation_vector(rotation_matrix(np.array([0.0, 0.0, 0.3])) @ start)
    scenario = base.replace(orientations=[turned.tolist()] * len(base.waypoints))
    result = run_scenario(scenario, "adaptive", duration=2.9)
    drift = _drift_after_abort(result)
    assert drift.max() < 0.005
    assert result.metrics["collisions"] == 0
    assert result.series.physical_clearance.min() > 0.03


def test_integral_brings_the_arm_back_under_a_payload_the_model_missed():
    # Sweep trial 23 aborts at 1.60 s; with 2 kg at the tip the model's
    # gravity torque is short, and the spring alone holds the tip some 26 mm
    # below where it stopped. In the 1.4 s left the integral takes most of it.
    scenario = random_scenario(23, 1, "start_inside_soi").replace(payload_mass=2.0)
    held = _drift_after_abort(run_scenario(scenario, "adaptive"))
    spring_only = _drift_after_abort(run_scenario(scenario, AdaptiveControllerConfig(hold_ki=0.0)))
    assert spring_only[-1] > 0.02
    assert held[-1] < 0.25 * spring_only[-1]


def test_hold_brakes_from_full_speed_without_chattering():
    # Sweep trial 150 (fast_obstacle) aborts at 1.63 s with the arm swinging
    # at its effort limits; braked, it passes joint 1 near 0, where joints 0
    # and 2 line up. A diagonal PD chattered there between the effort limits
    # (69 steps of more than 50,000 N m/s in 1.83-1.89 s).
    # Without the speed governor, which slows the arm enough not to abort here.
    result = run_scenario(random_scenario(150, 1, "fast_obstacle"), UNGOVERNED)
    codes = result.status_codes
    latched = np.flatnonzero(codes == int(ControllerStatus.ABORTED))[0]
    rates = np.abs(np.diff(result.series.torques[latched + 5 :], axis=0)) / DT
    assert rates.max() < 20_000
    drift = _drift_after_abort(result)
    assert drift[-1] < 0.01
