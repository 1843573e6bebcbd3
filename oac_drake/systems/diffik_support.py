"""LeafSystems around Drake's DifferentialInverseKinematicsSystem ("diffik").

* :class:`DiffIkInputs` turns the scenario's signals into what DiffIK reads:
  the full position vector of the collision checker's plant (arm joints and
  the obstacles' prismatic x/y/z joints) and the desired end-effector velocity
  as a ``BusValue``.
* :class:`DiffIkSampler` clocks the stateless DiffIK system: it evaluates it
  once per control period, times that evaluation, holds the result and
  reports a status.
* :class:`TimedPassThrough` forwards the joint torques unchanged and times
  their computation (the joint-tracking part of a diffik step).
"""

from __future__ import annotations

import ctypes
import logging
import os
import time
from contextlib import contextmanager

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import BasicVector, BusValue, LeafSystem

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.systems.controller_status import ControllerStatus

#: Start of the warning Drake logs when the DiffIK QP fails (it then outputs zeros).
QP_FAILED_MESSAGE = "QP failed to solve"


_LIBC = None


def _flush_c_stdio() -> None:
    global _LIBC
    if _LIBC is None:
        _LIBC = ctypes.CDLL(None)
    _LIBC.fflush(None)


@contextmanager
def silenced_c_stdout():
    """Sends what C code prints to file descriptor 1 to /dev/null meanwhile.

    Drake's OSQP prints "Polishing not needed - no active set detected at
    optimal point" on stdout whenever the DiffIK QP has no active
    constraint, whatever the verbosity setting, i.e. at most steps. C stdio
    is flushed before and after so nothing else is lost or misdirected. If
    the descriptors cannot be juggled, nothing is silenced.
    """
    try:
        _flush_c_stdio()
        saved = os.dup(1)
    except (OSError, AttributeError):
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)
    except OSError:
        os.close(saved)
        yield
        return
    try:
        yield
    finally:
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)


class DiffIkInputs(LeafSystem):
    """Builds DiffIK's ``position`` and ``desired_cartesian_velocities`` inputs.

    .. pydrake_system::

        name: DiffIkInputs
        input_ports:
        - state
        - ee_reference
        - obstacles
        output_ports:
        - position
        - desired_cartesian_velocities

    ``position`` is the full position vector of the checker's plant: the arm's
    measured joint angles at ``arm_position_indices`` and, at
    ``obstacle_position_indices[j]``, the centre of obstacle j (its x/y/z
    prismatic joints) when it is present, predicted ``lookahead`` seconds
    ahead at its current velocity, or ``parked[j]`` when it is absent.
    Non-finite joint angles are replaced by the nominal posture so the value
    stays finite (DiffIK throws on non-finite positions; the sampler holds
    the arm in that case).

    ``desired_cartesian_velocities`` holds one entry, keyed ``frame_key``:
    the spatial velocity with zero angular part and translational part
    ``dX_d + position_gain * (X_d - X)``, clamped to ``max_speed`` per axis,
    where X is the tip position at the measured joint angles.

    Args:
        plant: the checker's plant (finalized); a private context of it is used
            as scratch to compute X.
        tip_frame: the end-effector frame of that plant.
        frame_key: fully scoped name of ``tip_frame``.
        arm_position_indices: (n,) full-vector index of each of the arm's
            instance-ordered positions (the order of the state port).
        obstacle_position_indices: (k, 3) full-vector indices of each obstacle's
            x, y, z joints.
        parked: (k, 3) where absent obstacles are put.
        nominal_positions: (nq,) full positions used where the arm's are not finite.
        position_gain: K of the position correction [1/s].
        max_speed: clamp on each translational component of the desired velocity [m/s].
        lookahead: how far ahead obstacle centres are predicted [s].
    """

    def __init__(
        self,
        plant,
        tip_frame,
        frame_key: str,
        arm_position_indices,
        obstacle_position_indices,
        parked,
        nominal_positions,
        position_gain: float,
        max_speed: float,
        lookahead: float = 0.0,
    ):
        super().__init__()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._tip = tip_frame
        self._key = frame_key
        self._arm_idx = np.asarray(arm_position_indices, dtype=int)
        self._obs_idx = np.asarray(obstacle_position_indices, dtype=int).reshape(-1, 3)
        self._parked = np.asarray(parked, dtype=float).reshape(-1, 3)
        self._nominal = np.asarray(nominal_positions, dtype=float).copy()
        self._gain = float(position_gain)
        self._max_speed = float(max_speed)
        self._lookahead = float(lookahead)
        n = self._arm_idx.size
        self._n = n
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._reference_port = self.DeclareVectorInputPort("ee_reference", 9)
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        self._position_port = self.DeclareVectorOutputPort(
            "position",
            BasicVector(self._nominal.size),
            self._calc_position,
            prerequisites_of_calc={
                self._state_port.ticket(),
                self._obstacles_port.ticket(),
            },
        )
        bus = BusValue()
        bus.Set(self._key, AbstractValue.Make(SpatialVelocity(np.zeros(3), np.zeros(3))))
        self._velocity_port = self.DeclareAbstractOutputPort(
            "desired_cartesian_velocities",
            lambda: Value[BusValue](bus),
            self._calc_velocity,
            prerequisites_of_calc={
                self._state_port.ticket(),
                self._reference_port.ticket(),
            },
        )

    def get_state_input_port(self):
        return self._state_port

    def get_ee_reference_input_port(self):
        return self._reference_port

    def get_obstacles_input_port(self):
        return self._obstacles_port

    def get_position_output_port(self):
        return self._position_port

    def get_desired_cartesian_velocities_output_port(self):
        return self._velocity_port

    def full_positions(self, arm_q, obstacles: ObstacleSet) -> np.ndarray:
        """The checker-plant position vector for arm positions and obstacles."""
        q = self._nominal.copy()
        arm_q = np.asarray(arm_q, dtype=float)
        finite = np.isfinite(arm_q)
        q[self._arm_idx[finite]] = arm_q[finite]
        centers = self._parked.copy()
        if obstacles.count:
            ids = np.asarray(obstacles.ids, dtype=int)
            known = (ids >= 0) & (ids < centers.shape[0])
            predicted = np.asarray(obstacles.centers) + self._lookahead * np.asarray(
                obstacles.velocities
            )
            centers[ids[known]] = predicted[known]
        if centers.size:
            q[self._obs_idx.ravel()] = centers.ravel()
        return q

    def _calc_position(self, context, output):
        arm_q = self._state_port.Eval(context)[: self._n]
        obstacles = self._obstacles_port.Eval(context)
        output.SetFromVector(self.full_positions(arm_q, obstacles))

    def tip_position(self, arm_q) -> np.ndarray:
        """World position of the tip frame at the given arm positions."""
        q = self._nominal.copy()
        arm_q = np.asarray(arm_q, dtype=float)
        finite = np.isfinite(arm_q)
        q[self._arm_idx[finite]] = arm_q[finite]
        self._plant.SetPositions(self._scratch, q)
        return self._tip.CalcPoseInWorld(self._scratch).translation()

    def desired_velocity(self, arm_q, reference) -> np.ndarray:
        """dX_d + K (X_d - X), clamped; zero if the reference is not finite."""
        reference = np.asarray(reference, dtype=float)
        if not np.all(np.isfinite(reference)):
            return np.zeros(3)
        v = reference[3:6] + self._gain * (reference[:3] - self.tip_position(arm_q))
        return np.clip(v, -self._max_speed, self._max_speed)

    def _calc_velocity(self, context, output):
        arm_q = self._state_port.Eval(context)[: self._n]
        v = self.desired_velocity(arm_q, self._reference_port.Eval(context))
        bus = output.get_mutable_value()
        bus.Set(self._key, AbstractValue.Make(SpatialVelocity(np.zeros(3), v)))


class _QpFailureCounter(logging.Filter):
    """Counts (and swallows) DiffIK's "QP failed" warnings while attached."""

    def __init__(self):
        super().__init__()
        self.count = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if str(record.getMessage()).startswith(QP_FAILED_MESSAGE):
            self.count += 1
            return False
        return True


class DiffIkSampler(LeafSystem):
    """Evaluates the DiffIK output once per period and holds it.

    .. pydrake_system::

        name: DiffIkSampler
        input_ports:
        - diffik_velocity
        - state
        output_ports:
        - commanded_velocity
        - status

    At each period (offset 0) the update evaluates ``diffik_velocity`` (the
    DiffIK system's output, so this is where its QP is solved), timing the
    evaluation with ``time.perf_counter_ns``, and stores the result, which
    ``commanded_velocity`` emits until the next update.

    Drake's OSQP prints a polishing note on stdout at most solves; the
    evaluation runs inside :func:`silenced_c_stdout` (outside the timed span).

    Failures never raise: when DiffIK's QP fails, Drake outputs zero velocity
    and logs a warning; the warning is caught here (Drake's C++ log reaches
    Python's ``logging`` module as logger "drake"), not printed, and the step
    reports SOLVER_FAILED. If the measured state, the end-effector reference
    (optional input ``ee_reference``, as the other controllers take it) or the
    output is not finite, or the evaluation raises, the command is zero (the
    joint-tracking integrator then holds its position) and the status is FAULT.

    ``status`` is [code, count]: a ControllerStatus code and the number of
    failed or faulted steps so far.

    Args:
        num_joints: n.
        period: the control period [s].
        order: (n,) the held command is ``diffik_velocity[order]`` (DiffIK's
            active-dof order to the state port's order); identity if None.
    """

    def __init__(self, num_joints: int, period: float, order=None):
        super().__init__()
        n = num_joints
        self._n = n
        self._order = np.arange(n) if order is None else np.asarray(order, dtype=int)
        self._index = self.DeclareDiscreteState(n + 2)
        self._velocity_port = self.DeclareVectorInputPort("diffik_velocity", n)
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._reference_port = self.DeclareVectorInputPort("ee_reference", 9)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self._command_port = self.DeclareVectorOutputPort(
            "commanded_velocity",
            BasicVector(n),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._index).value()[:n]),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._status_port = self.DeclareVectorOutputPort(
            "status",
            BasicVector(2),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._index).value()[n:]),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._times: list[float] = []
        self._step_ns: list[int] = []
        self._logger = logging.getLogger("drake")

    def get_diffik_velocity_input_port(self):
        return self._velocity_port

    def get_state_input_port(self):
        return self._state_port

    def get_ee_reference_input_port(self):
        return self._reference_port

    def get_commanded_velocity_output_port(self):
        return self._command_port

    def get_status_output_port(self):
        return self._status_port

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
        counter = _QpFailureCounter()
        code = ControllerStatus.OK
        elapsed = 0
        reference_port = self._reference_port
        reference_ok = not reference_port.HasValue(context) or bool(
            np.isfinite(reference_port.Eval(context)).all()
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
        discrete_state.set_value(self._index, x)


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

    def _calc(self, context, output):
        start = time.perf_counter_ns()
        u = self._input.Eval(context)
        self._step_ns.append(time.perf_counter_ns() - start)
        self._times.append(context.get_time())
        output.SetFromVector(u)

    def sample_times(self) -> np.ndarray:
        return np.asarray(self._times, dtype=float)

    def step_ns(self) -> np.ndarray:
        return np.asarray(self._step_ns, dtype=float)


def combine_step_times_us(
    period: float, diffik_times, diffik_ns, tracking_times, tracking_ns
) -> np.ndarray:
    """Per control period: DiffIK evaluation plus the tracking time in that period [us].

    Each tracking evaluation is charged to the period it falls in; periods
    without a DiffIK evaluation are dropped.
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
