"""Fault injection between the plant and the controllers (robustness trials)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import InputPort, LeafSystem


class NoisyMeasurement(LeafSystem):
    """Adds Gaussian noise to a measured [q; v], redrawn every period.

    .. pydrake_system::

        name: NoisyMeasurement
        input_ports:
        - state
        output_ports:
        - measured_state

    The noise is discrete state drawn from a seeded generator held in each
    context's abstract state, so runs repeat and contexts draw independently;
    a controller updating at a draw's instant reads the previous draw (see
    docs/design.md).
    """

    def __init__(
        self,
        num_joints: int,
        position_std: float,
        velocity_std: float,
        period: float,
        seed: int = 0,
    ):
        super().__init__()
        n = num_joints
        self._std = np.concatenate([np.full(n, position_std), np.full(n, velocity_std)])
        self._seed = seed
        self._noise = self.DeclareDiscreteState(2 * n)
        self._pending = self.DeclareDiscreteState(2 * n)
        # Value[object] is deep-copied with the state, so contexts never share it.
        self._generator = self.DeclareAbstractState(Value[object](np.random.default_rng(seed)))
        self._input = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._restart)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._draw)
        self.DeclareInitializationDiscreteUpdateEvent(self._take)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._take)
        self.DeclareVectorOutputPort(
            "measured_state",
            2 * n,
            self._measure,
            prerequisites_of_calc={
                self.input_port_ticket(self._input.get_index()),
                self.discrete_state_ticket(self._noise),
            },
        )

    def get_state_input_port(self) -> InputPort:
        return self._input

    def _restart(self, context, state):
        state.get_mutable_abstract_state(self._generator).set_value(
            np.random.default_rng(self._seed)
        )
        self._draw(context, state)

    def _draw(self, context, state):
        generator = state.get_mutable_abstract_state(self._generator).get_value()
        pending = state.get_mutable_discrete_state(self._pending)
        pending.SetFromVector(self._std * generator.standard_normal(self._std.size))

    def _take(self, context, discrete_state):
        discrete_state.set_value(self._noise, context.get_discrete_state(self._pending).value())

    def _measure(self, context, output):
        noise = context.get_discrete_state(self._noise).value()
        output.SetFromVector(self._input.Eval(context) + noise)
