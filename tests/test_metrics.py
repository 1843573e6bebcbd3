"""summarize: the step-time figures a user reads to judge a controller's timing."""

import numpy as np
import pytest

from oac_drake.metrics import METRIC_KEYS, TimeSeries, summarize


def _series(samples: int = 5) -> TimeSeries:
    times = np.arange(samples) * 1e-3
    return TimeSeries(
        times=times,
        soi_clearance=np.full(samples, 0.05),
        physical_clearance=np.full(samples, 0.1),
        ee_error=np.full(samples, 1e-3),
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
