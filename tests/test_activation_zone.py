"""The activation zone's weights and rows, alone."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from oac_drake.core.activation_zone import (
    lead_zones,
    row_steps,
    start_ramp,
    zone_rows,
    zone_weights,
)
from oac_drake.core.extra_rows import ROW_JOINT_LIMIT, ROW_OBSTACLE, ROW_SELF


def test_weights_are_0_outside_the_zone_and_1_inside_the_soi():
    g = np.array([0.05, 0.01, 0.0, -0.003])
    np.testing.assert_allclose(zone_weights(g, 0.01), [0.0, 0.0, 1.0, 1.0])
    assert zone_weights(np.array([0.005]), 0.01)[0] == pytest.approx(0.5)


@given(st.floats(1e-4, 0.1), st.floats(-0.2, 0.2))
def test_weights_are_smooth_and_monotone(zone, g):
    h = 1e-7 * zone
    w = zone_weights(np.array([g - h, g, g + h]), zone)
    assert 0.0 <= w[1] <= 1.0
    assert w[0] >= w[1] >= w[2]  # closer to the SOI weighs more
    # The slope is bounded by 1.5 / zone (the smoothstep's largest) and is 0 at
    # both ends, so the weight (and with it the torque) has no kink to step.
    assert abs(w[2] - w[0]) / (2 * h) <= 1.5 / zone + 1e-6
    ends = zone_weights(np.array([zone - h, zone, h, 0.0]), zone)
    assert abs(ends[0] - ends[1]) / h < 1e-3 / zone
    assert abs(ends[2] - ends[3]) / h < 1e-3 / zone


def test_rows_damp_an_approach_everywhere_and_a_recession_only_deep_in_the_soi():
    zone = 0.01
    g = np.array([0.004, 0.004, -0.002, -0.002, -0.005, -0.012])
    error = -g
    rate = np.array([0.1, -0.1, 0.1, -0.1, -0.1, -0.1])  # dE/dt = -dg/dt: > 0 approaching
    e, r = zone_rows(g, error, rate, zone)
    np.testing.assert_allclose(e, [0.0, 0.0, 0.002, 0.002, 0.005, 0.012])
    # 2 mm deep the recession weighs 0.2^2 (3 - 0.4) = 0.104; from a zone deep, all of it.
    np.testing.assert_allclose(r, [0.1, 0.0, 0.1, -0.0104, -0.05, -0.1])


@given(st.floats(1e-3, 0.05), st.floats(-0.1, 0.1), st.floats(-1.0, 1.0))
def test_the_rate_is_continuous_in_g(zone, g, rate):
    """A link crossing the SOI boundary at speed: the rate changes by O(h), never by a step."""
    h = 1e-9
    gs = np.array([g - h, g + h])
    _, rates = zone_rows(gs, -gs, np.full(2, rate), zone)
    assert abs(rates[1] - rates[0]) <= 1.5 / zone * abs(rate) * 2 * h + 1e-15


def test_obstacle_and_joint_limit_rows_integrate_at_their_weight():
    w = np.array([0.2, 0.5, 0.9, 0.0])
    g = np.array([0.02, 0.01, 0.01, 0.05])
    np.testing.assert_array_equal(row_steps(w, None, g, 0.03), w)
    kinds = np.array([ROW_OBSTACLE, ROW_JOINT_LIMIT, ROW_SELF, ROW_SELF])
    # A self row integrates at full step within the zone, not beyond it.
    np.testing.assert_array_equal(row_steps(w, kinds, g, 0.03), [0.2, 0.5, 1.0, 0.0])


def test_lead_zones_widen_only_approaching_obstacle_rows_up_to_the_widest():
    rates = np.array([0.5, -0.5, 2.0, 0.5])
    kinds = np.array([ROW_OBSTACLE, ROW_OBSTACLE, ROW_OBSTACLE, ROW_JOINT_LIMIT])
    zones = lead_zones(rates, kinds, 0.03, (0.1, 0.09))
    np.testing.assert_allclose(zones, [0.08, 0.03, 0.09, 0.03])
    np.testing.assert_array_equal(lead_zones(rates, None, 0.03, (0.0, 0.09)), np.full(4, 0.03))


def test_a_wider_zone_weighs_a_fast_pair_in_from_farther_out():
    g = np.array([0.05, 0.05])
    zones = lead_zones(np.array([0.0, 0.5]), None, 0.03, (0.1, 0.09))
    w = zone_weights(g, zones)
    assert w[0] == 0.0 and 0.0 < w[1] < 1.0


def test_the_start_ramp_brings_the_rates_in_smoothly():
    assert start_ramp(0.0, 0.05) == 0.0 and start_ramp(0.05, 0.05) == 1.0
    assert start_ramp(0.0, 0.0) == 1.0
    values = [start_ramp(t, 0.05) for t in np.linspace(0.0, 0.06, 61)]
    assert np.all(np.diff(values) >= 0.0)
    assert max(np.diff(values)) < 0.04  # no step: at most 1.5 / 50 per millisecond
    _, rate = zone_rows(np.array([-0.01]), np.array([0.01]), np.array([0.2]), 0.03, 0.5)
    assert rate[0] == pytest.approx(0.1)
