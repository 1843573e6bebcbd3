"""Non-finite rows, settings and outputs latch FAULT; configs keep the scenario's period."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from harness import SystemHarness

from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.systems.adaptive_controller import (
    AdaptiveController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.potential_controller import (
    PotentialController,
    PotentialControllerConfig,
)
from oac_drake.systems.qp_controller import QpControllerConfig

Q0 = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])
FAULT = int(ControllerStatus.FAULT)


def _inputs(arm, q=Q0):
    points, axes = arm.chain_points_at(q)
    obstacle = ObstacleSet(np.array([points[3] + [0.0, 0.1, 0.0]]), soi_radii=0.15)
    active = evaluate_constraints(points, axes, np.zeros(7), obstacle, 4, "closest").active
    assert active.count > 0
    return {
        "state": np.concatenate([q, np.zeros(7)]),
        "ee_reference": np.concatenate([points[-1], np.zeros(6)]),
        "active_constraints": active,
    }


def _controller(arm, which: int, **settings):
    if which == 0:
        return AdaptiveController(arm, AdaptiveControllerConfig(**settings))
    return PotentialController(arm, PotentialControllerConfig(**settings))


@pytest.mark.parametrize("row", ["g", "error_rate", "jacobian"])
@pytest.mark.parametrize("which", [0, 1], ids=["adaptive", "potential"])
def test_a_non_finite_constraint_row_latches_fault(arm, caplog, row, which):
    inputs = _inputs(arm)
    controller = _controller(arm, which)
    harness = SystemHarness(controller, 0.001, **inputs)
    output = controller.get_output_port(0).get_name()
    assert int(harness.step()["status"][0]) != FAULT
    active = inputs["active_constraints"]
    bad = getattr(active, row).copy()
    bad.flat[0] = np.nan
    harness.fix(active_constraints=active._replace(**{row: bad}))
    with caplog.at_level(logging.ERROR):
        outputs = harness.step()
    assert int(outputs["status"][0]) == FAULT
    assert "FAULT" in caplog.text
    assert np.isfinite(outputs[output]).all()
    harness.fix(active_constraints=active)  # latched until re-initialized
    assert int(harness.step(3)["status"][0]) == FAULT
    assert controller.step_times_us().size == 5


@pytest.mark.parametrize("which", [0, 1], ids=["adaptive", "potential"])
def test_a_nan_posture_reference_is_refused_when_the_controller_is_made(arm, which):
    """It used to pass, and latch FAULT at the first step: a setting, not a fault of the run."""
    n = 7 if which else 4
    with pytest.raises(InvalidInputError, match="posture_reference.*finite"):
        _controller(arm, which, posture_reference=(np.nan,) * n)


def test_an_soi_radius_of_1e300_gives_a_fault_and_a_finite_torque(arm, caplog):
    """Rows whose values overflow inside the step: g = -1e300 is finite, E^2 is not."""
    inputs = _inputs(arm)
    points, axes = arm.chain_points_at(Q0)
    huge = ObstacleSet(np.array([points[3] + [0.0, 0.1, 0.0]]), soi_radii=1e300)
    inputs["active_constraints"] = evaluate_constraints(
        points, axes, np.zeros(7), huge, 4, "closest"
    ).active
    controller = _controller(arm, 0)
    with caplog.at_level(logging.ERROR), np.errstate(over="ignore", invalid="ignore"):
        outputs = SystemHarness(controller, 0.001, **inputs).step(3)
    assert int(outputs["status"][0]) == FAULT
    assert "FAULT latched" in caplog.text
    assert np.isfinite(outputs["actuation"]).all()


def test_position_noise_of_1e300_gives_a_fault_and_a_finite_torque(arm, caplog):
    """A measured state that is finite but absurd (noise of 1e300 rad)."""
    controller = _controller(arm, 0)
    harness = SystemHarness(controller, 0.001, **_inputs(arm))
    harness.step()
    noise = 1e300 * np.random.default_rng(0).standard_normal(7)
    harness.fix(state=np.concatenate([Q0 + noise, np.zeros(7)]))
    with caplog.at_level(logging.ERROR), np.errstate(over="ignore", invalid="ignore"):
        outputs = harness.step(3)
    assert int(outputs["status"][0]) == FAULT
    assert "FAULT latched" in caplog.text
    assert np.isfinite(outputs["actuation"]).all()


@pytest.mark.parametrize(
    "config",
    [AdaptiveControllerConfig, PotentialControllerConfig],
)
@pytest.mark.parametrize("period", [np.inf, np.nan, 0.0, -0.001])
def test_a_config_period_must_be_finite_and_positive(config, period):
    with pytest.raises(InvalidInputError, match="period"):
        config(period=period)


@pytest.mark.parametrize(
    "config",
    [
        AdaptiveControllerConfig(period=0.002),
        AdaptiveControllerConfig(period=0.002, obstacle_constraints=False),
        PotentialControllerConfig(period=0.002),
        QpControllerConfig(period=0.002),
    ],
)
def test_a_config_period_other_than_the_scenario_is_refused(config):
    with pytest.raises(InvalidInputError, match=r"0\.002.*control_period = 0\.001"):
        build_scenario_diagram(load_scenario("elbow_sphere"), config, monitors=False)


def test_a_config_period_of_none_is_the_scenario_period():
    scenario = load_scenario("elbow_sphere").replace(control_period=0.002)
    built = build_scenario_diagram(scenario, AdaptiveControllerConfig(), monitors=False)
    controller = built.controller.systems["controller"]
    assert controller._dt == 0.002
    assert built.controller_name == "adaptive"
    blind = build_scenario_diagram(
        scenario, AdaptiveControllerConfig(obstacle_constraints=False), monitors=False
    )
    assert blind.controller_name == "none"
    ctrl = blind.controller.systems["controller"]
    context = ctrl.GetMyContextFromRoot(blind.diagram.CreateDefaultContext())
    assert not ctrl.get_active_constraints_input_port().HasValue(context)


def test_an_unknown_controller_is_refused_with_the_names():
    with pytest.raises(InvalidInputError, match="adaptive"):
        build_scenario_diagram(load_scenario("elbow_sphere"), "pid")
    with pytest.raises(InvalidInputError, match="AdaptiveControllerConfig"):
        build_scenario_diagram(load_scenario("elbow_sphere"), {"period": 0.001})


@pytest.mark.parametrize("bad", ["row", "state_noise"])
def test_the_compiled_steps_own_checks_latch_fault_as_the_base_does(arm, caplog, bad):
    """With a chain checked, the compiled adaptive step runs the FAULT checks in its kernel.

    A non-finite row is refused before the step writes anything; a finite
    but absurd state (1e300 rad) gives non-finite outputs, found after it.
    """
    inputs = _inputs(arm)
    inputs["chain_kinematics"] = arm.chain_points_at(Q0)
    controller = _controller(arm, 0)
    harness = SystemHarness(controller, 0.001, **inputs)
    assert int(harness.step(2)["status"][0]) != FAULT
    if not controller.checks_in_step:
        pytest.skip("the numpy path checks in the base")
    assert controller._chain_checked  # later steps check in the kernel
    if bad == "row":
        active = inputs["active_constraints"]
        jacobian = active.jacobian.copy()
        jacobian[0, 0] = np.nan
        harness.fix(active_constraints=active._replace(jacobian=jacobian))
        message = "non-finite input"
    else:
        noise = 1e300 * np.random.default_rng(0).standard_normal(7)
        harness.fix(state=np.concatenate([Q0 + noise, np.zeros(7)]))
        message = "non-finite output"
    with caplog.at_level(logging.ERROR), np.errstate(over="ignore", invalid="ignore"):
        outputs = harness.step(3)  # the overflow reaches the gains a step after the integrals
    assert int(outputs["status"][0]) == FAULT
    assert message in caplog.text
    assert all(np.isfinite(value).all() for value in outputs.values())
