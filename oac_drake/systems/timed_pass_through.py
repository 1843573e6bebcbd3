"""LeafSystem forwarding a vector and timing its input; the per-period sum of step times."""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class TimedPassThrough(LeafSystem):
    """Forwards a vector unchanged and times the evaluation of its input.

    .. pydrake_system::

        name: TimedPassThrough
        input_ports:
        - u
        output_ports:
        - y

    Used between the joint-tracking torques and the plant: the time recorded
    is what the tracking systems upstream (integrator output, inverse
    dynamics, saturation) took to compute the torques.

    Args:
        size: length of the vector forwarded.
    """

    def __init__(self, size: int):
        super().__init__()
        self._input = self.DeclareVectorInputPort("u", size)
        self._output = self.DeclareVectorOutputPort(
            "y",
            BasicVector(size),
            self._calc,
            prerequisites_of_calc={self._input.ticket()},
        )
        self._times: list[float] = []
        self._step_ns: list[int] = []
        # A new run starts a new record (the controller's own step times do).
        self.DeclareInitializationPublishEvent(self._clear)

    def _clear(self, context) -> None:
        self._times.clear()
        self._step_ns.clear()

    def _calc(self, context, output):
        start = time.perf_counter_ns()
        u = self._input.Eval(context)
        self._step_ns.append(time.perf_counter_ns() - start)
        self._times.append(context.get_time())
        output.SetFromVector(u)

    def sample_times(self) -> np.ndarray:
        """Times [s] of the evaluations recorded so far."""
        return np.asarray(self._times, dtype=float)

    def step_ns(self) -> np.ndarray:
        """Duration [ns] of each input evaluation recorded so far."""
        return np.asarray(self._step_ns, dtype=float)


def combine_step_times_us(
    period: float, diffik_times, diffik_ns, tracking_times, tracking_ns
) -> np.ndarray:
    """Per control period: the DiffIK evaluation plus the tracking time in that period.

    Each tracking evaluation is charged to the period it falls in; periods
    without a DiffIK evaluation are dropped.

    Args:
        period: the control period [s].
        diffik_times: times [s] of the DiffIK evaluations (multiples of ``period``).
        diffik_ns: their durations [ns].
        tracking_times: times [s] of the tracking evaluations (a
            :class:`TimedPassThrough`'s ``sample_times()``).
        tracking_ns: their durations [ns].

    Returns:
        One step time per DiffIK evaluation [us].
    """
    diffik_times = np.asarray(diffik_times, dtype=float)
    if diffik_times.size == 0:
        return np.zeros(0)
    slots = np.rint(diffik_times / period).astype(int)
    total = np.asarray(diffik_ns, dtype=float).copy()
    tracking_times = np.asarray(tracking_times, dtype=float)
    if tracking_times.size:
        tracking_slots = np.floor(tracking_times / period + 1e-9).astype(int)
        position = {slot: i for i, slot in enumerate(slots)}
        for slot, ns in zip(tracking_slots, np.asarray(tracking_ns, dtype=float)):
            i = position.get(int(slot))
            if i is not None:
                total[i] += ns
    return total / 1000.0
