"""Stepping a system a control period at a time with its inputs fixed by hand."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, PortDataType


class SystemHarness:
    """One system in a diagram of its own, every input exported and fixed.

    Args:
        system: the system under test: a LeafSystem is added to a diagram
            of its own (once: a system belongs to one diagram); a Diagram
            is used as it is, its exported ports being the inputs and outputs.
        period: its update period [s]; :meth:`step` advances by whole periods.
        inputs: input port name -> value (an array for a vector port, any
            object for an abstract one); unnamed inputs stay unconnected.
    """

    def __init__(self, system, period: float, **inputs):
        self.system = system
        self.diagram = system if isinstance(system, Diagram) else _alone(system)
        self.period = period
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.periods = 0
        self.fix(**inputs)
        self.simulator.Initialize()

    def fix(self, **inputs) -> None:
        """Fixes the named inputs to new values (from the next update on)."""
        for name, value in inputs.items():
            port = self.diagram.GetInputPort(name)
            if port.get_data_type() == PortDataType.kAbstractValued:
                wrapped = value if isinstance(value, AbstractValue) else Value[object](value)
                port.FixValue(self.context, wrapped)
            else:
                port.FixValue(self.context, np.asarray(value, dtype=float))

    def step(self, periods: int = 1) -> dict[str, np.ndarray]:
        """Runs ``periods`` more updates; returns the vector outputs by name."""
        self.periods += periods
        # The update at t = (k - 1) period runs inside this advance.
        self.simulator.AdvanceTo((self.periods - 0.5) * self.period)
        return self.outputs()

    def outputs(self) -> dict[str, np.ndarray]:
        """The vector outputs now, by port name (copies)."""
        values = {}
        for i in range(self.diagram.num_output_ports()):
            port = self.diagram.get_output_port(i)
            if port.get_data_type() == PortDataType.kVectorValued:
                values[port.get_name()] = np.array(port.Eval(self.context), dtype=float)
        return values


def _alone(system) -> Diagram:
    """A diagram of ``system`` with every port exported under its own name."""
    builder = DiagramBuilder()
    builder.AddSystem(system)
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        builder.ExportInput(port, port.get_name())
    for i in range(system.num_output_ports()):
        port = system.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    return builder.Build()
