"""The null-space repulsive-velocity baseline (Maciejewski and Klein) as a Drake LeafSystem."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector

from oac_drake.core.compiled import potential_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.jacobians import point_jacobians
from oac_drake.core.potential import (
    PotentialCommand,
    check_repulsion,
    joint_velocity_bounds,
    potential_velocity,
)
from oac_drake.core.validation import config_or_default, per_joint
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.default_gains import with_arm_gains
from oac_drake.systems.potential_config import DEFAULT_PERIOD, PotentialControllerConfig

#: Task dimension: the end-effector position.
TASK_DIMENSION = 3
_OK, _OVERLOADED = int(ControllerStatus.OK), int(ControllerStatus.OVERLOADED)


class PotentialController(ArmController):
    """Null-space repulsive velocities on the method's critical points (a baseline).

    Each control period it computes the joint velocity command of
    :mod:`oac_drake.core.potential`: the end-effector position task through a
    damped J_e^+, a repulsion of every reported critical point along its
    normal in the task's null space (Maciejewski and Klein, 1985; several
    pairs stacked and weighted by alpha_h), and a joint-centering term toward
    the initial posture, kept within the joint velocity limits and slowed near
    the position limits by joint clamping. The command is
    discrete state (held between updates); the wiring integrates it and tracks
    it with an inverse-dynamics joint controller
    (:func:`~oac_drake.diagrams.joint_tracking.add_joint_tracking`).

    Only kinematics is used here: the chain points of ``arm.plant`` on a
    scratch context (or from the optional ``chain_kinematics`` input) and
    :func:`~oac_drake.core.jacobians.point_jacobians`.
    The ``active_constraints`` input must list every pair with g below the
    influence distance (an ObstacleConstraintSystem with that
    ``influence_distance``, policy "closest" and enough rows).

    A non-finite input, constraint row or command (e.g. from a non-finite
    setting) latches FAULT: the command is zero from then on (the integrated
    position command stops, so the joint controller holds the arm).
    Status priority: FAULT, OVERLOADED (more pairs in the influence distance
    than the constraint system reported), OK; the count is the number of pairs
    within the influence distance.

    .. pydrake_system::

        name: PotentialController
        input_ports:
        - state
        - ee_reference
        - active_constraints (optional)
        - chain_kinematics (optional)
        output_ports:
        - commanded_velocity
        - status

    Input ports:
        state: the arm's [q; v] (2n) in the plant's per-instance order.
        ee_reference: [X_d; dX_d; ddX_d] (9), see MinimumJerkTrajectorySource.
        active_constraints: (abstract) ActiveConstraints; leave unconnected
            for no obstacles.
        chain_kinematics: (abstract, optional) (chain points, joint axes) of
            the same state, e.g. from the ObstacleConstraintSystem's output of
            that name; connected, it spares the controller its own kinematics
            pass.

    Output ports:
        commanded_velocity: joint velocities (n), per-instance velocity order.
        status: [code, count], code a ControllerStatus.
    """

    def __init__(self, arm: ArmKinematics, config: PotentialControllerConfig | None = None):
        """Checks the settings against the arm and declares the ports and state.

        Args:
            arm: the chain (kinematics only).
            config: settings; the defaults if None.

        After each step, :attr:`last_step` (a PotentialCommand, or None after
        a fault) holds what the step computed, for diagnostics and tests.
        """
        super().__init__()
        config = with_arm_gains(config_or_default(config, PotentialControllerConfig), arm)
        assert config.task_gain is not None  # with_arm_gains filled it
        self._task_gain = config.task_gain
        n, m = arm.num_joints, TASK_DIMENSION
        if n <= m:
            raise InvalidInputError(f"the arm has {n} joints: no redundancy for a position task")
        check_repulsion(config.repulsion)
        self._arm, self._config = arm, config
        self._n, self._m = n, m
        self._dt = DEFAULT_PERIOD if config.period is None else float(config.period)
        self._params = config.repulsion
        self._centering = per_joint(config.centering_gain, 1.0, n, "centering_gain")
        self._v_max = arm.velocity_limits() * config.velocity_scale
        self._q_min = arm.lower_position_limits()
        self._q_max = arm.upper_position_limits()
        # More than n clamps are n: each one fixes a joint.
        self._max_clamped = min(int(config.max_clamped), n)
        self._reference = (
            None
            if config.posture_reference is None
            else np.asarray(config.posture_reference, float)
        )
        if self._reference is not None and self._reference.shape != (n,):
            raise InvalidInputError(
                f"posture_reference must have {n} values (chain order); "
                f"got {excerpt(config.posture_reference)}"
            )
        self._q_index = arm.position_indices
        self._q_take, self._v_take = arm.state_selectors()  # per step
        self._prismatic = arm.prismatic if arm.prismatic.any() else None
        self._tip_link = np.array([n - 1])
        self._last_step: PotentialCommand | None = None

        sizes = {"command": n, "status": 2, "q_center": n}
        self._declare_inputs(n, m)
        ticket = self._declare_packed_state(sizes, period=self._dt, outputs=("command",))
        self._command_port = self.DeclareVectorOutputPort(
            "commanded_velocity",
            BasicVector(n),
            self._packed_output("command", arm.velocity_indices),
            prerequisites_of_calc=ticket,
        )
        self._declare_status_output("its joint velocity bounds (velocity_scale)")
        self._compiled = _CompiledPotentialStep(self) if use_numba() else None

    # Ports ---------------------------------------------------------------
    def get_commanded_velocity_output_port(self):
        return self._command_port

    @property
    def config(self) -> PotentialControllerConfig:
        return self._config

    @property
    def last_step(self) -> PotentialCommand | None:
        """What the last step computed (None before one and after a fault)."""
        if self._compiled is not None and self._compiled.fresh:
            return self._compiled.command()
        return self._last_step

    # Hooks of the update template ----------------------------------------
    def _start(self, x, state, active):
        q = state[self._q_index]
        self._forget_step()
        if self._reference is not None:
            x[self._slices["q_center"]] = self._reference
        elif np.isfinite(q).all():
            x[self._slices["q_center"]] = q
        else:
            self._latch_fault(x, "non-finite initial state")

    def _hold(self, x, t, state, active):
        """Zero velocity: the integrated position command stops where it is."""
        x[self._slices["command"]] = 0.0
        self._forget_step()

    def _forget_step(self):
        self._last_step = None
        if self._compiled is not None:
            self._compiled.fresh = False

    def _step(self, x, t, state, reference, active, chain):
        m, s = self._m, self._slices
        status = x[s["status"]]
        q, v = state[self._q_take], state[self._v_take]
        if chain is None:
            chain = self._arm.forward.chain_points(q)
        points, axes = chain
        status[0] = _OVERLOADED if active.overloaded else _OK
        status[1] = active.count
        if self._compiled is not None:
            self._compiled.step(
                x[s["command"]], q, v, points, axes, reference, active, x[s["q_center"]]
            )
            return
        tip = points[-1:]
        J_e = point_jacobians(tip, self._tip_link, points[:-1], axes, self._prismatic)[0]
        J_o = active.jacobian
        # u^T dX_o = J_c v - gdot = J_c v + dE_c/dt (eq. 22), v in chain order.
        obstacle_speed = (
            J_o @ v + active.error_rate
            if self._config.obstacle_feedforward
            else np.zeros(J_o.shape[0])
        )
        config = self._config
        lower, upper = joint_velocity_bounds(
            q, self._q_min, self._q_max, self._v_max, config.limit_gain, config.position_margin
        )
        command = potential_velocity(
            J_e,
            reference[:m] - tip[0],
            reference[m : 2 * m],
            J_o,
            active.g,
            obstacle_speed,
            q,
            x[s["q_center"]],
            lower,
            upper,
            self._params,
            task_gain=self._task_gain,
            centering_gain=self._centering,
            task_epsilon=config.task_epsilon,
            task_damping=config.task_damping,
            obstacle_epsilon=config.obstacle_epsilon,
            obstacle_damping=config.obstacle_damping,
            max_clamped=self._max_clamped,
        )
        self._last_step = command
        x[s["command"]] = command.velocity


class _CompiledPotentialStep:
    """A :class:`PotentialController`'s step through the numba kernel, buffers made once."""

    def __init__(self, controller: PotentialController):
        config, n, m = controller._config, controller._n, controller._m
        settings = potential_kernels.step_settings(
            controller._params,
            config.task_epsilon,
            config.task_damping,
            config.obstacle_epsilon,
            config.obstacle_damping,
            config.limit_gain,
            config.position_margin,
            config.obstacle_feedforward,
        )
        task_gain = np.broadcast_to(np.asarray(controller._task_gain, float), (m,)).copy()
        prismatic = np.array(controller._arm.prismatic, dtype=bool)
        self._fixed = (
            settings,
            controller._max_clamped,
            task_gain,
            np.ascontiguousarray(controller._centering, dtype=float),
        )
        self._limits = (controller._q_min, controller._q_max, controller._v_max)
        self._prismatic = prismatic
        self._parts = np.zeros((len(potential_kernels.PARTS), n))
        self._task_velocity, self._singular_values = np.zeros(m), np.zeros(m)
        self._clamped = np.zeros(n, dtype=bool)
        self._gains = np.zeros((3, 8))
        self._rows = 0
        self.fresh = False
        # Compile or load the kernel now, not in the first control step.
        points, axes = controller._arm.forward.chain_points(np.zeros(n))
        self.step(np.zeros(n), np.zeros(n), np.zeros(n), points, axes, np.zeros(3 * m),
                  controller._no_constraints, np.zeros(n))  # fmt: skip
        self.fresh = False

    def step(self, command, q, v, points, axes, reference, active, q_center):
        """Writes the command of this step into ``command``."""
        J_o, g, rate = active.jacobian, active.g, active.error_rate
        if not J_o.flags.writeable:  # numba types read-only arrays apart: one signature
            J_o, g, rate = J_o.copy(), g.copy(), rate.copy()
        c = g.shape[0]
        if c > self._gains.shape[1]:
            self._gains = np.zeros((3, c))
        self._rows = c
        settings, max_clamped, task_gain, centering = self._fixed
        q_min, q_max, v_max = self._limits
        _potential_step(
            np.ascontiguousarray(points), np.ascontiguousarray(axes), self._prismatic, q, v,
            reference, J_o, g, rate,
            settings, max_clamped, task_gain, centering, q_center, q_min, q_max, v_max,
            command, self._parts, self._task_velocity, self._singular_values, self._clamped,
            self._gains,
        )  # fmt: skip
        self.fresh = True

    def command(self) -> PotentialCommand:
        """The last step as the numpy path's PotentialCommand (copies)."""
        parts, c = self._parts, self._rows
        unclipped, task_term, centering_term, obstacle_term, lower, upper = parts.copy()
        return PotentialCommand(
            np.minimum(np.maximum(unclipped, lower), upper),
            unclipped,
            self._task_velocity.copy(),
            task_term,
            centering_term,
            obstacle_term,
            self._gains[0, :c].copy(),
            self._gains[1, :c].copy(),
            self._gains[2, :c].copy(),
            self._clamped.copy(),
            self._singular_values.copy(),
        )


_potential_step = potential_kernels.potential_step
