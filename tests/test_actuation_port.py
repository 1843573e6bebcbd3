"""The torque controllers' actuation port: their torques in the plant's actuator order."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from serial_arm import serial_arm_urdf

from oac_drake.model.arm import add_arm
from oac_drake.systems.adaptive_controller import AdaptiveController, AdaptiveControllerConfig
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.khatib_controller import KhatibController
from oac_drake.systems.qp_controller import QpController


@pytest.fixture(scope="module")
def shuffled_arm(tmp_path_factory):
    """A 5-joint arm whose actuators are declared last joint first."""
    text = serial_arm_urdf(5)
    transmissions = re.findall(r"<transmission .*?</transmission>", text, flags=re.S)
    text = re.sub(r"<transmission .*?</transmission>", "", text, flags=re.S)
    text = text.replace("</robot>", "".join(reversed(transmissions)) + "</robot>")
    path = tmp_path_factory.mktemp("shuffled") / "arm5.urdf"
    path.write_text(text)
    _, arm = add_arm(MultibodyPlant(0.001), path)
    assert not np.array_equal(arm.actuation_indices(), np.arange(5))
    return arm


def _controllers(arm):
    return [
        AdaptiveController(arm, AdaptiveControllerConfig()),
        QpController(arm),
        KhatibController(arm),
    ]


@pytest.mark.parametrize("which", [0, 1, 2])
def test_actuation_is_the_torque_slice_scattered_to_actuator_order(shuffled_arm, which):
    controller = _controllers(shuffled_arm)[which]
    n = shuffled_arm.num_joints
    q = np.array([0.2, 0.5, -0.3, -0.9, 0.4])
    points, _ = shuffled_arm.chain_points_at(q)
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(n)]))
    reference = np.concatenate([points[-1] + [0.03, -0.02, 0.01], np.zeros(6)])
    controller.get_ee_reference_input_port().FixValue(context, reference)
    simulator.Initialize()
    order = shuffled_arm.actuation_indices()
    for steps in (1, 5):
        simulator.AdvanceTo((steps - 0.5) * 0.001)
        packed = context.get_discrete_state(controller._state_index).value()
        torque = packed[controller._slices["torque"]]
        actuation = controller.get_actuation_output_port().Eval(context)
        assert np.abs(torque).max() > 0.0
        np.testing.assert_array_equal(actuation[order], torque)
    # The FAULT hold's torque reaches the port as well.
    controller.get_ee_reference_input_port().FixValue(context, np.full(9, np.nan))
    simulator.AdvanceTo(5.5 * 0.001)
    packed = context.get_discrete_state(controller._state_index).value()
    assert int(packed[controller._status_code]) == ControllerStatus.FAULT
    actuation = controller.get_actuation_output_port().Eval(context)
    np.testing.assert_array_equal(actuation[order], packed[controller._slices["torque"]])
