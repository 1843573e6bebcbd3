"""The adaptive controller's start: it takes over the torque holding the arm."""

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator

from oac_drake.core.activation_zone import constraint_weights, displaced_shares
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError
from oac_drake.metrics import torque_rates
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.adaptive_controller import AdaptiveController, AdaptiveControllerConfig
from oac_drake.systems.adaptive_start import (
    MIN_SEEDED_WEIGHT,
    check_start_torque,
    gravity_holding_torque,
    start_bias_integrals,
)

Q0 = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])


def _first_torques(arm, reference, active=None, **config):
    """The actuation before the first step and after it, at rest at Q0."""
    controller = AdaptiveController(arm, AdaptiveControllerConfig(saturate=False, **config))
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.get_state_input_port().FixValue(context, np.concatenate([Q0, np.zeros(7)]))
    controller.get_ee_reference_input_port().FixValue(context, reference)
    if active is not None:
        controller.get_active_constraints_input_port().FixValue(context, Value[object](active))
    simulator.Initialize()
    before = controller.get_actuation_output_port().Eval(context).copy()
    simulator.AdvanceTo(0.0005)
    return before, controller.get_actuation_output_port().Eval(context).copy()


def _at_rest_on_the_tip(arm):
    points, _ = arm.chain_points_at(Q0)
    return np.concatenate([points[-1], np.zeros(6)])


def test_the_default_start_outputs_the_gravity_holding_torque(arm):
    holding = gravity_holding_torque(arm, Q0)
    assert np.abs(holding).max() > 10.0  # the shoulder carries the arm: a real torque
    before, after = _first_torques(arm, _at_rest_on_the_tip(arm))
    np.testing.assert_allclose(before, holding, atol=1e-9)
    np.testing.assert_allclose(after, holding, atol=1e-6 * np.abs(holding).max())


def _pairs_in_the_zone(arm, depths, zone):
    """The rows at Q0 of spheres beside links 3 and 5, each ``depths[i]`` of ``zone`` in."""
    points, axes = arm.chain_points_at(Q0)
    soi, centers = 0.1, []
    for link, depth in zip((3, 5), depths):
        middle = 0.5 * (points[link] + points[link + 1])
        along = points[link + 1] - points[link]
        side = np.cross(along, [0.0, 0.0, 1.0])
        side /= np.linalg.norm(side)
        centers.append(middle + (soi + (1.0 - depth) * zone) * side)
    obstacles = ObstacleSet(np.array(centers), soi_radii=soi)
    return evaluate_constraints(points, axes, np.zeros(7), obstacles, 4, "closest", None, zone)


@pytest.mark.parametrize("depths", [(0.1, 0.3), (0.2, 0.2), (0.3, 0.1)])
def test_the_start_takes_over_with_pairs_already_in_the_zone(arm, depths):
    # A pair in the zone displaces part of a posture row from the first step:
    # the bias is seeded on the rows as weighted then, so the first step
    # still outputs the holding torque.
    zone = 0.03
    active = _pairs_in_the_zone(arm, depths, zone).active
    assert len(active.g) >= 2 and (active.g > 0.0).all() and (active.g < zone).all()
    holding = gravity_holding_torque(arm, Q0)
    before, after = _first_torques(arm, _at_rest_on_the_tip(arm), active, activation_zone=zone)
    np.testing.assert_allclose(before, holding, atol=1e-9)
    np.testing.assert_allclose(after, holding, atol=1e-6 * np.abs(holding).max())


def test_a_posture_row_nearly_displaced_at_the_start_gets_no_outsized_bias(arm):
    # Deep in the zone the displaced posture row weighs almost nothing; scaled
    # by 1 / weight its bias would be huge when the pair leaves. It gets none,
    # the other rows take what they can, and the first step is no further
    # from the holding torque than with the bias seeded as if no pair were near.
    zone, holding = 0.03, gravity_holding_torque(arm, Q0)
    active = _pairs_in_the_zone(arm, (0.99, 0.2), zone).active
    reference = _at_rest_on_the_tip(arm)
    _, after = _first_torques(arm, reference, active, activation_zone=zone)
    controller = AdaptiveController(arm, AdaptiveControllerConfig(activation_zone=zone))
    table, m = controller._table, controller._m
    seeded = start_bias_integrals(arm, Q0, holding, controller._posture_jacobian, table, m)
    weighted = start_bias_integrals(
        arm, Q0, holding, controller._posture_jacobian, table, m, active, zone
    )
    assert np.abs(weighted).max() <= np.abs(seeded).max() / MIN_SEEDED_WEIGHT
    # Seeded as if no pair were near, the first step would miss the displaced
    # part of each posture row's bias torque.
    points, _ = arm.chain_points_at(Q0)
    shares = displaced_shares(constraint_weights(active, len(active.g), points, zone))
    r = controller._r
    missing = np.zeros(r)
    missing[r - 1 - np.arange(len(shares))] = shares
    d = table[m : m + r, 0] + table[m : m + r, 6] * seeded[m:]
    unweighted_miss = np.abs(controller._posture_jacobian.T @ (missing * d)).max()
    assert unweighted_miss > 0.3  # N m within one period: a step of 300 N m/s and more
    assert np.abs(after - holding).max() < unweighted_miss


def test_a_given_start_torque_is_taken_over(arm):
    torque = np.linspace(-3.0, 3.0, 7)
    before, after = _first_torques(arm, _at_rest_on_the_tip(arm), start_torque=tuple(torque))
    np.testing.assert_allclose(before, torque, atol=1e-9)
    np.testing.assert_allclose(after, torque, atol=1e-6)


def test_the_zero_start_outputs_no_bias(arm):
    before, after = _first_torques(arm, _at_rest_on_the_tip(arm), start_torque="zero")
    np.testing.assert_array_equal(before, np.zeros(7))
    assert np.abs(after).max() < 1e-9


@pytest.mark.parametrize(
    "value, words",
    [
        ("warm", "'gravity', 'zero'"),
        ((1.0, 2.0), "7 finite joint torques"),
        ((np.nan,) * 7, "7 finite joint torques"),
        ("", "'gravity', 'zero'"),
    ],
)
def test_a_bad_start_torque_is_refused(arm, value, words):
    with pytest.raises(InvalidInputError, match="start_torque") as error:
        AdaptiveController(arm, AdaptiveControllerConfig(start_torque=value))
    assert words in str(error.value)
    with pytest.raises(InvalidInputError):
        check_start_torque(value, 7)


def test_the_arm_does_not_sag_at_the_start():
    """Closed loop: the gravity start keeps the start-up torque rate of a free move small."""
    scenario = load_scenario("elbow_sphere")
    rates = {}
    for start in ("gravity", "zero"):
        run = run_scenario(scenario, AdaptiveControllerConfig(start_torque=start), duration=0.06)
        series = run.series
        rates[start] = torque_rates(series.times, series.torques).max()
    assert rates["zero"] > 1_000.0  # the sag this start removes
    assert rates["gravity"] < 550.0
