"""Every controller name keeps the controller contract.

Each controller is added by its typed add function to a diagram of its own
(through :class:`ControllerWiring`), its inputs fixed by hand with the shared
harness; the closed-loop runs go through :func:`run_scenario` on small
generated arms of 6 and 8 joints.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from harness import SystemHarness
from pydrake.common.value import Value
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough
from serial_arm import write_serial_arm

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.diagrams.controller_configs import (
    add_controller,
    controller_names,
    resolve_controller,
)
from oac_drake.diagrams.controller_wiring import ControllerWiring
from oac_drake.model.arm import add_arm
from oac_drake.scenarios.scenario import ObstacleConfig, Scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.controller_status import ControllerStatus

CONTROLLERS = ["adaptive", "none", "qp", "diffik", "potential", "khatib"]
Q0 = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])
PERIOD = 0.001
VALID_CODES = {int(code) for code in ControllerStatus}


def test_the_contract_covers_every_controller_name():
    assert controller_names() == CONTROLLERS


def _scenario(arm, q0, arm_model=None) -> Scenario:
    points, _ = arm.chain_points_at(q0)
    tip, elbow = points[-1], points[len(q0) // 2]
    return Scenario(
        name="contract",
        arm_model=None if arm_model is None else str(arm_model),
        initial_positions=q0.tolist(),
        waypoints=[(tip + [0.04, -0.03, -0.03]).tolist()],
        durations=[0.3],
        duration=0.4,
        obstacles=[
            ObstacleConfig(center=(elbow + [0.0, 0.22, 0.0]).tolist(), radius=0.04, soi_radius=0.15)
        ],
        overload_policy="closest",
    )


class Pipeline:
    """One controller wired into a diagram whose inputs are the wiring's ports."""

    def __init__(self, name: str, arm_model=None, q0=Q0):
        plant = MultibodyPlant(PERIOD)
        _, arm = add_arm(plant, arm_model)
        n = arm.num_joints
        self.arm, self.n, self.q0 = arm, n, q0
        self.scenario = _scenario(arm, q0, arm_model)
        builder = DiagramBuilder()
        state = builder.AddNamedSystem("state_in", PassThrough(2 * n))
        reference = builder.AddNamedSystem("reference_in", PassThrough(9))
        obstacles = builder.AddNamedSystem(
            "obstacles_in", PassThrough(Value[object](ObstacleSet.empty()))
        )
        applied = builder.AddNamedSystem("applied", PassThrough(n))
        wiring = ControllerWiring(
            builder=builder,
            plant=plant,
            arm=arm,
            scenario=self.scenario,
            state=state.get_output_port(),
            ee_reference=reference.get_output_port(),
            obstacles=obstacles.get_output_port(),
            actuation=applied.get_input_port(),
        )
        self.added = add_controller(wiring, resolve_controller(name)[1])
        builder.ExportInput(state.get_input_port(), "state")
        builder.ExportInput(reference.get_input_port(), "ee_reference")
        builder.ExportInput(obstacles.get_input_port(), "obstacles")
        builder.ExportOutput(self.added.actuation, "actuation")
        builder.ExportOutput(self.added.status, "status")
        builder.ExportOutput(applied.get_output_port(), "applied")
        self.diagram = builder.Build()

    def harness(self) -> SystemHarness:
        points, _ = self.arm.chain_points_at(self.q0)
        o = self.scenario.obstacles[0]
        return SystemHarness(
            self.diagram,
            PERIOD,
            state=np.concatenate([self.q0, np.zeros(self.n)]),
            ee_reference=np.concatenate([points[-1], np.zeros(6)]),
            obstacles=ObstacleSet(np.array([o.center]), soi_radii=o.soi_radius),
        )


@pytest.fixture(scope="module", params=CONTROLLERS)
def pipeline(request) -> Pipeline:
    return Pipeline(request.param)


def test_port_sizes(pipeline):
    n = pipeline.n
    assert pipeline.added.actuation.size() == n
    assert pipeline.added.status.size() == 2
    assert pipeline.added.redundancy == n - 3
    outputs = pipeline.harness().step()
    assert outputs["actuation"].shape == (n,) and outputs["status"].shape == (2,)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_status_codes_are_controller_statuses_and_one_step_time_per_period(controller):
    # A pipeline of its own: the step times are those of its first run.
    pipeline = Pipeline(controller)
    harness = pipeline.harness()
    for periods in (1, 4, 10):
        outputs = harness.step(periods - harness.periods)
        code, count = outputs["status"]
        assert int(code) in VALID_CODES and code == int(code)
        assert count >= 0 and count == int(count)
        assert pipeline.added.step_times_us().size == periods
        assert np.isfinite(outputs["actuation"]).all()


def test_a_nan_state_latches_fault_with_a_finite_actuation(pipeline, caplog):
    harness = pipeline.harness()
    harness.step(3)
    state = np.concatenate([pipeline.q0, np.zeros(pipeline.n)])
    state[1] = np.nan
    harness.fix(state=state)
    with caplog.at_level(logging.ERROR):
        outputs = harness.step(3)
    assert int(outputs["status"][0]) == ControllerStatus.FAULT
    assert np.isfinite(outputs["actuation"]).all()
    assert np.isfinite(outputs["applied"]).all()


def test_a_nan_reference_latches_fault_with_a_finite_actuation(pipeline):
    harness = pipeline.harness()
    harness.step(2)
    harness.fix(ee_reference=np.full(9, np.nan))
    outputs = harness.step(2)
    assert int(outputs["status"][0]) == ControllerStatus.FAULT
    assert np.isfinite(outputs["actuation"]).all()


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("num_joints", [6, 8])
def test_short_closed_loop_on_generated_arms(tmp_path, controller, num_joints):
    path = write_serial_arm(tmp_path, num_joints)
    plant = MultibodyPlant(PERIOD)
    _, arm = add_arm(plant, path)
    q0 = np.resize([0.2, 0.5, -0.3, -0.9, 0.4], num_joints) * np.resize([1, 1, -1], num_joints)
    scenario = _scenario(arm, q0, path)
    result = run_scenario(scenario, controller, duration=0.3)
    metrics = result.metrics
    assert metrics["controller"] == controller
    assert metrics["status"] in ("ok", "overloaded", "relaxed", "overspeed"), metrics
    if metrics["status"] in ("ok", "overspeed"):  # no other status stood in its place
        speeding = metrics["max_joint_speed_ratio"] > 1.0
        assert metrics["status"] == ("overspeed" if speeding else "ok"), metrics
    for key in ("ee_rms_error_m", "ee_max_error_m", "kinetic_energy_integral_J_s"):
        assert np.isfinite(metrics[key]), (key, metrics[key])
    assert np.isfinite(result.series.torques).all()
    assert metrics["ee_max_error_m"] < 0.2


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_joint_over_its_velocity_limit_reports_overspeed_and_logs_it(controller, caplog):
    pipeline = Pipeline(controller)
    harness = pipeline.harness()
    n, joint = pipeline.n, 3
    limit = pipeline.arm.velocity_limits()[joint]
    state = np.concatenate([pipeline.q0, np.zeros(n)])
    state[n + pipeline.arm.velocity_indices[joint]] = 0.5 * limit
    harness.fix(state=state)
    assert int(harness.step(2)["status"][0]) == ControllerStatus.OK
    state[n + pipeline.arm.velocity_indices[joint]] = -1.5 * limit
    harness.fix(state=state)
    with caplog.at_level(logging.WARNING):
        outputs = harness.step(3)
    assert int(outputs["status"][0]) == ControllerStatus.OVERSPEED
    assert np.isfinite(outputs["actuation"]).all()
    warnings = [r.getMessage() for r in caplog.records if "velocity limit" in r.getMessage()]
    name = pipeline.arm.joints[joint].name()
    assert len(warnings) == 1 and f"joint {name} at 1.50 times" in warnings[0]  # once a second
    state[n + pipeline.arm.velocity_indices[joint]] = 0.0
    harness.fix(state=state)
    assert int(harness.step(1)["status"][0]) == ControllerStatus.OK  # not latched
