"""The joint-speed governor: its bound, its torque, and the kernel against the numpy reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled.governor_kernels import govern, inverse_diagonal
from oac_drake.core.speed_governor import (
    SpeedGovernor,
    governor_share,
    governor_torque,
    speed_bound,
)
from oac_drake.errors import InvalidInputError
from oac_drake.systems.adaptive_config import AdaptiveControllerConfig

GOVERNOR = SpeedGovernor()
V_MAX = np.array([1.5, 1.5, 2.0])
LOWER, UPPER = np.array([-2.0, -1.0, -3.0]), np.array([2.0, 1.0, 3.0])
LIMITS = GOVERNOR.limits(LOWER, UPPER, V_MAX)
MASS = np.array([[0.5, 0.1, 0.0], [0.1, 0.3, 0.05], [0.0, 0.05, 0.1]])


def _torque(q, v, limits=LIMITS, mass=MASS):
    return governor_torque(np.asarray(q, float), np.asarray(v, float), limits, mass, 0.001,
                           GOVERNOR.as_array())  # fmt: skip


def test_no_torque_below_the_onset_far_from_the_limits():
    np.testing.assert_array_equal(_torque([0.0, 0.0, 0.0], 0.79 * V_MAX), 0.0)


def test_a_joint_over_the_onset_is_braked_against_its_motion():
    tau = _torque([0.0, 0.0, 0.0], [1.4, -1.4, 0.0])
    assert tau[0] < 0.0 < tau[1] and tau[2] == 0.0


def test_the_bound_falls_to_zero_at_the_margin_and_below_it_inside():
    settings_ = GOVERNOR.as_array()
    margin = np.array([0.02])
    far, at, inside = (speed_bound(np.array([d]), np.array([1.5]), margin, settings_)[0]
                       for d in (1.0, 0.02, 0.01))  # fmt: skip
    assert far == pytest.approx(0.8 * 1.5)
    assert at == pytest.approx(0.0)
    assert inside == pytest.approx(-0.01 / GOVERNOR.spring_time)


def test_a_joint_at_rest_inside_its_margin_is_pushed_back_out():
    margin = LIMITS[3, 1]
    tau = _torque([0.0, UPPER[1] - 0.5 * margin, 0.0], [0.0, 0.0, 0.0])
    assert tau[1] < 0.0 and tau[0] == 0.0


@pytest.mark.parametrize("none", [np.inf, 0.0])
def test_a_joint_without_a_velocity_limit_is_not_governed(none):
    limits = GOVERNOR.limits(LOWER, UPPER, np.array([none, 1.5, 2.0]))
    tau = _torque([0.0, 0.0, 0.0], [50.0, 0.0, 0.0], limits)
    np.testing.assert_array_equal(tau, 0.0)


def test_the_torque_is_continuous_across_the_bound():
    speeds = np.linspace(1.15, 1.25, 201)  # the bound is 1.2
    torques = np.array([_torque([0.0, 0.0, 0.0], [s, 0.0, 0.0])[0] for s in speeds])
    assert torques[0] == 0.0
    steps = np.abs(np.diff(torques))
    # Zero slope at the bound, growing smoothly: no step in value or slope.
    assert steps[np.flatnonzero(steps)[0]] < 0.05 * steps[-1]
    assert np.all(np.diff(steps) > -1e-12)


def test_the_torque_takes_gain_of_the_excess_out_per_period_on_the_joints_own_inertia():
    # Far past the smoothing width the excess is linear: -beta I / dt (e - w / 2).
    v = np.array([3.0, 0.0, 0.0])
    inertia = 1.0 / np.linalg.inv(MASS)[0, 0]
    excess = 3.0 - 1.2 - 0.5 * 0.2 * 1.5
    assert _torque([0.0, 0.0, 0.0], v)[0] == pytest.approx(-0.1 * inertia / 0.001 * excess)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 9), st.integers(0, 2**31 - 1))
def test_the_kernel_matches_the_numpy_reference(n, seed):
    rng = np.random.default_rng(seed)
    lower = -rng.uniform(0.5, 3.0, n)
    upper = rng.uniform(0.5, 3.0, n)
    v_max = np.where(rng.random(n) < 0.2, np.inf, rng.uniform(0.5, 3.0, n))
    limits = GOVERNOR.limits(lower, upper, v_max)
    a = rng.normal(size=(n, n))
    mass = a @ a.T + n * np.eye(n) * 0.1
    q = rng.uniform(lower - 0.05, upper + 0.05)
    v = rng.normal(scale=2.0, size=n)
    expected = governor_torque(q, v, limits, mass, 0.001, GOVERNOR.as_array())
    torque = np.zeros(n)
    govern(q, v, limits, mass, 0.001, GOVERNOR.as_array(), np.zeros((n + 3, n)), 1.0, torque)
    np.testing.assert_allclose(torque, expected, rtol=1e-12, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 10), st.integers(0, 2**31 - 1))
def test_the_inverse_diagonal_matches_numpy(n, seed):
    a = np.random.default_rng(seed).normal(size=(n, n))
    mass = a @ a.T + 0.1 * np.eye(n)
    out = np.zeros(n)
    inverse_diagonal(mass, np.zeros((n, n)), np.zeros(n), out)
    np.testing.assert_allclose(out, np.diag(np.linalg.inv(mass)), rtol=1e-10)


@pytest.mark.parametrize(
    "field, value",
    [("gain", 0.0), ("gain", 1.5), ("onset", 0.0), ("smoothing", -0.1),
     ("braking_time", 0.0), ("margin", 0.5), ("spring_time", float("nan"))],
)  # fmt: skip
def test_bad_governor_settings_are_refused(field, value):
    with pytest.raises(InvalidInputError, match=field):
        SpeedGovernor(**{field: value})


def test_bad_zone_settings_are_refused():
    with pytest.raises(InvalidInputError, match="widest_zone"):
        AdaptiveControllerConfig(widest_zone=-0.01)
    AdaptiveControllerConfig(activation_zone=0.12)  # wider than the default widest zone
    with pytest.raises(InvalidInputError, match="zone_lead"):
        AdaptiveControllerConfig(zone_lead=-1.0)
    with pytest.raises(InvalidInputError, match="start_ramp"):
        AdaptiveControllerConfig(start_ramp=float("inf"))
    with pytest.raises(InvalidInputError, match="speed_governor"):
        AdaptiveControllerConfig(speed_governor=0.1)  # type: ignore[arg-type]


@pytest.mark.parametrize("trial", [24, 104])
def test_the_governor_takes_a_fault_free_sweep_trial_within_the_smoothness_bounds(trial):
    """Trials 24 and 104 of ``sweep --trials 200 --seed 1``: a joint driven into its stop.

    Without the governor the avoidance drives a joint fast into its position
    limit in the plant (trial 24 at 3.8 times its velocity limit); with it
    the run keeps issue 21's bounds (docs/smooth_avoidance.md).
    """
    from oac_drake.analysis.sweep import random_scenario
    from oac_drake.simulation import run_scenario

    scenario = random_scenario(trial, 1, "none")
    governed = run_scenario(scenario, "adaptive").metrics
    free = run_scenario(scenario, AdaptiveControllerConfig(speed_governor=None)).metrics
    assert governed["torque_rate_p99_Nm_per_s"] <= 550.0
    assert governed["torque_rate_max_Nm_per_s"] <= 5000.0
    # The governor is not a bound: a joint may still pass its limit, and says so.
    assert governed["collisions"] == 0 and governed["status"] in ("ok", "overspeed")
    # Without the governor the run breaks the bounds the governed one keeps.
    assert free["torque_rate_max_Nm_per_s"] > 5000.0 or free["torque_rate_p99_Nm_per_s"] > 550.0
    assert governed["max_joint_speed_ratio"] < free["max_joint_speed_ratio"]
    assert free["max_joint_speed_ratio"] > 1.2 and free["status"] == "overspeed"


def test_the_governor_gives_way_deep_inside_an_soi():
    assert governor_share(np.zeros(0), 0.03) == 1.0
    assert governor_share(np.array([0.02, 0.001]), 0.03) == 1.0  # outside every SOI
    assert 0.9 < governor_share(np.array([0.02, -0.003]), 0.03) < 1.0
    assert governor_share(np.array([-0.05, 0.01]), 0.03) == 0.0
    assert governor_share(np.array([-0.05]), 0.0) == 1.0  # no zone: never gives way


def test_only_obstacle_rows_make_the_governor_give_way():
    g, kinds = np.array([-0.05, 0.01]), np.array([1, 0])  # a joint-limit row deep in its margin
    assert governor_share(g, 0.03, kinds) == 1.0
    assert governor_share(g, 0.03, np.array([0, 1])) == 0.0


def test_the_zones_lead_is_off_without_a_lead_or_a_zone_and_never_narrower_than_the_zone():
    from oac_drake.systems.adaptive_config import zone_lead

    assert zone_lead(AdaptiveControllerConfig(zone_lead=0.0)) == (0.0, 0.0)
    assert zone_lead(AdaptiveControllerConfig(activation_zone=0.0)) == (0.0, 0.0)
    assert zone_lead(AdaptiveControllerConfig(activation_zone=0.12)) == (0.1, 0.12)


def test_the_arms_own_rows_keep_the_zone_while_obstacle_pairs_widen():
    """A joint-limit or self row beyond the 3 cm zone is no candidate.

    The constraint system reports obstacle pairs out to the widest zone (9 cm).
    """
    from oac_drake.core.extra_rows import NearerThan

    class Source:
        def values(self, state):
            return np.array([[0.01, 0.05], [np.inf, 0.029]])

        def rows(self, links, columns, state):
            return ("rows", links, columns)

    near = NearerThan(Source(), 0.03)
    np.testing.assert_array_equal(near.values(None), [[0.01, np.inf], [np.inf, 0.029]])
    assert near.rows(np.array([0]), np.array([0]), None)[0] == "rows"


def test_the_adaptive_wiring_gives_the_arms_own_rows_the_zone():
    from oac_drake.core.extra_rows import NearerThan
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import load_scenario

    built = build_scenario_diagram(load_scenario("joint_limit"), "adaptive", monitors=False)
    constraints = built.diagram.GetSubsystemByName("obstacle_constraints")
    controller = built.diagram.GetSubsystemByName("controller")
    assert controller.activation_zone == pytest.approx(0.09)
    sources = constraints._extra_rows
    assert sources and all(isinstance(s, NearerThan) and s.distance == 0.03 for s in sources)
