"""summarize: the step-time figures a user reads to judge a controller's timing."""

import numpy as np
import pytest

from oac_drake.metrics import (
    METRIC_KEYS,
    TimeSeries,
    active_set_changes,
    rms_jerk,
    summarize,
    torque_rates,
)


def _series(samples: int = 5) -> TimeSeries:
    times = np.arange(samples) * 1e-3
    return TimeSeries(
        times=times,
        soi_clearance=np.full(samples, 0.05),
        physical_clearance=np.full(samples, 0.1),
        ee_error=np.full(samples, 1e-3),
        ee_position=np.zeros((samples, 3)),
        torques=np.zeros((samples, 7)),
        kinetic_energy=np.zeros(samples),
        active_count=np.zeros(samples, dtype=int),
    )


def test_steps_over_period_counts_missed_deadlines():
    steps = np.array([120.0, 999.0, 1000.0, 1000.5, 4200.0])
    metrics = summarize(_series(), "ok", steps, 3.0, period=1e-3)
    assert set(METRIC_KEYS) <= set(metrics)
    # A step that took exactly one period met its deadline.
    assert metrics["steps_over_period"] == 2
    assert metrics["controller_step_us_max"] == 4200.0
    assert metrics["controller_step_us_median"] == 1000.0
    # A slower controller period makes the same steps meet their deadlines.
    assert summarize(_series(), "ok", steps, 3.0, period=5e-3)["steps_over_period"] == 0


@pytest.mark.parametrize("steps, period", [(np.zeros(0), 1e-3), (np.array([50.0]), None)])
def test_step_figures_are_none_without_steps_or_period(steps, period):
    metrics = summarize(_series(), "ok", steps, 3.0, period=period)
    assert metrics["steps_over_period"] is None
    if steps.size == 0:
        assert metrics["controller_step_us_max"] is None


def test_torque_rate_of_a_step_is_the_step_over_the_sample_period():
    times = np.arange(6) * 1e-3
    torques = np.zeros((6, 2))
    torques[3:, 1] = 0.5  # a 0.5 N m step between samples 2 and 3
    rates = torque_rates(times, torques)
    assert rates.shape == (5, 2)
    assert rates.max() == pytest.approx(500.0)
    assert np.count_nonzero(rates) == 1
    series = _series(6)
    series.torques = np.zeros((6, 7))
    series.torques[3:, 6] = -2.0
    metrics = summarize(series, "ok", np.zeros(0), 1.0)
    assert metrics["torque_rate_max_Nm_per_s"] == pytest.approx(2000.0)
    # One step in five intervals: the 99th percentile over time interpolates
    # towards it, whichever joint it was in.
    assert metrics["torque_rate_p99_Nm_per_s"] == pytest.approx(
        np.percentile([0, 0, 2000, 0, 0], 99)
    )


def test_active_set_changes_counts_each_switch():
    assert active_set_changes(np.array([0, 0, 1, 1, 0, 1, 2, 2])) == 4
    assert active_set_changes(np.zeros(10, dtype=int)) == 0


def test_rms_jerk_of_a_cubic_is_its_constant_third_derivative():
    times = np.arange(200) * 1e-3
    positions = np.zeros((200, 3))
    positions[:, 0] = 2.0 * times**3  # jerk 12 m/s^3
    positions[:, 2] = -1.0 * times**3  # jerk -6 m/s^3
    assert rms_jerk(times, positions) == pytest.approx(np.hypot(12.0, 6.0), rel=1e-6)
    assert rms_jerk(times[:3], positions[:3]) is None
    uneven = times.copy()
    uneven[5] += 1e-4
    assert rms_jerk(uneven, positions) is None
