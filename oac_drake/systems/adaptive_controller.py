"""The model-free adaptive configuration controller as a Drake LeafSystem."""

from __future__ import annotations

import logging

import numpy as np
from pydrake.systems.framework import BasicVector

from oac_drake.core import activation_zone as zones
from oac_drake.core.adaptive_law import GainTable, adaptive_forces_of_signals
from oac_drake.core.anti_windup import without_windup
from oac_drake.core.compiled.adaptive_kernels import ABORTS, LATCHED
from oac_drake.core.discrete_damping import bound_dampers
from oac_drake.core.jacobians import cross
from oac_drake.core.speed_governor import governor_share, governor_torque
from oac_drake.core.swap_transfer import transferred_torque
from oac_drake.core.validation import config_or_default, task_dimension
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.adaptive_compiled_step import CompiledAdaptiveStep
from oac_drake.systems.adaptive_config import (
    DEFAULT_PERIOD,
    AdaptiveControllerConfig,
    check_arm_settings,
    checked_posture_joints,
    default_posture_gains,
    default_posture_joints,
    governor_arrays,
    zone_lead,
)
from oac_drake.systems.adaptive_hold import HoldLaw
from oac_drake.systems.adaptive_orientation import orientation_rows
from oac_drake.systems.adaptive_start import (
    check_start_torque,
    gravity_holding_torque,
    start_bias_integrals,
)
from oac_drake.systems.chain_mass_matrix import ChainMassMatrix
from oac_drake.systems.constraint_slots import SlotAssignment, rows_by_count
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.default_gains import (
    arm_samples,
    constraint_gains,
    posture_gains,
    task_gain_table,
)

_log = logging.getLogger(__name__)

_OK, _OVERLOADED = int(ControllerStatus.OK), int(ControllerStatus.OVERLOADED)
_ABORTED = int(ControllerStatus.ABORTED)
_NO_MASS = np.zeros((0, 0))  # the step reads no model

__all__ = [
    "DEFAULT_PERIOD",
    "AdaptiveController",
    "AdaptiveControllerConfig",
    "default_posture_gains",
    "default_posture_joints",
]


class AdaptiveController(ArmController):
    """Configuration control with obstacle constraints, model-free and adaptive.

    Y = [X; Z] stacks the m end-effector coordinates and r = n - m redundant
    rows. A redundant row holds a posture task (one joint angle) or, when a
    link/obstacle pair is active, that pair's constraint g >= 0; active
    constraints displace posture tasks from the lowest priority up. Each row's
    force follows equation 9 with gains adapted by equation 10 (diagonal form,
    see :mod:`oac_drake.core.adaptive_law`); constraint rows have no
    feedforward (13); the torque is T = J_y^T F (no inverse of J_y, no
    dynamics model; the model's mass matrix only bounds the posture damping
    and scales the speed governor, :mod:`~oac_drake.core.speed_governor`).

    Integrals are discrete state, advanced once per control period. A posture
    row that is displaced keeps its integrals frozen and resumes them when it
    returns; a constraint row starts from zero integrals when its pair becomes
    active and keeps them while the same pair (link, obstacle id) stays active.

    More than r pairs active under the "abort" policy latch ABORTED (logged):
    a joint-space PID holds the arm about that configuration, through the
    model's mass matrix and from its gravity (:mod:`~oac_drake.core.joint_hold`).
    A non-finite input, row or output latches FAULT with the same hold.

    .. pydrake_system::

        name: AdaptiveController
        input_ports:
        - state
        - ee_reference
        - active_constraints (optional)
        - chain_kinematics (optional)
        output_ports:
        - actuation
        - configuration_error
        - adaptive_gains
        - status

    Input ports:
        state: the arm's [q; v] (2n) in the plant's per-instance order.
        ee_reference: [X_d; dX_d; ddX_d] (3m), see MinimumJerkTrajectorySource.
        active_constraints: (abstract) ActiveConstraints from an
            ObstacleConstraintSystem; leave unconnected for no obstacles.
        chain_kinematics: (abstract, optional) (chain points, joint axes) of
            the same state, from ObstacleConstraintSystem's output of that
            name: connected, it spares the controller its own kinematics pass.
            Rows that carry the kinematics of the same state (see
            ``ActiveConstraints.chain``) spare it the read of this input.

    Output ports:
        actuation: joint torques (n), in the order of the plant's actuation
            input port for the arm's model instance.
        configuration_error: E for the n rows of Y [task; redundant rows].
        adaptive_gains: (3n) d, K_p, K_v of the n rows of Y, row by row.
        status: [code, active count c], code a ControllerStatus.
    """

    chain_from_rows = True

    def __init__(
        self,
        arm: ArmKinematics,
        config: AdaptiveControllerConfig | None = None,
        nominal: ArmKinematics | None = None,
    ):
        """Checks the settings against the arm and declares the ports and state.

        Args:
            arm: the arm the controller drives (its plant's indices and limits).
            config: settings; the defaults if None.
            nominal: the arm model the default gains are derived from; ``arm``
                if None. A builder passes the arm without the scenario's
                payload, which the controller is not told about.
        """
        super().__init__()
        config = config_or_default(config, AdaptiveControllerConfig)
        n, m = arm.num_joints, task_dimension(config.task_dimension)
        self._dt = DEFAULT_PERIOD if config.period is None else float(config.period)
        # Defaults come from the nominal arm: the controller knows no payload.
        model = self._model = nominal or arm
        samples = arm_samples(model, self._dt)
        posture = checked_posture_joints(config, n, model, samples)
        check_arm_settings(config, arm, posture)
        r = n - m
        self._arm, self._config = arm, config
        asked = ["joint-limit rows"] if config.joint_limit_constraints else []
        asked += ["self-collision rows"] if config.self_collision is not None else []
        self.arm_rows_asked = " and ".join(asked)
        self._n, self._m, self._r = n, m, r
        self._posture = np.array(posture)
        self._zone = float(config.activation_zone)
        self._lead, self._ramp = zone_lead(config), float(config.start_ramp)
        self._transfer_time = float(config.swap_transfer_time)
        self._governor = config.speed_governor
        self._governor_limits, self._governor_settings = governor_arrays(config, arm)
        # Virtual rows: m task rows, r posture rows, r constraint slots.
        self._rows = m + 2 * r
        self._start_torque = check_start_torque(config.start_torque, n)
        posture_rows = config.posture or posture_gains(model, posture, m, self._dt, samples)
        constraint = config.constraint or constraint_gains(model, self._dt, samples)
        task_table = task_gain_table(config.task, model, m, self._dt, samples)
        self._table = np.vstack([task_table, posture_rows.as_rows(r), constraint.as_rows(r)])
        self._gains = GainTable.of(self._table)
        self._slot_assignment = SlotAssignment(m + r)
        # The plant clips at the effort limits whatever ``saturate`` says, so
        # the anti-windup watches them either way.
        self._limits = arm.effort_limits()
        self._effort = self._limits if config.saturate else np.full(n, np.inf)
        # The model's mass matrix: the posture dampers' bound and the hold's.
        self._mass_at = ChainMassMatrix(model)
        self._damping_bound = float(config.posture_damping_step)  # 0: no bound
        self._bounds = (config.damping_step_rows == "all", self._dt, self._damping_bound)
        self._hold_law = HoldLaw(config, model, self._dt, self._effort, self._mass_at)
        self._context = arm.plant.CreateDefaultContext()
        self._q_index = arm.position_indices
        self._v_index = n + arm.velocity_indices
        self._q_take, self._v_take = arm.state_selectors()  # per step
        q_posture, v_posture = self._q_index[self._posture], self._v_index[self._posture]
        self._posture_state = np.concatenate([q_posture, v_posture])  # one gather per step
        self._actuation_index = arm.actuation_indices()
        # Constant Jacobian rows of the posture tasks (chain order).
        self._posture_jacobian = np.zeros((r, n))
        self._posture_jacobian[np.arange(r), self._posture] = 1.0
        self._prismatic = arm.prismatic if arm.prismatic.any() else None
        self._jacobian_template = np.zeros((self._rows, n))
        self._jacobian_template[m : m + r] = self._posture_jacobian
        self._signals_template = np.zeros((self._rows, 6))
        self._signals_template[:, 0] = 1.0
        # Rows in use, and the Y-order report rows, for each constraint count c.
        (
            self._used_by_count, self._dt_used_by_count, self._y_rows_by_count,
            self._posture_kept_by_count, self._posture_displaced_by_count,
        ) = rows_by_count(m, r, self._dt)  # fmt: skip
        # Discrete state layout (one vector; slices precomputed). The outputs
        # come first, side by side: one finiteness check per step covers them.
        sizes = {
            "torque": n,
            "error": n,
            "gains": 3 * n,
            "integrals": self._rows * 6,
            "slot_keys": r,
            "posture_ref": r,
            "posture_displaced": r,
            "status": 2,
            "hold_q": n,
            "hold_bias": n,
            "holding": 1,
            "start_time": 1,  # the start ramp counts from it
            "transfer": n,  # the swap's torque offset (core.swap_transfer)
            "transfer_end": 1,
        }
        self._declare_inputs(n, m)
        state_ticket = self._declare_packed_state(
            sizes, period=self._dt, outputs=("torque", "error", "gains")
        )
        self._diagnostics = slice(self._slices["error"].start, self._slices["gains"].stop)
        self._slot_keys = self._slices["slot_keys"]  # no dict look-up per step
        self._declare_actuation_output(self._actuation_index)
        self._error_port = self.DeclareVectorOutputPort(
            "configuration_error",
            BasicVector(n),
            self._packed_output("error"),
            prerequisites_of_calc=state_ticket,
        )
        self._gains_port = self.DeclareVectorOutputPort(
            "adaptive_gains",
            BasicVector(3 * n),
            self._packed_output("gains"),
            prerequisites_of_calc=state_ticket,
        )
        self._declare_status_output("the speed governor" if self._governor else None)
        # The compiled step (OAC_DRAKE_KERNELS, see core.compiled), or None;
        # it runs the base's FAULT checks itself.
        self._kernel = CompiledAdaptiveStep.of(self, self._jacobian_template)
        self.checks_in_step = self.checks_speed_in_step = self._kernel is not None

    # Ports ---------------------------------------------------------------
    def get_actuation_output_port(self):
        return self._actuation_port

    def get_configuration_error_output_port(self):
        return self._error_port

    def get_adaptive_gains_output_port(self):
        return self._gains_port

    @property
    def activation_zone(self) -> float:
        """The widest zone [m] outside the SOIs: the constraint system's ``influence_distance``."""
        return max(self._zone, self._lead[1])

    # Hooks of the update template ----------------------------------------
    def _start(self, x, state, active):
        s, q = self._slices, state[self._q_index]
        reference = self._config.posture_reference
        x[s["posture_ref"]] = q[self._posture] if reference is None else reference
        x[s["hold_q"]] = q
        torque = self._start_torque
        if isinstance(torque, str):  # "zero" is the zeroed state as it is
            if torque == "zero" or not np.isfinite(q).all():
                return
            torque = gravity_holding_torque(self._model, q)
        integrals = x[s["integrals"]].reshape(self._rows, 6)
        integrals[: self._m + self._r, 0] = start_bias_integrals(
            self._arm, q, torque, self._posture_jacobian, self._table, self._m, active, self._zone,
            self._lead,
        )  # fmt: skip
        x[s["hold_bias"]] = torque
        x[s["torque"]] = np.clip(torque, -self._effort, self._effort)  # until the first step

    def _hold(self, x, t, state, active):
        """The damped hold after a FAULT, about the configuration at the fault."""
        s = self._slices
        q, v = state[self._q_take], state[self._v_take]
        if not x[s["holding"]][0]:
            self._capture_hold(x, q)
            diagnostics = x[self._diagnostics]
            diagnostics[~np.isfinite(diagnostics)] = 0.0
        x[s["torque"]] = self._hold_torque(x, q, v)

    def _step(self, x, t, state, reference, active, chain):
        if self._kernel is not None:  # the same step, compiled: decisions, slots and checks
            if chain is None:  # shared from the constraint system when it is connected
                chain = self._arm.forward.chain_points(state[self._q_take])
            code = self._kernel.step(x, t, state, reference, active, chain)
            if code == LATCHED or code == ABORTS:
                self._hold_task(x, state, active, code == ABORTS)
                return None
            return code
        m, r, s = self._m, self._r, self._slices
        q, v = state[self._q_take], state[self._v_take]  # chain order
        # int(): numpy == IntEnum costs microseconds
        latched = int(x[self._status_code]) == _ABORTED
        aborts = not latched and self._aborts(active)
        if latched or aborts:  # the base has checked the inputs (no compiled step)
            self._hold_task(x, state, active, aborts)
            return None
        if chain is None:  # shared from the constraint system when it is connected
            chain = self._arm.forward.chain_points(q)
        c = min(len(active.error), r)  # constraints displace posture tasks from the end
        # A pair inside its SOI without a row (zone-only pairs break no promise).
        overloaded = (active.violated if self._zone > 0.0 else active.count) > c
        t_on = t - x[self._start_time]
        ramp = zones.start_ramp(t_on, self._ramp) if t_on < self._ramp else 1.0
        integrals = x[s["integrals"]].reshape(self._rows, 6)
        swap = False
        if c or np.count_nonzero(x[self._slot_keys]):
            slot_rows = self._slot_assignment.rows(x[self._slot_keys], integrals, active, c)
            swap = self._slot_assignment.swapped and not active.violated  # none inside an SOI
        points, axes = chain
        tip = points[-1]
        J_e = cross(axes, tip - points[:-1]).T
        if self._prismatic is not None:
            J_e[:, self._prismatic] = axes[self._prismatic].T
        jacobian = self._jacobian_template.copy()
        # The rows' signals (1, E, dE, Y_d, dY_d, ddY_d) side by side, filled
        # in place through views: constraint rows keep the template's zeros.
        signals = self._signals_template.copy()
        error, rate, feedforward = signals[:, 1], signals[:, 2], signals[:, 3:]
        jacobian[:3] = J_e
        error[:3] = reference[:3] - tip
        rate[:3] = reference[m : m + 3] - J_e @ v
        feedforward[:m] = reference.reshape(3, m).T  # [Y_d, dY_d, ddY_d] per task row
        if m == 6:
            rows = (jacobian, error, rate, feedforward)
            orientation_rows(self._arm, self._context, self._v_index, reference, state, axes, rows)

        p = slice(m, m + r)  # the redundant rows: posture tasks the constraints leave
        posture_ref = x[s["posture_ref"]]
        displaced = x[s["posture_displaced"]]
        if self._config.resume_posture_in_place and self._zone == 0.0:
            # A posture task that gets its row back takes the joint angle the
            # constraint left it at: pulling back to the old angle would drive
            # the link straight back into the SOI it just left.
            # Displaced rows are a suffix, so some come back iff the last row
            # kept now was displaced before.
            if c < r and displaced[r - c - 1] > 0.0:
                returning = (displaced > 0.0) & self._posture_kept_by_count[c]
                posture_ref[returning] = q[self._posture[returning]]
        displaced[:] = self._posture_displaced_by_count[c]
        posture_state = state[self._posture_state]
        error[p] = posture_ref - posture_state[:r]
        rate[p] = -posture_state[r:]
        feedforward[p, 0] = posture_ref
        used = self._used_by_count[c]
        dt_used = self._dt_used_by_count[c]

        weight = used
        if c:
            jacobian[slot_rows] = active.jacobian[:c]
            if self._zone > 0.0:
                joints = q[self._posture] if self._config.resume_posture_in_place else None
                sizes = (m, r, self._zone, self._dt)
                weight, dt_used = zones.blend_rows(
                    active, c, slot_rows, chain[0], sizes, error, rate, used, posture_ref, joints,
                    self._lead, ramp,
                )  # fmt: skip
            else:
                error[slot_rows] = active.error[:c]
                rate[slot_rows] = active.error_rate[:c]
                weight = used.copy()
                weight[slot_rows] = True
                dt_used = (self._dt * weight)[:, None]

        forces, gains, integrands = adaptive_forces_of_signals(signals, integrals, self._gains)
        mass = self._mass_at(q) if self._damping_bound > 0.0 or self._governor else _NO_MASS
        if self._damping_bound > 0.0:  # the dampers within the discrete bound
            damped = (jacobian, self._posture, p)
            bound_dampers(forces, gains[:, 2], rate, weight, mass, *damped, *self._bounds)
        forces *= weight
        # T = J_y^T F and the bias torque J_y^T d (the hold's, until it latches) in one product.
        both = (forces, gains[:, 0] * weight) @ jacobian
        torque = both[0]
        clipped = np.abs(torque) >= self._limits
        if clipped.any():
            dt_used = without_windup(dt_used, jacobian, integrands[:, 0], torque, clipped)
        integrals += dt_used * integrands
        share = governor_share(active.g[:c], self._zone, active.kinds) if self._governor else 0.0
        if share > 0.0:  # after the law: its integrals do not see it
            arrays = (self._governor_limits, mass, self._dt, self._governor_settings)
            torque = torque + share * governor_torque(q, v, *arrays)
        transfer = (x[s["transfer"]], x[s["transfer_end"]], t, swap, self._transfer_time)
        torque = transferred_torque(torque, x[s["torque"]], self._effort, *transfer)
        x[s["torque"]] = np.minimum(np.maximum(torque, -self._effort), self._effort)
        x[s["status"]] = (_OVERLOADED if overloaded else _OK, active.count)
        x[s["hold_bias"]] = both[1]
        x[s["hold_q"]] = q
        # Report rows in Y order: task rows, then the redundant rows as occupied.
        if c:
            y_rows = self._y_rows_by_count[c].copy()
            y_rows[m + r - c :] = slot_rows
            x[s["error"]] = error[y_rows]
            x[s["gains"]] = gains[y_rows, :3].ravel()
        else:  # Y is the first m + r rows as they are
            x[s["error"]] = error[: m + r]
            x[s["gains"]] = gains[: m + r, :3].ravel()
        return None

    def _hold_task(self, x, state, active, aborts: bool) -> None:
        """The hold of an aborted task: latches ABORTED (logged) when ``aborts``, then holds."""
        q, v = state[self._q_take], state[self._v_take]
        if aborts:
            _log.warning("%s: task aborted, holding the arm", self._abort_reason(active))
            x[self._status_code] = _ABORTED
            self._capture_hold(x, q)
        x[self._status_code + 1] = active.count
        x[self._slices["torque"]] = self._hold_torque(x, q, v)

    def _aborts(self, active) -> bool:
        """Whether these active constraints abort the task (see overload_policy).

        Only pairs inside their SOI count (the patent's active constraints):
        pairs that are only within the activation zone never abort the task.
        """
        over = (active.violated if self._zone > 0.0 else active.count) > self._r
        policy = self._config.overload_policy
        if policy is None:
            return active.aborted or (over and not active.overloaded)
        return over and policy == "abort"

    def _abort_reason(self, active) -> str:
        """Why ``active`` aborts the task, in the terms :meth:`_aborts` decides by."""
        if self._zone > 0.0:
            inside = f"{active.violated} constraints inside their SOI or margin"
            zone = f" ({active.count} within the activation zone)"
        else:
            inside, zone = f"{active.count} constraints active", ""
        if (active.violated if self._zone > 0.0 else active.count) > self._r:
            return f"{inside}{zone} with only r = {self._r} rows"
        return (
            f"{inside}{zone}: more than the constraint system's cap of "
            f"{active.g.shape[0]} rows (its max_rows; the controller has r = {self._r})"
        )

    def _capture_hold(self, x, q):
        """The hold's target: q where measured (else the last one) and the model's gravity."""
        s = self._slices
        self._hold_law.capture(x[s["holding"]], x[s["hold_q"]], x[s["hold_bias"]], q)

    def _hold_torque(self, x, q, v):
        """The hold torque about the captured configuration; advances its integral."""
        s = self._slices
        return self._hold_law.torque(x[s["holding"]], x[s["hold_q"]], x[s["hold_bias"]], q, v)
