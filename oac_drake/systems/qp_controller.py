"""A model-based QP controller (OSQP) with second-order barriers on the obstacle constraints."""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from oac_drake.core.barrier_drift import barrier_offsets, finite_difference_drift
from oac_drake.core.compiled.qp_kernels import solved_torque
from oac_drake.core.joint_hold import damped_stop_torque
from oac_drake.core.obstacles import pair_keys
from oac_drake.core.qp_rows import (
    barrier_rows,
    joint_limit_bounds,
    posture_cost,
    task_rows,
    torque_limit_rows,
    torque_model,
)
from oac_drake.core.rotations import rotation_matrix, rotation_vector
from oac_drake.core.validation import config_or_default, task_dimension
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.chain_mass_matrix import ChainDynamics
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.default_gains import hold_gains, with_arm_gains
from oac_drake.systems.joint_stop import damping_rates
from oac_drake.systems.qp_compiled_blocks import CompiledQpBlocks
from oac_drake.systems.qp_config import QpControllerConfig, check_qp_config
from oac_drake.systems.qp_solver import BarrierQpSolver
from oac_drake.systems.qp_step import QpStep
from oac_drake.systems.tip_motion import TipMotion

__all__ = ["TASK_DIMENSION", "QpControllerConfig", "QpController", "QpStep"]

_log = logging.getLogger(__name__)

#: Task dimension: the QP tracks the end-effector position.
TASK_DIMENSION = 3


class QpController(ArmController):
    """Operational-space QP control with second-order barriers on every obstacle pair.

    Each control period it solves, with OSQP, a QP in the joint accelerations
    (and a task slack): end-effector tracking and a null-space posture as the
    cost, a barrier gdd + k1 gdot + k0 g >= 0 for every pair of
    ``active_constraints`` (an ObstacleConstraintSystem with an influence
    distance; unconnected: no obstacles), joint-limit and torque-limit rows.
    It uses the arm's dynamic model (``arm.plant``) for the torques. The
    tip's position, Jacobian and bias acceleration (m = 3) come from the chain
    kinematics of the same state when the rows carry them or
    ``chain_kinematics`` has a value, from the plant otherwise
    (:class:`~oac_drake.systems.tip_motion.TipMotion`). ``actuation`` is in the
    order of the plant's actuation input for the arm; ``status`` is [code,
    count], code a ControllerStatus. The design is described in docs/qp.md.

    .. pydrake_system::

        name: QpController
        input_ports:
        - state
        - ee_reference
        - active_constraints
        - chain_kinematics (optional)
        output_ports:
        - actuation
        - status
    """

    step_at_initialization = True  # the plant's first step is actuated
    chain_from_rows = True

    def __init__(self, arm: ArmKinematics, config: QpControllerConfig | None = None):
        """Builds the controller's QP for ``arm``.

        Args:
            arm: the chain and the dynamic model the controller uses. Its plant
                may be the simulated plant itself or a separate model of the
                same arm (same joints and state order), e.g. without a payload.
            config: settings; the defaults if None.

        Raises:
            InvalidInputError: a setting out of its range (see QpControllerConfig).

        After each step, :attr:`last_step` (a :class:`QpStep`) holds what the
        step computed, for diagnostics and tests.
        """
        super().__init__()
        config = with_arm_gains(config_or_default(config, QpControllerConfig), arm)
        n, m = arm.num_joints, task_dimension(config.task_dimension)
        check_qp_config(config, n)
        assert config.task_kp is not None and config.task_kd is not None  # with_arm_gains
        self._task_kp, self._task_kd = config.task_kp, config.task_kd
        self._config = config
        self.arm_rows_asked = "self-collision rows" if config.self_collision is not None else ""
        self._K = K = int(config.max_obstacle_rows)
        self._dt = 0.001 if config.period is None else float(config.period)
        self._max_gap = 2.0 * self._dt  # a longer gap: the drift is not differenced
        self._plant = plant = arm.plant
        self._instance = arm.model_instance
        self._context = plant.CreateDefaultContext()
        self._world = plant.world_frame()
        self._tip = arm.tip_frame
        self._origin = np.zeros((3, 1))
        iv = np.array([j.velocity_start() for j in arm.joints])
        # The chain's velocities are usually one block of the plant's in chain
        # order: then the per-step gathers are plain slices (views).
        start = int(iv[0])
        contiguous = np.array_equal(iv, np.arange(start, start + n))
        self._plant_take = slice(start, start + n) if contiguous else iv
        self._tip_motion = TipMotion(arm, self._plant_take)
        # M and C v - tau_g of the step and of the damped stop, from the chain.
        self._dynamics = ChainDynamics(arm)
        self._at_rest = np.zeros(n)
        self._arm = arm  # the base checks a chain from the rows against it
        self._q_index = arm.position_indices
        self._q_take, self._v_take = arm.state_selectors()  # per step

        # Limits and gains, chain order; two-sided limits as (lower; upper) rows.
        effort = (
            arm.effort_limits()
            if config.effort_limits is None
            else np.broadcast_to(np.asarray(config.effort_limits, float), (n,)).copy()
        )
        self._effort = effort
        self._effort_limits = np.stack([-effort, effort])
        q_min = arm.lower_position_limits() + config.position_margin
        q_max = arm.upper_position_limits() - config.position_margin
        crossed = np.flatnonzero(q_min >= q_max)
        if crossed.size:  # the joint bounds would cross: no acceleration is feasible
            j = int(crossed[0])
            raise InvalidInputError(
                f"joint {arm.joints[j].name()!r} has a range of "
                f"{arm.upper_position_limits()[j] - arm.lower_position_limits()[j]:g}, not more "
                f"than twice position_margin = {config.position_margin:g}; lower the margin"
            )
        v_max = arm.velocity_limits() * config.velocity_scale
        self._q_limits = np.stack([q_min, q_max])
        self._v_limits = np.stack([-v_max, v_max])
        self._damping = (
            np.array([j.default_damping_vector()[0] for j in arm.joints])
            if config.model_joint_damping
            else np.zeros(n)
        )
        self._dt_damping = self._dt * np.diag(self._damping)
        self._post_kp = np.broadcast_to(np.asarray(config.posture_kp, float), (n,)).copy()
        self._post_kd = np.broadcast_to(np.asarray(config.posture_kd, float), (n,)).copy()
        stop_kd = hold_gains(arm)[1] if config.stop_kd is None else config.stop_kd
        self._stop_rates = damping_rates(stop_kd, arm.joint_inertias(), self._dt)
        self._no_rows = np.zeros((0, n))
        self._no_rows.setflags(write=False)

        self._qp = BarrierQpSolver(n, m, config)
        self._overloaded = False
        self._relaxed = 0
        self._uncounted_step = False  # the step at initialization is not counted
        self.last_step: QpStep | None = None

        sizes = dict(torque=n, status=2, hold_q=n, posture_ref=n, memory_time=1)
        sizes.update(memory_keys=K, memory_jacobian=K * n, memory_b=K)  # the drift's memory
        # NaN posture reference: not set yet (the first step sets it to q).
        self._declare_inputs(n, m)
        self._declare_packed_state(
            sizes, defaults={"posture_ref": np.nan}, period=self._dt, outputs=("torque",)
        )
        self._declare_actuation_output(arm.actuation_indices())
        # The slices a step writes, looked up once (no dict look-up per step).
        self._torque_slice = self._slices["torque"]
        self._hold_q_slice = self._slices["hold_q"]
        self._posture_ref_slice = self._slices["posture_ref"]
        self._declare_status_output("its joint velocity bounds (velocity_scale)")
        # The compiled blocks (OAC_DRAKE_KERNELS, see core.compiled), or None.
        # The kernels write a position task (m = 3); the full pose takes the numpy path.
        self._blocks = CompiledQpBlocks.of(self) if m == 3 else None

    def get_actuation_output_port(self):
        return self._actuation_port

    @property
    def config(self) -> QpControllerConfig:
        return self._config

    @property
    def max_obstacle_rows(self) -> int:
        """Number of barrier rows of the QP."""
        return self._K

    def solve_times_us(self) -> np.ndarray:
        """Wall-clock duration of every OSQP ``solve()`` call so far [us]."""
        return self._qp.solve_times_us()

    def relaxed_steps(self) -> int:
        """Number of steps whose task slack norm exceeded the relaxed tolerance."""
        return self._relaxed

    # The hooks ------------------------------------------------------------
    def _start(self, x, state, active):
        """Seeds a run: the posture reference, the hold configuration, no drift memory."""
        q = state[self._q_index]
        x[self._slices["posture_ref"]] = self._posture_start(q)
        x[self._slices["hold_q"]] = np.where(np.isfinite(q), q, 0.0)
        x[self._slices["memory_time"]] = -np.inf
        self._qp.reset()
        self._overloaded = False
        self._relaxed = 0
        self._uncounted_step = True

    def _hold(self, x, t, state, active):
        """The damped stop about the last finite configuration."""
        s = self._slices
        q, v = state[self._q_take], state[self._v_take]
        q_hold = np.where(np.isfinite(q), q, x[s["hold_q"]])
        v_hold = np.where(np.isfinite(v), v, 0.0)
        torque = self._damped_stop(q_hold, v_hold)
        x[s["torque"]] = torque
        x[s["status"]][1] = active.count
        self.last_step = QpStep.held(t, torque, self._no_rows)

    def _step(self, x, t, state, reference, active, chain):
        c, qp = self._config, self._qp
        q, v = state[self._q_take], state[self._v_take]
        x[self._hold_q_slice] = q
        q_ref = x[self._posture_ref_slice]
        if q_ref[0] != q_ref[0]:  # NaN: no initialization event ran
            q_ref[:] = self._posture_start(q)

        k = min(active.g.shape[0], self._K)
        if self._blocks is not None and chain is not None:  # m = 3: the model and blocks at once
            blocks = self._blocks.write_from_chain(x, t, q, v, reference, chain, active, k)
        else:
            blocks = self._blocks_of(x, t, state, reference, active, chain, k)
        A_tau, h, J_c, bound, drift, g, g_dot = blocks

        status, osqp_status, iterations, qdd, slack = qp.solve(t)
        if status == ControllerStatus.SOLVER_FAILED:
            torque = self._damped_stop(q, v)
        else:  # OK, or BARRIERS_RELAXED by the fallback
            if self._blocks is not None:  # the same expressions, in one call
                torque = np.empty(self._n)
                residual = solved_torque(A_tau @ qdd, h, self._effort, slack, torque)
            else:
                torque = np.minimum(np.maximum(A_tau @ qdd + h, -self._effort), self._effort)
                residual = math.sqrt(slack @ slack)
            if status == ControllerStatus.OK:
                if residual > c.relaxed_tolerance:
                    status = ControllerStatus.RELAXED
                    self._relaxed += 1
                if active.overloaded or active.count > self._K:
                    status = ControllerStatus.OVERLOADED
        self._note_overload(active)
        x[self._torque_slice] = torque
        x[self._status_code] = status
        x[self._status_code + 1] = active.count
        self.last_step = QpStep(
            float(t), int(status), osqp_status, iterations, qdd, slack, torque,
            J_c, bound, drift, g, g_dot,
        )  # fmt: skip
        if self._uncounted_step:
            self._uncounted_step = False
            self._qp.clear_solve_times()
            self._relaxed = 0

    # Parts of a step ------------------------------------------------------
    def _blocks_of(self, x, t, state, reference, active, chain, k):
        """Writes the step's QP (numpy, or the compiled blocks from the plant's tip motion).

        Returns (A_tau, h, J_c, bound, drift, g, g_dot), the fields of :class:`QpBlocks`.
        """
        c, qp = self._config, self._qp
        q, v = state[self._q_take], state[self._v_take]
        # The model's M and C v - tau_g from the chain (no context to set);
        # the plant's context only where its frames are read.
        M, bias = self._dynamics.mass_and_bias(q, v)
        if chain is None or self._m == 6:
            self._plant.SetPositionsAndVelocities(self._context, self._instance, state)
        if chain is not None and self._m == 3:
            J_e, Jdv_e, X = self._tip_motion.from_chain(chain, v)
        else:
            J_e, Jdv_e, X = self._tip_motion.from_plant(self._context)
        if self._m == 6:
            J_e, Jdv_e, X = self._with_orientation(J_e, Jdv_e, X, reference)
        if self._blocks is not None:  # the same blocks, compiled
            return self._blocks.write(x, t, q, v, reference, M, bias, J_e, Jdv_e, X, active, k)
        A_tau, h = torque_model(M, bias, v, self._damping, self._dt_damping)
        qp.set_posture_cost(
            posture_cost(q, v, x[self._slices["posture_ref"]], self._post_kp, self._post_kd,
                         c.posture_weight)
        )  # fmt: skip
        qp.set_task(*task_rows(J_e, Jdv_e, X, v, reference, self._task_kp, self._task_kd))
        J_c = np.asarray(active.jacobian[:k], float)
        g = np.asarray(active.g[:k], float)
        g_dot = -np.asarray(active.error_rate[:k], float)
        drift = self._barrier_drift(x, t, v, J_c, g_dot, active, k)
        barriers = barrier_rows(J_c, g, g_dot, drift, c.barrier_k0, c.barrier_k1)
        qp.set_barriers(barriers.rows, barriers.lower, g)
        qp.set_joint_bounds(
            *joint_limit_bounds(
                q, v, self._q_limits, self._v_limits, c.position_horizon, c.velocity_horizon
            )
        )
        qp.set_torque_rows(*torque_limit_rows(A_tau, h, self._effort_limits))
        return A_tau, h, J_c, barriers.bound, drift, g, g_dot

    def _with_orientation(self, J_p, Jdv_p, X, reference):
        """J_e, Jdot_e v and X of the full pose (m = 6): the orientation rows below the position's.

        The orientation's error is the world rotation vector of R_d R^T, as
        the adaptive controller's; its "X" is set so that X_d - X is that error.
        """
        plant, ctx, iv = self._plant, self._context, self._plant_take
        J_w = plant.CalcJacobianAngularVelocity(
            ctx, JacobianWrtVariable.kV, self._tip, self._world, self._world
        )[:, iv]
        Jdv_w = plant.CalcBiasSpatialAcceleration(
            ctx,
            JacobianWrtVariable.kV,
            self._tip,
            self._origin[:, 0],  # type: ignore[arg-type]  # pydrake stub
            self._world,
            self._world,
        ).rotational()
        R = self._tip.CalcRotationMatrixInWorld(ctx).matrix()
        error = rotation_vector(rotation_matrix(reference[3:6]) @ R.T)
        return (
            np.vstack([J_p, J_w]),
            np.concatenate([Jdv_p, Jdv_w]),
            np.concatenate([X, reference[3:6] - error]),
        )

    def _barrier_drift(self, x, t, v, J_c, g_dot, active, k):
        """The drift of the kept pairs' barriers; remembers this step's values for the next."""
        n, K, s = self._n, self._K, self._slices
        keys = pair_keys(active.links[:k], active.obstacle_ids[:k])
        b = barrier_offsets(J_c, v, g_dot)
        previous_keys = x[s["memory_keys"]]
        previous_J = x[s["memory_jacobian"]].reshape(K, n)
        previous_b = x[s["memory_b"]]
        dt = t - x[s["memory_time"]][0]
        drift = finite_difference_drift(
            keys, J_c, b, v, previous_keys, previous_J, previous_b, dt, self._max_gap
        )
        if not dt == 0.0:  # in place: previous_* are views of this memory, read above
            x[s["memory_time"]] = t
            previous_keys[:k], previous_J[:k], previous_b[:k] = keys, J_c, b
            previous_keys[k:], previous_J[k:], previous_b[k:] = 0.0, 0.0, 0.0
        return drift

    def _note_overload(self, active):
        """Logs once per episode that more pairs arrived than there are barrier rows."""
        if active.overloaded or active.count > self._K:
            if not self._overloaded:
                _log.warning(
                    "%d obstacle pairs within the influence distance; only the %d closest "
                    "have barrier rows",
                    active.count,
                    min(self._K, len(active.g)),
                )
            self._overloaded = True
        else:
            self._overloaded = False

    def _posture_start(self, q):
        """The posture reference a run starts from: the configured one, or q."""
        reference = self._config.posture_reference
        return np.where(np.isfinite(q), q, 0.0) if reference is None else reference

    def _damped_stop(self, q, v):
        """Gravity compensation minus damping through M (core.joint_hold), clipped to the limits."""
        mass, gravity_torque = self._dynamics.mass_and_bias(q, self._at_rest)  # -tau_g at rest
        return damped_stop_torque(gravity_torque, mass, self._stop_rates, v, self._effort)
