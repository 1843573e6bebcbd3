"""Shared wiring for kinematic controllers: velocity command -> joint torques.

Velocity-level controllers (Drake's DiffIK, the potential-field baseline) emit a
joint velocity command. This module integrates it into a joint position
command and tracks that with Drake's ``InverseDynamicsController`` on a
nominal model of the arm (the arm alone: a scenario's payload is unknown to
every controller), then clips the torques to the actuators' effort limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import MatrixGain, Saturation

from oac_drake.model.arm import nominal_arm


class VelocityCommandIntegrator(LeafSystem):
    """Integrates a joint velocity command into a desired joint state.

    .. pydrake_system::

        name: VelocityCommandIntegrator
        input_ports:
        - commanded_velocity
        - state
        output_ports:
        - desired_state

    The position command starts at the measured position (initialization
    event) and advances by ``period * commanded_velocity`` each period; the
    output is [q_cmd; v_cmd]. A non-finite command is replaced by zero.
    """

    def __init__(self, num_joints: int, period: float):
        super().__init__()
        n = num_joints
        self._n, self._dt = n, period
        self._state_index = self.DeclareDiscreteState(2 * n)
        self._command_port = self.DeclareVectorInputPort("commanded_velocity", n)
        self._measured_port = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self._desired_port = self.DeclareStateOutputPort("desired_state", self._state_index)

    def get_commanded_velocity_input_port(self):
        return self._command_port

    def get_state_input_port(self):
        return self._measured_port

    def get_desired_state_output_port(self):
        return self._desired_port

    def _initialize(self, context, discrete_state):
        measured = self._measured_port.Eval(context)
        x = np.zeros(2 * self._n)
        # A joint not measured at the start is commanded to 0 (never NaN: the
        # tracker downstream would turn it into a NaN torque).
        x[: self._n] = np.where(np.isfinite(measured[: self._n]), measured[: self._n], 0.0)
        discrete_state.set_value(self._state_index, x)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state_index).value()
        command = np.asarray(self._command_port.Eval(context))
        command = np.where(np.isfinite(command), command, 0.0)
        out = np.empty_like(x)
        out[: self._n] = x[: self._n] + self._dt * command
        out[self._n :] = command
        discrete_state.set_value(self._state_index, out)


class FiniteStateFilter(LeafSystem):
    """The measured state, with each non-finite entry replaced by the desired one.

    Drake's InverseDynamicsController refuses a non-finite state (a failed
    assertion) and its PID integrates continuous states, which a NaN error
    stalls forever: a sensor dropout would hang the simulation. Through this
    filter the tracker sees the commanded state where the measurement is
    missing, so it follows the command (the controllers stop it on a FAULT).
    """

    def __init__(self, num_joints: int):
        super().__init__()
        size = 2 * num_joints
        self._measured_port = self.DeclareVectorInputPort("measured_state", size)
        self._desired_port = self.DeclareVectorInputPort("desired_state", size)
        self.DeclareVectorOutputPort("state", BasicVector(size), self._calc)

    def _calc(self, context, output):
        measured = self._measured_port.Eval(context)
        if np.isfinite(measured).all():
            output.SetFromVector(measured)
            return
        desired = self._desired_port.Eval(context)
        filled = np.where(np.isfinite(measured), measured, desired)
        output.SetFromVector(np.where(np.isfinite(filled), filled, 0.0))


class ZeroStatus(LeafSystem):
    """A ``status`` port ([code, count]) for controllers that report nothing."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("status", BasicVector(2), lambda c, o: o.SetZero())


@dataclass
class PipelineController:
    """Stands for a controller made of several systems, as the builder expects."""

    actuation_port: object
    status_port: object
    redundancy: int
    step_times: object  # callable returning an array of step durations [us]

    def get_actuation_output_port(self):
        return self.actuation_port

    def get_status_output_port(self):
        return self.status_port

    def step_times_us(self) -> np.ndarray:
        return np.asarray(self.step_times(), dtype=float)


def add_joint_tracking(
    wiring,
    prefix: str,
    kp: np.ndarray,
    kd: np.ndarray,
    ki: np.ndarray | None = None,
) -> tuple[VelocityCommandIntegrator, object]:
    """Adds integrator -> inverse dynamics -> saturation -> plant actuation.

    Returns the integrator (connect its ``commanded_velocity`` input) and the
    saturated actuation output port.
    """
    b, arm, scenario = wiring.builder, wiring.arm, wiring.scenario
    n = arm.num_joints
    model = nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
    integrator = b.AddNamedSystem(
        f"{prefix}_integrator", VelocityCommandIntegrator(n, scenario.control_period)
    )
    b.Connect(wiring.state_port, integrator.get_state_input_port())
    tracker = b.AddNamedSystem(
        f"{prefix}_inverse_dynamics",
        InverseDynamicsController(model.plant, kp, np.zeros(n) if ki is None else ki, kd, False),
    )
    measured = b.AddNamedSystem(f"{prefix}_finite_state", FiniteStateFilter(n))
    b.Connect(wiring.state_port, measured.get_input_port(0))
    b.Connect(integrator.get_desired_state_output_port(), measured.get_input_port(1))
    b.Connect(measured.get_output_port(), tracker.get_input_port_estimated_state())
    b.Connect(integrator.get_desired_state_output_port(), tracker.get_input_port_desired_state())
    # Generalized forces to actuator order (B is a permutation for our arms).
    B = model.plant.MakeActuationMatrix()
    to_actuation = b.AddNamedSystem(f"{prefix}_to_actuation", MatrixGain(B.T))
    effort = arm.effort_limits()[np.argsort(arm.actuation_indices())]
    saturation = b.AddNamedSystem(f"{prefix}_saturation", Saturation(-effort, effort))
    b.Connect(tracker.get_output_port_generalized_force(), to_actuation.get_input_port())
    b.Connect(to_actuation.get_output_port(), saturation.get_input_port())
    b.Connect(saturation.get_output_port(), wiring.actuation_input_port)
    return integrator, saturation.get_output_port()
