"""The base of the arm controllers: common ports, packed state, the update template."""

from __future__ import annotations

import logging
import time
from typing import cast, final

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from oac_drake.core.compiled.finite_kernels import (
    NONFINITE_INPUT,
    NONFINITE_OUTPUT,
    inputs_finite,
    spans_finite,
)
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.asked_rows import warn_if_rows_missing
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.fault_checks import (
    merged_spans,
    numpy_inputs_finite,
    numpy_spans_finite,
    read_only_none,
)
from oac_drake.systems.speed_report import SpeedReport
from oac_drake.systems.tip_motion import check_same_tip

_FAULT = int(ControllerStatus.FAULT)


class ArmController(LeafSystem):
    """Base of the controllers that drop into the scenario diagram.

    .. pydrake_system::

        name: ArmController
        input_ports:
        - state
        - ee_reference
        - active_constraints (optional)
        - chain_kinematics (optional)
        output_ports:
        - status

    Input ports:
        state: the arm's [q; v] (2n), plant per-instance order.
        ee_reference: [X_d; dX_d; ddX_d] (3m).
        active_constraints: (abstract) ActiveConstraints, Jacobian columns in
            chain order; unconnected means no active constraint.
        chain_kinematics: (abstract) (chain points, joint axes) of the same
            state from an ObstacleConstraintSystem; unconnected, the
            controller computes its own (``chain`` is None in ``_step``).

    Output ports:
        status: [ControllerStatus code, count]; a subclass declares its own
            outputs before it.

    The base owns the periodic update and the initialization. Each update
    reads the inputs once; a non-finite state, reference or active row
    (``g``, ``error_rate``, ``jacobian``), or a non-finite output slice after
    the step, latches FAULT (logged once), after which every update calls
    ``_hold`` instead of ``_step`` until the context is re-initialized. A
    step's OK becomes OVERSPEED while a joint is over its velocity limit
    (:class:`~oac_drake.systems.speed_report.SpeedReport`).

    A subclass calls, in its constructor, :meth:`_declare_inputs`,
    :meth:`_declare_packed_state` (naming its output slices), its own output
    ports (with :meth:`_packed_output`), then :meth:`_declare_status_output`;
    sets ``_arm`` (its ArmKinematics) and ``_q_take`` (its joint values in
    ``state``); and implements the hooks ``_start(x, state, active)``,
    ``_step(x, t, state, reference, active, chain)`` and
    ``_hold(x, t, state, active)``, where ``x`` is the packed state vector,
    written in place. The first chain a step is given (from the rows or the
    input) must put the tip where ``_arm`` does, within 1 µm, or the step
    raises InvalidInputError (a constraint system built on another arm).
    """

    #: Set by the subclass: its arm, and where its joint values are in ``state``.
    _arm: ArmKinematics
    _q_take: slice | np.ndarray
    #: Whether the initialization event also takes a first step.
    step_at_initialization: bool = False
    #: Whether a step takes the chain kinematics that the active rows carry
    #: (``ActiveConstraints.chain``, when computed from the same state) in
    #: place of the ``chain_kinematics`` input.
    chain_from_rows: bool = False
    #: Whether ``_step`` runs the FAULT checks itself (a compiled step, in
    #: its one kernel call) and returns a code for them: None or
    #: ``finite_kernels.STEPPED``, ``NONFINITE_INPUT`` (nothing written) or
    #: ``NONFINITE_OUTPUT``. Until a step has checked its chain, the checks
    #: run here all the same.
    checks_in_step: bool = False
    #: Whether ``_step`` reports OVERSPEED itself (a compiled step, in its
    #: kernel); the base logs it either way.
    checks_speed_in_step: bool = False
    #: The rows of the arm's own that the settings ask the constraint system
    #: for (e.g. "joint-limit and self-collision rows"); "" for none.
    arm_rows_asked: str = ""

    def __init__(self):
        super().__init__()
        self._step_times_ns: list[int] = []
        self._step_sample_times: list[float] = []
        self._actuation_group: int | None = None  # see _declare_actuation_output
        self._status_group: int | None = None  # see _declare_status_output
        self._rows_seen = False  # whether the last step's active_constraints had a value
        self._chain_checked = False  # whether a step took a chain, checked against _arm
        self._arm_rows_checked = False  # whether an initialization looked for arm_rows_asked
        self._log = logging.getLogger(type(self).__module__)
        # The FAULT checks: one compiled call each, or the numpy reference.
        self._inputs_finite = inputs_finite if use_numba() else numpy_inputs_finite
        self._spans_finite = spans_finite if use_numba() else numpy_spans_finite

    # Declarations ----------------------------------------------------------
    def _declare_inputs(self, n: int, m: int) -> None:
        """The four common input ports, for n joints and a task of dimension m."""
        self._n, self._m = n, m
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._reference_port = self.DeclareVectorInputPort("ee_reference", 3 * m)
        self._no_constraints = ActiveConstraints.none(n)
        self._constraints_port = self.DeclareAbstractInputPort(
            "active_constraints", Value[object](self._no_constraints)
        )
        self._chain_port = self.DeclareAbstractInputPort("chain_kinematics", Value[object](None))

    def _declare_packed_state(
        self,
        sizes: dict[str, int],
        defaults: dict[str, float] | None = None,
        *,
        period: float | None = None,
        outputs: tuple[str, ...] = (),
    ) -> set:
        """One discrete state vector of named slices; ``self._slices[name]`` locates each.

        A 2-vector ``"status"`` slice is appended when ``sizes`` has none.
        Parts start at zero in a default context, or at ``defaults[name]``;
        a ``"start_time"`` slice (size 1) holds the context's time at
        initialization, for a controller whose start is not at t = 0.

        Args:
            sizes: slice name -> size, in layout order.
            defaults: slice name -> value in a default context.
            period: with a period, the base's update template runs at it
                from t = 0, and its initialization at initialization.
            outputs: slices the update checks for finiteness after each step.

        Returns:
            The state ticket, for the prerequisites of the output ports.
        """
        sizes = dict(sizes)
        sizes.setdefault("status", 2)
        offset, self._slices = 0, {}
        for name, size in sizes.items():
            self._slices[name] = slice(offset, offset + size)
            offset += size
        self._state_size = offset
        self._status_slice = self._slices["status"]
        self._status_code = self._status_slice.start  # [code, count] from here
        start = self._slices.get("start_time")
        self._start_time = None if start is None else start.start
        self._output_spans = np.array(
            [
                (part.start, part.stop)
                for part in merged_spans(self._slices[name] for name in outputs)
            ],
            dtype=np.int64,
        ).reshape(-1, 2)
        self._warm_up_checks()
        model = np.zeros(offset)
        for name, value in (defaults or {}).items():
            model[self._slices[name]] = value
        self._packed_model = model
        self._state_index = self.DeclareDiscreteState(model)  # type: ignore[arg-type]  # pydrake stub
        self._state_ticket = {self.discrete_state_ticket(self._state_index)}
        if period is not None:
            self._declare_events(period)
        return self._state_ticket

    def _declare_events(self, period: float) -> set:
        """Declares the periodic ``_update`` and the ``_initialize`` events.

        The update runs at ``period`` from t = 0. Returns the state ticket.

        Raises:
            InvalidInputError: ``period`` is not a number > 0 >= the plant's time step.
        """
        if not (np.isfinite(period) and period > 0):
            raise InvalidInputError(f"period must be a finite number > 0 [s]; got {period}")
        # A faster controller steps again on a plant state it has seen: its integrals wind up.
        step = self._arm.plant.time_step()
        if step > 0.0 and period < step * (1.0 - 1e-9):
            raise InvalidInputError(
                f"the control period {period:g} s is under the plant's time step {step:g} s; "
                "it must be >= the time step"
            )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        return {self.discrete_state_ticket(self._state_index)}

    def _declare_actuation_output(self, actuation_indices: np.ndarray):
        """The ``actuation`` output port: the "torque" slice in actuator order.

        ``actuation_indices`` (from ``ArmKinematics.actuation_indices``) scatter
        the chain-order torques into the order of the plant's actuation input.
        The torques are kept in a discrete state group of their own, written
        by each update, so that the port is a state output port: the plant
        reads it every step without a call into Python.
        """
        part = self._slices["torque"]
        order = np.asarray(actuation_indices, dtype=np.int64)
        # Where each actuator's torque is in the packed state: the torque
        # slice itself for the identity (the shipped arm), else a gather.
        identity = np.array_equal(order, np.arange(self._n))
        self._torque_gather: slice | np.ndarray = (
            part if identity else part.start + np.argsort(order)
        )
        model = np.zeros(self._n)
        model[order] = self._packed_model[part]
        group = self.DeclareDiscreteState(model)  # type: ignore[arg-type]  # pydrake stub
        self._actuation_group = int(group)
        self._actuation_port = self.DeclareStateOutputPort("actuation", group)
        return self._actuation_port

    def _declare_status_output(self, speed_bound: str | None = None):
        """The ``status`` output port ([code, count]), a state output port as ``actuation`` is.

        A logger reads it every step without a call into Python: each update
        copies the packed state's status slice into a group of its own.
        ``speed_bound``: what bounds the controller's joint speeds (its speed
        governor, its velocity rows), which the OVERSPEED warning says did
        not hold; None for a controller without one.
        """
        group = self.DeclareDiscreteState(self._packed_model[self._status_slice])  # type: ignore[arg-type]  # pydrake stub
        self._status_group = int(group)
        self._status_port = self.DeclareStateOutputPort("status", group)
        self._speed_report = SpeedReport(self._arm, self._log, speed_bound)
        return self._status_port

    def _packed_output(self, name: str, order: np.ndarray | None = None):
        """An output calc returning one slice of the state (scattered by ``order``)."""
        part = self._slices[name]
        if order is not None and np.array_equal(order, np.arange(len(order))):
            order = None  # the identity: nothing to scatter

        def calc(context, output):
            values = context.get_discrete_state(self._state_index).value()[part]
            if order is not None:
                scattered = np.empty_like(values)
                scattered[order] = values
                values = scattered
            output.SetFromVector(values)

        return calc

    def _warm_up_checks(self) -> None:
        """Calls the FAULT checks once per argument type a step can give them.

        numba loads a kernel from its cache (or compiles it) at its first call
        for a type: here, at construction, instead of inside a control step.
        Active rows come writable from the compiled evaluators and read-only
        (the shared empty set) from the numpy one.
        """
        if not use_numba() or not hasattr(self, "_m"):  # no inputs declared yet
            return
        n, m = self._n, self._m
        state, reference = np.zeros(2 * n), np.zeros(3 * m)
        for active in (ActiveConstraints.none(n), read_only_none(n)):
            self._inputs_finite(state, reference, active.g, active.error_rate, active.jacobian)
        self._spans_finite(np.zeros(self._state_size), self._output_spans)

    # The template ------------------------------------------------------------
    @final
    def _initialize(self, context, discrete_state) -> None:
        """Zeroed state, seeded by ``_start``; clears the step times.

        A controller with ``step_at_initialization`` also takes its first
        step here (untimed), so that the plant's first step is actuated.
        """
        x = np.zeros(self._state_size)
        if self._start_time is not None:
            x[self._start_time] = context.get_time()
        active = self._read_rows(context)
        if self.arm_rows_asked and not self._arm_rows_checked:
            self._arm_rows_checked = True
            warn_if_rows_missing(self._log, self.get_name(), self.arm_rows_asked, active)
        self._start(x, cast(np.ndarray, self._state_port.Eval(context)), active)
        if self.step_at_initialization:
            self._checked_step(context, x, context.get_time())
        discrete_state.set_value(self._state_index, x)
        self._write_actuation(discrete_state, x)
        self._step_times_ns.clear()
        self._step_sample_times.clear()
        self._speed_report.reset()

    @final
    def _update(self, context, discrete_state) -> None:
        """One control period: the FAULT checks around ``_step``, or ``_hold``."""
        start = time.perf_counter_ns()
        x = discrete_state.get_mutable_value(self._state_index)
        t = context.get_time()
        self._checked_step(context, x, t)
        self._write_actuation(discrete_state, x)
        self._step_times_ns.append(time.perf_counter_ns() - start)
        self._step_sample_times.append(t)

    def _write_actuation(self, discrete_state, x: np.ndarray) -> None:
        """Copies the torque slice of ``x`` (in actuator order) and its status into their groups.

        One ``set_value`` a group: a quarter cheaper than a mutable view and
        a numpy copy into it.
        """
        if self._actuation_group is not None:
            discrete_state.set_value(self._actuation_group, x[self._torque_gather])
        if self._status_group is not None:
            discrete_state.set_value(self._status_group, x[self._status_slice])

    def _checked_step(self, context, x: np.ndarray, t: float) -> None:
        """``_step``, or ``_hold`` once FAULT is latched, on the inputs of ``context``.

        Each input is read once; the optional ones are looked at only when
        they have a value (connected or fixed), and the chain only by a step.
        """
        state = cast(np.ndarray, self._state_port.Eval(context))
        reference = cast(np.ndarray, self._reference_port.Eval(context))
        active = self._read_rows(context)
        code = self._status_code
        checked_here = not (self.checks_in_step and self._chain_checked)
        if (
            checked_here
            and int(x[code]) != _FAULT
            and not self._finite_inputs(state, reference, active)
        ):
            self._latch_fault(x, "non-finite input")
        if int(x[code]) == _FAULT:
            x[code + 1] = active.count
            self._hold(x, t, state, active)
            return
        # Rows of this very state carry its kinematics: one port Eval fewer.
        chain: object = active.chain if self.chain_from_rows else None
        if chain is None or active.chain_key != state.tobytes():
            port = self._chain_port
            chain = port.Eval(context) if port.HasValue(context) else None
        if chain is not None and not self._chain_checked:
            check_same_tip(chain, self._arm.forward.chain_points(state[self._q_take])[0][-1])
            self._chain_checked = True
        result = self._step(x, t, state, reference, active, chain)
        if result == NONFINITE_INPUT:
            self._latch_fault(x, "non-finite input")
        elif result == NONFINITE_OUTPUT or (
            checked_here and not self._spans_finite(x, self._output_spans)
        ):
            self._latch_fault(x, "non-finite output (a non-finite setting or state)")
        else:
            self._speed_report.update(x, code, t, state, self.checks_speed_in_step)
            return
        x[code + 1] = active.count
        self._hold(x, t, state, active)

    def _finite_inputs(self, state, reference, active: ActiveConstraints) -> bool:
        """The FAULT check of a step's inputs: the state, the reference, the rows' values."""
        return self._inputs_finite(state, reference, active.g, active.error_rate, active.jacobian)

    def _read_rows(self, context) -> ActiveConstraints:
        """The ``active_constraints`` input, or no constraint when it has no value.

        HasValue computes the value (it is the upstream output's Eval), so
        once a step has found one the next steps Eval straight away; a failed
        Eval that HasValue confirms sends them back to asking first.
        """
        port = self._constraints_port
        if self._rows_seen:
            try:
                return cast(ActiveConstraints, port.Eval(context))
            except RuntimeError:
                if port.HasValue(context):
                    raise
                self._rows_seen = False
        elif port.HasValue(context):
            self._rows_seen = True
            return cast(ActiveConstraints, port.Eval(context))
        return self._no_constraints

    def _latch_fault(self, x: np.ndarray, what: str) -> None:
        """Sets FAULT in the status slice and logs it."""
        x[self._status_code] = _FAULT
        self._log.error("%s at %s: holding the arm (FAULT latched)", what, self.get_name())

    # Hooks -------------------------------------------------------------------
    def _start(self, x: np.ndarray, state: np.ndarray, active: ActiveConstraints) -> None:
        """Seeds the zeroed packed state ``x`` from the initial ``state`` and rows."""

    def _step(self, x, t: float, state, reference, active: ActiveConstraints, chain) -> int | None:
        """One regular control step: writes the outputs into ``x``.

        Returns None, or with ``checks_in_step`` the code of its FAULT checks.
        """
        raise NotImplementedError

    def _hold(self, x, t: float, state, active: ActiveConstraints) -> None:
        """One step of the safe hold after a FAULT: a finite output into ``x``."""
        raise NotImplementedError

    # Helpers -----------------------------------------------------------------
    def _mutable_packed_state(self, discrete_state) -> np.ndarray:
        """The packed state being updated, as a writable view.

        Drake hands a discrete update the current values to start from, so a
        step writes its changes in place: no copy in, no copy out.
        """
        return discrete_state.get_mutable_vector(self._state_index).get_mutable_value()

    # Ports and properties ----------------------------------------------------
    def get_state_input_port(self):
        return self._state_port

    def get_ee_reference_input_port(self):
        return self._reference_port

    def get_active_constraints_input_port(self):
        return self._constraints_port

    def get_chain_kinematics_input_port(self):
        return self._chain_port

    def get_status_output_port(self):
        return self._status_port

    @property
    def redundancy(self) -> int:
        """The redundancy r = n - m: the rows of Y left after the end-effector task."""
        return self._n - self._m

    def step_times_us(self) -> np.ndarray:
        """Wall-clock duration of every discrete update so far [us]."""
        return np.asarray(self._step_times_ns, dtype=float) / 1e3

    def step_sample_times(self) -> np.ndarray:
        """Context time of every discrete update so far [s], as :meth:`step_times_us`."""
        return np.asarray(self._step_sample_times, dtype=float)
