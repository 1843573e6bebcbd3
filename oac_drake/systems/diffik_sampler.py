"""LeafSystem that clocks Drake's stateless DiffIK: one evaluation per control period."""

from __future__ import annotations

import logging
import time
from typing import cast

import numpy as np
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.solver_output import DRAKE_LOGGER, QpFailureCounter, silenced_c_stdout
from oac_drake.systems.speed_report import SpeedReport


class DiffIkSampler(LeafSystem):
    """Evaluates the DiffIK output once per period and holds it.

    .. pydrake_system::

        name: DiffIkSampler
        input_ports:
        - diffik_velocity
        - state
        - ee_reference (optional)
        output_ports:
        - commanded_velocity
        - status

    At each period (offset 0) the update evaluates ``diffik_velocity`` (the
    DiffIK system's output, so this is where its QP is solved), times that
    evaluation, and holds the result on ``commanded_velocity``; ``status`` is
    [ControllerStatus code, number of failed or faulted steps so far]. A
    failed QP (Drake then outputs zero velocity and logs a warning, counted
    here, not printed) is SOLVER_FAILED. A non-finite state, reference or
    output, or an evaluation that raises, is FAULT with a zero command (the
    joint-tracking integrator then holds its position). With a ``speed``
    report, a step otherwise OK while a joint of ``state`` is over its
    velocity limit is OVERSPEED (DiffIK bounds its command, not the tracked
    arm). OSQP's stdout note is silenced outside the timed span.

    Args:
        num_joints: n.
        period: the control period [s].
        order: (n,) the held command is ``diffik_velocity[order]`` (DiffIK's
            active-dof order to the state port's order); identity if None.
        speed: the arm's speed report (``state`` is that arm's); none if None.
    """

    def __init__(
        self, num_joints: int, period: float, order=None, speed: SpeedReport | None = None
    ):
        super().__init__()
        n = num_joints
        self._n = n
        self._speed = speed
        self._order = np.arange(n) if order is None else np.asarray(order, dtype=int)
        # An int: the stubs' Context.get_discrete_state takes an int, not the index type.
        self._index = int(self.DeclareDiscreteState(n + 2))
        self._velocity_port = self.DeclareVectorInputPort("diffik_velocity", n)
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._reference_port = self.DeclareVectorInputPort("ee_reference", 9)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self._command_port = self.DeclareVectorOutputPort(
            "commanded_velocity",
            BasicVector(n),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._index).value()[:n]),  # type: ignore[arg-type]  # pydrake stub
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._status_port = self.DeclareVectorOutputPort(
            "status",
            BasicVector(2),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._index).value()[n:]),  # type: ignore[arg-type]  # pydrake stub
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._times: list[float] = []
        self._step_ns: list[int] = []
        self.DeclareInitializationPublishEvent(self._clear_record)  # a new run, a new record
        self._logger = logging.getLogger(DRAKE_LOGGER)
        self._qp_failures = QpFailureCounter()

    def get_diffik_velocity_input_port(self) -> InputPort:
        return self._velocity_port

    def get_state_input_port(self) -> InputPort:
        return self._state_port

    def get_ee_reference_input_port(self) -> InputPort:
        return self._reference_port

    def get_commanded_velocity_output_port(self) -> OutputPort:
        return self._command_port

    def get_status_output_port(self) -> OutputPort:
        return self._status_port

    def _clear_record(self, context) -> None:
        self._times.clear()
        self._step_ns.clear()

    def sample_times(self) -> np.ndarray:
        """Times [s] of the updates recorded so far."""
        return np.asarray(self._times, dtype=float)

    def step_ns(self) -> np.ndarray:
        """Duration [ns] of each DiffIK evaluation recorded so far."""
        return np.asarray(self._step_ns, dtype=float)

    def _update(self, context, discrete_state):
        n = self._n
        x = context.get_discrete_state(self._index).value().copy()
        failures = x[n + 1]
        state = np.asarray(self._state_port.Eval(context))
        counter = self._qp_failures
        counter.count = 0
        code = ControllerStatus.OK
        elapsed = 0
        reference_port = self._reference_port
        reference_ok = not reference_port.HasValue(context) or bool(
            np.isfinite(cast(np.ndarray, reference_port.Eval(context))).all()
        )
        if not (np.all(np.isfinite(state)) and reference_ok):
            v = np.zeros(n)
            code = ControllerStatus.FAULT
        else:
            self._logger.addFilter(counter)
            try:
                with silenced_c_stdout():
                    start = time.perf_counter_ns()
                    try:
                        v = np.array(self._velocity_port.Eval(context), dtype=float)
                    finally:
                        elapsed = time.perf_counter_ns() - start
                v = v[self._order]
            except RuntimeError:
                v = np.zeros(n)
                code = ControllerStatus.FAULT
            finally:
                self._logger.removeFilter(counter)
        if not np.all(np.isfinite(v)):
            v = np.zeros(n)
            code = ControllerStatus.FAULT
        elif counter.count and code == ControllerStatus.OK:
            code = ControllerStatus.SOLVER_FAILED
        if code != ControllerStatus.OK:
            failures += 1
        self._times.append(context.get_time())
        self._step_ns.append(elapsed)
        x[:n] = v
        x[n] = float(code)
        x[n + 1] = failures
        if self._speed is not None:
            self._speed.update(x, n, context.get_time(), state, False)
        discrete_state.set_value(self._index, x)
