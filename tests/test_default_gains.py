"""Default gains: the shipped arm's tables, and gains from the inertia of any other arm."""

import dataclasses
import re

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.model.arm import add_arm, default_arm_path
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.adaptive_controller import (
    AdaptiveController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.default_gains import SHIPPED_HOLD_KD, SHIPPED_HOLD_KP, hold_gains


@pytest.fixture(scope="module")
def six_joint_model(tmp_path_factory):
    """The shipped arm with its last joint welded: a 6-joint chain."""
    text = default_arm_path().read_text()
    text = text.replace(
        '<joint name="joint7" type="revolute">', '<joint name="joint7" type="fixed">'
    )
    text = re.sub(r'<transmission name="joint7_trans">.*?</transmission>', "", text, flags=re.S)
    path = tmp_path_factory.mktemp("arm6") / "arm6.urdf"
    path.write_text(text)
    return path


def test_the_shipped_arm_keeps_its_tuned_tables(arm):
    kp, kd = hold_gains(arm)
    np.testing.assert_array_equal(kp, SHIPPED_HOLD_KP)
    np.testing.assert_array_equal(kd, SHIPPED_HOLD_KD)


def test_another_arm_gets_gains_from_its_inertia(six_joint_model):
    plant = MultibodyPlant(0.001)
    _, arm6 = add_arm(plant, six_joint_model)
    kp, kd = hold_gains(arm6)
    inertia = arm6.joint_inertias()
    assert kp.shape == kd.shape == (6,) and np.all(inertia > 0)
    # Heavier joints are held harder, and each joint's explicit 1 ms damping
    # stays inside its stability limit kd dt / I < 2, the lightest included.
    assert np.argmax(kp) in (0, 1)
    assert np.all(kd * 0.001 / inertia < 2.0)
    assert not np.array_equal(kp[:6], np.array(SHIPPED_HOLD_KP)[:6])


@pytest.mark.parametrize("controller", ["adaptive", "qp", "diffik", "potential"])
def test_every_controller_runs_a_six_joint_arm_with_its_defaults(six_joint_model, controller):
    demo = load_scenario("elbow_sphere")
    # Not the shipped model, this arm's links are its capsules (7 cm thick):
    # the demo's SOI, sized for the shipped arm's chain, would hold them at the
    # start.
    obstacles = [dataclasses.replace(o, soi_radius=0.12) for o in demo.obstacles]
    scenario = demo.replace(
        arm_model=str(six_joint_model),
        initial_positions=[0.0, 0.6, 0.0, -1.4, 0.0, 0.9],
        obstacles=obstacles,
    )
    result = run_scenario(scenario, controller, duration=0.5)
    assert result.metrics["status"] == "ok", result.metrics
    assert result.metrics["ee_final_error_m"] < 0.02
    assert np.isfinite(result.series.torques).all() and result.series.torques.shape[1] == 6


def test_full_pose_task_runs_with_the_default_posture_gains(arm):
    controller = AdaptiveController(arm, AdaptiveControllerConfig(task_dimension=6))
    assert controller.redundancy == 1
    from pydrake.systems.analysis import Simulator

    context = controller.CreateDefaultContext()
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    controller.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
    controller.get_ee_reference_input_port().FixValue(context, np.zeros(18))
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.01)
    status = controller.get_status_output_port().Eval(simulator.get_context())
    assert int(status[0]) == ControllerStatus.OK
    assert np.isfinite(controller.get_actuation_output_port().Eval(simulator.get_context())).all()
