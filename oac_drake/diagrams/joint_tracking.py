"""Shared wiring for kinematic controllers: velocity command -> joint torques.

Velocity-level controllers (Drake's DiffIK, the potential-field baseline) emit a
joint velocity command. This wiring integrates it into a joint position
command and tracks that with Drake's ``InverseDynamicsController`` on a
nominal model of the arm (the arm alone: a scenario's payload is unknown to
every controller), then clips the torques to the actuators' effort limits.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import OutputPort
from pydrake.systems.primitives import MatrixGain, Saturation

from oac_drake.diagrams.controller_wiring import ControllerWiring
from oac_drake.model.arm import nominal_arm
from oac_drake.systems.joint_command import FiniteStateFilter, VelocityCommandIntegrator


def add_joint_tracking(
    wiring: ControllerWiring, prefix: str, kp: np.ndarray, kd: np.ndarray
) -> tuple[VelocityCommandIntegrator, OutputPort]:
    """Adds integrator -> inverse dynamics -> saturation -> ``wiring.actuation``.

    Systems added (named): ``{prefix}_integrator``, ``{prefix}_inverse_dynamics``,
    ``{prefix}_finite_state``, ``{prefix}_to_actuation``, ``{prefix}_saturation``.

    Args:
        wiring: where the tracking plugs in; it reads ``wiring.state`` and
            drives ``wiring.actuation``.
        prefix: the systems' name prefix.
        kp: (n,) position gains of the inverse-dynamics controller, chain
            order [1/s^2] (Drake multiplies them by the mass matrix).
        kd: (n,) its velocity gains [1/s].

    Returns:
        The integrator (connect its ``commanded_velocity`` input) and the
        saturated actuation output port.
    """
    b, arm, scenario = wiring.builder, wiring.arm, wiring.scenario
    n = arm.num_joints
    model = nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
    integrator = wiring.add(
        f"{prefix}_integrator", VelocityCommandIntegrator(n, scenario.control_period)
    )
    b.Connect(wiring.state, integrator.get_state_input_port())
    tracker = wiring.add(
        f"{prefix}_inverse_dynamics",
        InverseDynamicsController(model.plant, kp, np.zeros(n), kd, False),  # type: ignore[arg-type]  # pydrake stub
    )
    measured = wiring.add(f"{prefix}_finite_state", FiniteStateFilter(n))
    b.Connect(wiring.state, measured.get_measured_state_input_port())
    b.Connect(integrator.get_desired_state_output_port(), measured.get_desired_state_input_port())
    b.Connect(measured.get_state_output_port(), tracker.get_input_port_estimated_state())
    b.Connect(integrator.get_desired_state_output_port(), tracker.get_input_port_desired_state())
    # Generalized forces to actuator order (B is a permutation for our arms).
    B = model.plant.MakeActuationMatrix()
    to_actuation = wiring.add(f"{prefix}_to_actuation", MatrixGain(B.T))
    effort = arm.effort_limits()[np.argsort(arm.actuation_indices())]
    saturation = wiring.add(f"{prefix}_saturation", Saturation(-effort, effort))  # type: ignore[arg-type]  # pydrake stub
    b.Connect(tracker.get_output_port_generalized_force(), to_actuation.get_input_port())
    b.Connect(to_actuation.get_output_port(), saturation.get_input_port())
    b.Connect(saturation.get_output_port(), wiring.actuation)
    return integrator, saturation.get_output_port()
