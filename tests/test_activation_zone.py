"""The activation zone's weights and rows, alone."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from oac_drake.core.activation_zone import zone_rows, zone_weights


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


def test_rows_damp_only_an_approach_outside_the_soi():
    g = np.array([0.004, 0.004, -0.002, -0.002])
    error = -g
    rate = np.array([0.1, -0.1, 0.1, -0.1])  # dE/dt = -dg/dt: > 0 approaching
    e, r = zone_rows(g, error, rate)
    np.testing.assert_allclose(e, [0.0, 0.0, 0.002, 0.002])
    np.testing.assert_allclose(r, [0.1, 0.0, 0.1, -0.1])
