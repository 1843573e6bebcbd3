"""The bumpless transfer where the adaptive controller's kept rows change pairs."""

import numpy as np
import pytest

from oac_drake.core.swap_transfer import swapped, transferred_torque
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.adaptive_config import AdaptiveControllerConfig


@pytest.mark.parametrize(
    ("before", "after", "expected"),
    [
        ([1.0, 2.0, 0.0], [1.0, 3.0, 0.0], True),  # 2 gave way to 3
        ([1.0, 2.0, 0.0], [1.0, 2.0, 3.0], False),  # 3 arrived, nobody left
        ([1.0, 2.0, 0.0], [1.0, 0.0, 0.0], False),  # 2 left, nobody arrived
        ([1.0, 2.0, 0.0], [2.0, 1.0, 0.0], False),  # the same pairs
        ([0.0, 0.0], [0.0, 0.0], False),
    ],
)
def test_a_swap_is_a_pair_lost_and_another_gained(before, after, expected):
    assert swapped(before, after) is expected


EFFORT = np.array([100.0, 100.0])


def test_the_transfer_keeps_the_torque_then_fades_the_step_out_linearly():
    offset, end = np.zeros(2), np.zeros(1)
    previous, law = np.array([1.0, -2.0]), np.array([3.0, 0.0])
    at_swap = transferred_torque(law, previous, EFFORT, offset, end, 1.0, True, 0.02)
    np.testing.assert_allclose(at_swap, previous, rtol=0, atol=1e-12)  # no step
    halfway = transferred_torque(law, at_swap, EFFORT, offset, end, 1.01, False, 0.02)
    np.testing.assert_allclose(halfway, (law + previous) / 2, rtol=1e-12, atol=1e-12)
    assert transferred_torque(law, halfway, EFFORT, offset, end, 1.02, False, 0.02) is law


def test_the_offset_is_taken_against_the_law_as_clipped():
    """A law past the effort limit at the swap leaves an offset within the limits' span."""
    offset, end = np.zeros(2), np.zeros(1)
    previous, law = np.array([10.0, 0.0]), np.array([200.0, 0.0])
    at_swap = transferred_torque(law, previous, EFFORT, offset, end, 1.0, True, 0.02)
    np.testing.assert_allclose(offset, [10.0 - 100.0, 0.0])
    assert at_swap[0] == pytest.approx(200.0 - 90.0)  # clipped to 100 after: the limit held
    later = transferred_torque(
        np.array([50.0, 0.0]), at_swap, EFFORT, offset, end, 1.001, False, 0.02
    )
    assert later[0] == pytest.approx(50.0 - 0.95 * 90.0)  # not 50 - 0.95 * 190


def test_a_time_gone_back_takes_no_more_than_the_whole_offset():
    offset, end = np.array([2.0, 0.0]), np.array([0.08])
    law = np.zeros(2)
    assert transferred_torque(law, law, EFFORT, offset, end, 0.0, False, 0.02)[0] == 2.0


def test_no_transfer_time_passes_the_step_on_and_keeps_no_state():
    offset, end = np.zeros(2), np.zeros(1)
    law = np.array([3.0, 0.0])
    assert transferred_torque(law, np.ones(2), EFFORT, offset, end, 1.0, True, 0.0) is law
    assert not offset.any() and end[0] == 0.0


@pytest.mark.parametrize("value", [-0.01, float("nan"), float("inf"), "0.02"])
def test_the_transfer_time_is_checked(value):
    with pytest.raises(InvalidInputError, match="swap_transfer_time"):
        AdaptiveControllerConfig(swap_transfer_time=value)


@pytest.mark.slow
def test_pose_elbow_row_swaps_no_longer_step_the_torque():
    """pose_elbow's one redundant row passes between links 2 and 3 at the elbow sphere.

    Each pass was a torque step of ~10 N m in one period (a new slot's
    fresh integrals on another Jacobian row); with the transfer the peak
    rate falls by an order of magnitude, at the same clearance and tracking.
    """
    scenario = load_scenario("pose_elbow")
    transferred = run_scenario(scenario, AdaptiveControllerConfig()).metrics
    stepped = run_scenario(scenario, AdaptiveControllerConfig(swap_transfer_time=0.0)).metrics
    assert stepped["torque_rate_max_Nm_per_s"] > 5000.0
    assert transferred["torque_rate_max_Nm_per_s"] < 2000.0
    assert transferred["max_soi_penetration_m"] <= 0.005
    assert transferred["ee_rms_error_m"] <= 0.005
    assert transferred["ee_rot_rms_error_rad"] <= 0.02
