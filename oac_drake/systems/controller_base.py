"""What the arm controllers share: their input ports and packed discrete state."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from oac_drake.core.evaluation import ActiveConstraints


class ArmController(LeafSystem):
    """Base of the controllers that drop into the scenario diagram.

    Declares the common input ports (in this order):

    - ``state``: the arm's [q; v] (2n), plant per-instance order;
    - ``ee_reference``: [X_d; dX_d; ddX_d] (3m);
    - ``active_constraints``: (abstract) ActiveConstraints, optional;
    - ``chain_kinematics``: (abstract) (chain points, joint axes) of the same
      state from an ObstacleConstraintSystem, optional;

    and packs a controller's discrete state into one vector of named slices.
    Subclasses call :meth:`_declare_inputs`, :meth:`_declare_packed_state` and
    :meth:`_declare_events` in their constructor, define ``_update`` and
    ``_initialize`` (discrete-update callbacks), and append their update durations to
    ``self._step_times_ns``.
    """

    def __init__(self):
        super().__init__()
        self._step_times_ns: list[int] = []

    def _declare_inputs(self, n: int, m: int) -> None:
        self._n, self._m = n, m
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._reference_port = self.DeclareVectorInputPort("ee_reference", 3 * m)
        self._no_constraints = ActiveConstraints.none(n)
        self._constraints_port = self.DeclareAbstractInputPort(
            "active_constraints", Value[object](self._no_constraints)
        )
        self._chain_port = self.DeclareAbstractInputPort("chain_kinematics", Value[object](None))

    def _declare_packed_state(
        self, sizes: dict[str, int], defaults: dict[str, float] | None = None
    ) -> None:
        """One discrete state vector; ``self._slices[name]`` locates each part.

        Parts start at zero in a default context, or at ``defaults[name]``.
        """
        offset, self._slices = 0, {}
        for name, size in sizes.items():
            self._slices[name] = slice(offset, offset + size)
            offset += size
        self._state_size = offset
        model = np.zeros(offset)
        for name, value in (defaults or {}).items():
            model[self._slices[name]] = value
        self._state_index = self.DeclareDiscreteState(model)

    def _mutable_packed_state(self, discrete_state) -> np.ndarray:
        """The packed state being updated, as a writable view.

        Drake hands a discrete update the current values to start from, so a
        step writes its changes in place: no copy in, no copy out.
        """
        return discrete_state.get_mutable_vector(self._state_index).get_mutable_value()

    def _declare_events(self, period: float) -> set:
        """Periodic ``_update`` at ``period`` from t = 0 and ``_initialize`` at
        initialization; returns the state ticket for the outputs' prerequisites."""
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        return {self.discrete_state_ticket(self._state_index)}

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

    def _active_constraints(self, context) -> ActiveConstraints:
        """The constraint input, or no constraint when it is not connected."""
        port = self._constraints_port
        return port.Eval(context) if port.HasValue(context) else self._no_constraints

    def _chain(self, context):
        """The shared kinematics, or None when that input is not connected."""
        port = self._chain_port
        return port.Eval(context) if port.HasValue(context) else None

    def get_state_input_port(self):
        return self._state_port

    def get_ee_reference_input_port(self):
        return self._reference_port

    def get_active_constraints_input_port(self):
        return self._constraints_port

    def get_chain_kinematics_input_port(self):
        return self._chain_port

    @property
    def redundancy(self) -> int:
        """r = n - m, the rows of Y left after the end-effector task."""
        return self._n - self._m

    def step_times_us(self) -> np.ndarray:
        """Wall-clock duration of every discrete update so far [us]."""
        return np.asarray(self._step_times_ns, dtype=float) / 1e3
