"""The ringing detector: a fast torque oscillation named, noise and sharp events not."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from oac_drake.torque_oscillation import (
    FLOOR_SHARE,
    oscillating_seconds,
    oscillation_report,
    torque_oscillations,
)

PERIOD = 0.001
LIMITS = np.array([80.0, 10.0])


def _run(columns, seconds: float = 2.0):
    times = np.arange(int(seconds / PERIOD)) * PERIOD
    return times, np.stack([c(times) for c in columns], axis=1)


def _slow(times):
    """A joint that moves a lot, slowly: 30 N m over a second."""
    return 30.0 * np.sin(2.0 * np.pi * 0.8 * times) + 5.0 * times


# 100-130 Hz: the band's first bins at 1 kHz, where no ring was found.
@pytest.mark.parametrize("frequency", [100.0, 110.0, 125.0, 172.0, 310.0, 500.0])
def test_a_ring_on_a_slow_torque_is_found_with_its_joint_frequency_and_amplitude(frequency):
    def ringing(times):
        inside = (times >= 0.6) & (times < 1.4)
        return _slow(times) + 3.0 * np.cos(2.0 * np.pi * frequency * times) * inside

    times, torques = _run([_slow, ringing])
    episodes = torque_oscillations(times, torques, LIMITS)
    assert episodes and {e.joint for e in episodes} == {1}
    longest = max(episodes, key=lambda e: e.end - e.start)
    assert abs(longest.frequency - frequency) <= 1.0 / (64 * PERIOD) + 1e-9  # a bin
    assert longest.amplitude == pytest.approx(3.0, rel=0.35)
    assert 0.45 <= longest.start <= 0.7 and 1.3 <= longest.end <= 1.55
    assert oscillating_seconds(episodes) == pytest.approx(0.8, abs=0.25)


@pytest.mark.parametrize(("burst", "measured"), [(0.02, 0.0), (0.03, 0.0), (0.1, 0.1), (0.4, 0.4)])
def test_a_burst_is_measured_as_long_as_it_lasts(burst, measured):
    """A block's 128 samples counted a 20 ms burst as 0.16 s and padded every episode."""

    def ringing(times):
        inside = (times >= 1.0) & (times < 1.0 + burst)
        return _slow(times) + 1.4 * np.sin(2.0 * np.pi * 172.0 * times) * inside

    times, torques = _run([_slow, ringing])
    seconds = oscillating_seconds(torque_oscillations(times, torques, LIMITS))
    # The envelope's filter adds up to 20 ms with the ring 28 times over its floor.
    assert measured - 0.005 <= seconds <= measured + 0.025


@pytest.mark.parametrize("frequency", [85.0, 90.0])
def test_a_ring_below_a_tenth_of_the_sample_rate_is_not_counted(frequency):
    """Its leak into the band's first bins, from the whole spectrum, read as a ring at 97-110 Hz.

    The edge is soft by about a third of a bin: a 95 Hz ring's abrupt onset
    still counts, for 65 ms at 102 Hz.
    """

    def ringing(times):
        inside = (times >= 0.6) & (times < 1.4)
        return _slow(times) + 3.0 * np.cos(2.0 * np.pi * frequency * times) * inside

    times, torques = _run([_slow, ringing])
    assert torque_oscillations(times, torques, LIMITS) == []


def test_a_ring_below_the_floor_is_not_counted():
    small = 0.5 * FLOOR_SHARE * LIMITS[1]

    def ringing(times):
        return _slow(times) + small * np.cos(2.0 * np.pi * 172.0 * times)

    times, torques = _run([_slow, ringing])
    assert torque_oscillations(times, torques, LIMITS) == []


@pytest.mark.parametrize("seed", range(8))
def test_broadband_noise_of_any_colour_is_not_a_ring(seed):
    rng = np.random.default_rng(seed)
    times, torques = _run([_slow, _slow])
    white = rng.normal(0.0, 2.0, torques.shape)
    walk = np.cumsum(rng.normal(0.0, 0.5, torques.shape), axis=0)  # red
    blue = np.diff(rng.normal(0.0, 2.0, (torques.shape[0] + 1, 2)), axis=0)
    for noise in (white, walk, blue):
        assert torque_oscillations(times, torques + noise, LIMITS) == []


def test_sharp_steps_and_decaying_transients_are_not_rings():
    def steps(times):
        return _slow(times) + 20.0 * (times > 0.5) - 15.0 * (times > 1.2)

    def transient(times):
        return _slow(times) + 25.0 * np.exp(-np.maximum(times - 0.3, 0.0) / 0.004) * (times > 0.3)

    times, torques = _run([steps, transient])
    assert torque_oscillations(times, torques, LIMITS) == []


def test_uneven_or_too_few_samples_are_not_looked_at():
    """None, not "no ring": a run too short for one block has no figure (shown "-")."""
    times, torques = _run([_slow, _slow])
    uneven = times.copy()
    uneven[10:] += 0.0003
    ring = torques + 3.0 * np.cos(2.0 * np.pi * 172.0 * times)[:, None]
    assert torque_oscillations(uneven, ring, LIMITS) is None
    assert torque_oscillations(times[:40], ring[:40], LIMITS) is None
    assert torque_oscillations(times, ring, LIMITS)  # the same ring, evenly sampled


def test_a_run_too_short_for_the_ring_test_reports_no_figure():
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    scenario = load_scenario("elbow_sphere")
    short = run_scenario(scenario, "adaptive", duration=0.005).metrics
    assert short["torque_oscillation_s"] is None
    assert run_scenario(scenario, "adaptive", duration=0.3).metrics["torque_oscillation_s"] == 0.0


def test_a_joint_without_an_effort_limit_is_measured_against_its_own_torque():
    def ringing(times):
        return _slow(times) + 3.0 * np.cos(2.0 * np.pi * 200.0 * times)

    times, torques = _run([_slow, ringing])
    episodes = torque_oscillations(times, torques, np.array([np.inf, np.inf]))
    assert {e.joint for e in episodes} == {1}


def test_overlapping_episodes_count_once_and_the_report_names_the_longest():
    from oac_drake.torque_oscillation import TorqueOscillation

    episodes = [
        TorqueOscillation(0, 0.5, 1.0, 170.0, 2.0),
        TorqueOscillation(3, 0.8, 1.6, 480.0, 9.5),
        TorqueOscillation(1, 2.0, 2.1, 300.0, 1.0),
    ]
    assert oscillating_seconds(episodes) == pytest.approx(1.2)
    line = oscillation_report(episodes, ["a", "b", "c", "wrist"])
    assert "wrist" in line and "480 Hz" in line and "0.800" in line and "2 more" in line


def test_a_loop_past_its_delayed_bound_is_reported_and_a_quiet_one_is_not(caplog):
    """elbow_sphere with a period of delay: the posture dampers bounded at 1.5 ring, at 1 not."""
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario
    from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig

    scenario = load_scenario("elbow_sphere").replace(actuation_delay_steps=1, duration=2.0)
    with caplog.at_level(logging.WARNING, logger="oac_drake.simulation"):
        quiet = run_scenario(scenario, AdaptiveControllerConfig()).metrics
    assert quiet["torque_oscillation_s"] == 0.0
    assert not [r for r in caplog.records if "rang at" in r.getMessage()]
    with caplog.at_level(logging.WARNING, logger="oac_drake.simulation"):
        ringing = run_scenario(scenario, AdaptiveControllerConfig(posture_damping_step=1.5))
    assert ringing.metrics["torque_oscillation_s"] > 0.5
    lines = [r.getMessage() for r in caplog.records if "rang at" in r.getMessage()]
    assert len(lines) == 1 and "Hz" in lines[0]
    names = [j.name() for j in ringing.built.arm.joints]
    assert any(name in lines[0] for name in names)
