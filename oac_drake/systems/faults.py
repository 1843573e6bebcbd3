"""Fault injection between the plant and the controllers (robustness trials)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class NoisyMeasurement(LeafSystem):
    """Adds Gaussian noise to a measured [q; v], redrawn every period.

    .. pydrake_system::

        name: NoisyMeasurement
        input_ports:
        - state
        output_ports:
        - measured_state

    The noise is discrete state, drawn from a seeded generator at each
    period, so a run is repeatable and the output is constant between draws.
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
        self._rng = np.random.default_rng(seed)
        self._seed = seed
        self._noise = self.DeclareDiscreteState(2 * n)
        self._input = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._draw)
        self.DeclareInitializationDiscreteUpdateEvent(self._restart)
        self.DeclareVectorOutputPort(
            "measured_state",
            2 * n,
            self._measure,
            prerequisites_of_calc={
                self.input_port_ticket(self._input.get_index()),
                self.discrete_state_ticket(self._noise),
            },
        )

    def get_state_input_port(self):
        return self._input

    def _restart(self, context, discrete_state):
        self._rng = np.random.default_rng(self._seed)
        discrete_state.set_value(self._noise, self._std * self._rng.standard_normal(self._std.size))

    def _draw(self, context, discrete_state):
        discrete_state.set_value(self._noise, self._std * self._rng.standard_normal(self._std.size))

    def _measure(self, context, output):
        noise = context.get_discrete_state(self._noise).value()
        output.SetFromVector(self._input.Eval(context) + noise)
