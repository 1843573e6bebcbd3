"""The faults a scenario injects between the plant and the controllers."""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import DiscreteTimeDelay, Saturation

from oac_drake.model.arm import ArmKinematics
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.faults import NoisyMeasurement


def add_faults(builder, scenario: Scenario, arm: ArmKinematics, state_port, actuation_port):
    """Inserts the scenario's injected faults; returns the ports controllers use.

    Controllers read the (noisy) measured state and drive the (delayed,
    saturated) actuation; metrics keep reading the plant's true state.
    """
    n = arm.num_joints
    if scenario.position_noise > 0 or scenario.velocity_noise > 0:
        noise = builder.AddNamedSystem(
            "measurement_noise",
            NoisyMeasurement(
                n,
                scenario.position_noise,
                scenario.velocity_noise,
                scenario.control_period,
                scenario.noise_seed,
            ),
        )
        builder.Connect(state_port, noise.get_state_input_port())
        state_port = noise.get_output_port()
    if scenario.torque_saturation:
        effort = arm.effort_limits()[np.argsort(arm.actuation_indices())]
        saturation = Saturation(-effort, effort)  # type: ignore[arg-type]  # pydrake stub
        builder.AddNamedSystem("torque_saturation", saturation)
        builder.Connect(saturation.get_output_port(), actuation_port)
        actuation_port = saturation.get_input_port()
    if scenario.actuation_delay_steps > 0:
        # DiscreteTimeDelay(period, s) keeps s + 1 samples: it delays a
        # continuous input by s periods, but the controllers' torque is a
        # state output that changes at the sample instants, which costs the
        # buffer one period more. s - 1 gives the s periods the field asks for.
        delay = builder.AddNamedSystem(
            "actuation_delay",
            DiscreteTimeDelay(scenario.control_period, scenario.actuation_delay_steps - 1, n),
        )
        builder.Connect(delay.get_output_port(), actuation_port)
        actuation_port = delay.get_input_port()
    return state_port, actuation_port


def fill_actuation_delay(diagram, root_context) -> None:
    """Fills the diagram's ``actuation_delay``, if any, with the torque it is sent now.

    Call after ``Simulator.Initialize``, which gives the controller its
    start torque. Drake's delay starts empty (zeros): without this the
    plant would get no torque for the delay's first periods, where a drive
    holds the command it has.
    """
    if not diagram.HasSubsystemNamed("actuation_delay"):
        return
    delay = diagram.GetSubsystemByName("actuation_delay")
    context = delay.GetMyMutableContextFromRoot(root_context)
    first = np.asarray(delay.get_input_port().Eval(context), dtype=float)
    buffer = context.get_mutable_discrete_state(0)
    buffer.SetFromVector(np.tile(first, buffer.size() // first.size))
