"""Fault injection between the plant and the controllers (robustness trials)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import InputPort, LeafSystem

from oac_drake.errors import InvalidInputError


class NormalStream:
    """The draws of one seeded generator, each addressed by its index.

    Draw k is the k-th ``standard_normal(width)`` of ``default_rng(seed)``:
    a pure function of (seed, k), so any number of contexts can share the
    stream, each keeping only its own index. Draws are made a block at a
    time; the generator's state at each block's start is kept (a few hundred
    bytes a block), so an index already passed is regenerated from its
    block rather than from the stream's start.
    """

    BLOCK = 1024

    def __init__(self, seed: int, width: int):
        self._width = width
        generator = np.random.default_rng(seed)
        self._generator = generator
        self._starts = [generator.bit_generator.state]
        self._block: tuple[int, np.ndarray] = (-1, np.empty((0, width)))

    def draw(self, k: int) -> np.ndarray:
        """Draw ``k`` (read-only; a view into the stream's block).

        Raises:
            InvalidInputError: ``k`` < 0 (a context's draw index set by hand).
        """
        if k < 0:
            raise InvalidInputError(f"a noise draw index must be >= 0; got {k}")
        b, i = divmod(k, self.BLOCK)
        index, values = self._block
        if index != b:
            values = self._make(b)
            self._block = (b, values)
        return values[i]

    def _make(self, b: int) -> np.ndarray:
        generator = self._generator
        while len(self._starts) <= b:  # the states of the blocks before b
            generator.bit_generator.state = self._starts[-1]
            generator.standard_normal(self.BLOCK * self._width)
            self._starts.append(generator.bit_generator.state)
        generator.bit_generator.state = self._starts[b]
        values = generator.standard_normal((self.BLOCK, self._width))
        values.flags.writeable = False
        return values


class NoisyMeasurement(LeafSystem):
    """Adds Gaussian noise to a measured [q; v], redrawn every period.

    .. pydrake_system::

        name: NoisyMeasurement
        input_ports:
        - state
        output_ports:
        - measured_state

    The noise is discrete state, and so is the index of its draw in a seeded
    stream (:class:`NormalStream`): runs repeat, contexts draw independently,
    and a context copied mid-run goes on with the same draws. A controller
    updating at a draw's instant reads the previous draw (see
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
        self._stream = NormalStream(seed, 2 * n)
        self._noise = self.DeclareDiscreteState(2 * n)
        self._index = self.DeclareDiscreteState(1)  # the next draw's
        self._input = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareInitializationDiscreteUpdateEvent(self._restart)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._draw)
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

    def _restart(self, context, discrete_state):
        self._write(discrete_state, 0)

    def _draw(self, context, discrete_state):
        self._write(discrete_state, int(context.get_discrete_state(self._index).value()[0]))

    def _write(self, discrete_state, k: int) -> None:
        # Every discrete update of this instant reads the noise before this
        # one: the controllers see the previous draw, all alike.
        discrete_state.set_value(self._noise, self._std * self._stream.draw(k))
        discrete_state.set_value(self._index, [k + 1.0])

    def _measure(self, context, output):
        noise = context.get_discrete_state(self._noise).value()
        output.SetFromVector(self._input.Eval(context) + noise)
