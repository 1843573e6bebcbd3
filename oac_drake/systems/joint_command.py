"""Joint-space command systems: a velocity command integrated, a measured state made finite."""

from __future__ import annotations

from typing import cast

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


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
        """Declares the state, the two inputs, the events and the output.

        Args:
            num_joints: n, the size of the command.
            period: the integration (control) period [s].
        """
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
        measured = cast(np.ndarray, self._measured_port.Eval(context))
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

    .. pydrake_system::

        name: FiniteStateFilter
        input_ports:
        - measured_state
        - desired_state
        output_ports:
        - state

    A non-finite measured state would make the tracker's inverse-dynamics
    torque non-finite and the plant's step with it (Drake's
    InverseDynamicsController refuses one outright, and its PID's integral
    state stalls the integrator on a NaN error). Through this filter the
    tracker sees the commanded state where the measurement is missing (and 0
    where that is missing too), so it follows the command.
    """

    def __init__(self, num_joints: int):
        """Declares the two inputs and the output.

        Args:
            num_joints: n; the ports carry [q; v] (2n).
        """
        super().__init__()
        size = 2 * num_joints
        self._measured_port = self.DeclareVectorInputPort("measured_state", size)
        self._desired_port = self.DeclareVectorInputPort("desired_state", size)
        self._state_port = self.DeclareVectorOutputPort("state", BasicVector(size), self._calc)

    def get_measured_state_input_port(self):
        return self._measured_port

    def get_desired_state_input_port(self):
        return self._desired_port

    def get_state_output_port(self):
        return self._state_port

    def _calc(self, context, output):
        measured = cast(np.ndarray, self._measured_port.Eval(context))
        if np.isfinite(measured).all():
            output.SetFromVector(measured)
            return
        desired = cast(np.ndarray, self._desired_port.Eval(context))
        filled = np.where(np.isfinite(measured), measured, desired)
        output.SetFromVector(np.where(np.isfinite(filled), filled, 0.0))
