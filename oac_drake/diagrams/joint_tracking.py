"""Shared wiring for kinematic controllers: velocity command -> joint torques.

Velocity-level controllers (Drake's DiffIK, the potential-field baseline) emit a
joint velocity command. This wiring integrates it into a joint position
command and tracks that by inverse dynamics on a nominal model of the arm (the
arm alone: a scenario's payload is unknown to every controller), then clips
the torques to the actuators' effort limits.

The tracker is Drake's ``InverseDynamics`` fed a PD acceleration built from
``MatrixGain`` and ``Adder``: the torque of ``InverseDynamicsController`` with
no integral gain, to the bit, without its PID's integral state. That state is
continuous, and a diagram with any continuous state makes the simulator run an
integrator between the plant's discrete steps (three to four extra
evaluations of the tracker's inputs per step).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import OutputPort
from pydrake.systems.primitives import Adder, MatrixGain, Saturation

from oac_drake.diagrams.controller_wiring import ControllerWiring
from oac_drake.model.nominal import nominal_arm
from oac_drake.systems.joint_command import FiniteStateFilter, VelocityCommandIntegrator


def add_joint_tracking(
    wiring: ControllerWiring, prefix: str, kp: np.ndarray, kd: np.ndarray
) -> tuple[VelocityCommandIntegrator, OutputPort]:
    """Adds integrator -> inverse dynamics -> saturation -> ``wiring.actuation``.

    Systems added (named): ``{prefix}_integrator``, ``{prefix}_finite_state``,
    ``{prefix}_negated_state``, ``{prefix}_state_error`` (desired - measured),
    ``{prefix}_pd`` (the desired acceleration kp e_q + kd e_v),
    ``{prefix}_inverse_dynamics``, ``{prefix}_to_actuation``, ``{prefix}_saturation``.

    Args:
        wiring: where the tracking plugs in; it reads ``wiring.state`` and
            drives ``wiring.actuation``.
        prefix: the systems' name prefix.
        kp: (n,) position gains of the inverse-dynamics controller, chain
            order [1/s^2] (inverse dynamics multiplies them by the mass matrix).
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
    desired = integrator.get_desired_state_output_port()
    measured_state = wiring.state
    if not wiring.state_is_finite:
        # A missing measurement would make the torque non-finite: the filter
        # puts the command in its place. A Python call every step, so only
        # where the state can have one.
        measured = wiring.add(f"{prefix}_finite_state", FiniteStateFilter(n))
        b.Connect(wiring.state, measured.get_measured_state_input_port())
        b.Connect(desired, measured.get_desired_state_input_port())
        measured_state = measured.get_state_output_port()
    # desired + (-measured) is the exact difference, as the PID forms it.
    negated = wiring.add(f"{prefix}_negated_state", MatrixGain(-np.eye(2 * n)))  # type: ignore[arg-type]  # pydrake stub
    error = wiring.add(f"{prefix}_state_error", Adder(2, 2 * n))
    pd_gains = np.hstack([np.diag(kp), np.diag(kd)])
    pd = wiring.add(f"{prefix}_pd", MatrixGain(pd_gains))  # type: ignore[arg-type]  # pydrake stub
    tracker = wiring.add(f"{prefix}_inverse_dynamics", InverseDynamics(model.plant))
    # InverseDynamics keeps a pointer to the plant, and its binding does not
    # keep the plant's owner alive: the system (which the diagram keeps) does.
    tracker.nominal_model = model  # type: ignore[attr-defined]
    b.Connect(measured_state, negated.get_input_port())
    b.Connect(desired, error.get_input_port(0))
    b.Connect(negated.get_output_port(), error.get_input_port(1))
    b.Connect(error.get_output_port(), pd.get_input_port())
    b.Connect(pd.get_output_port(), tracker.get_input_port_desired_acceleration())
    b.Connect(measured_state, tracker.get_input_port_estimated_state())
    # Generalized forces to actuator order (B is a permutation for our arms).
    B = model.plant.MakeActuationMatrix()
    to_actuation = wiring.add(f"{prefix}_to_actuation", MatrixGain(B.T))
    effort = arm.effort_limits()[np.argsort(arm.actuation_indices())]
    saturation = wiring.add(f"{prefix}_saturation", Saturation(-effort, effort))  # type: ignore[arg-type]  # pydrake stub
    b.Connect(tracker.get_output_port_generalized_force(), to_actuation.get_input_port())
    b.Connect(to_actuation.get_output_port(), saturation.get_input_port())
    b.Connect(saturation.get_output_port(), wiring.actuation)
    return integrator, saturation.get_output_port()
