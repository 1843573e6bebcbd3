"""Khatib's operational-space control with FIRST obstacle repulsion, as a Drake LeafSystem."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.core.compiled import khatib_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.joint_limit_repulsion import joint_limit_torques
from oac_drake.core.operational_space import (
    first_repulsion,
    null_space_torque_projector,
    operational_space_torque,
    repulsion_torques,
    row_inertias,
    task_space_inertia,
)
from oac_drake.core.validation import config_or_default
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.chain_mass_matrix import ChainDynamics
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.default_gains import with_arm_gains
from oac_drake.systems.khatib_config import (
    DEFAULT_PERIOD,
    KhatibControllerConfig,
    check_khatib_config,
)
from oac_drake.systems.tip_motion import TipMotion

__all__ = ["TASK_DIMENSION", "KhatibController", "KhatibControllerConfig", "KhatibStep"]

#: Task dimension: the end-effector position.
TASK_DIMENSION = 3
_OK, _OVERLOADED = int(ControllerStatus.OK), int(ControllerStatus.OVERLOADED)


class KhatibStep(NamedTuple):
    """What one control step computed (diagnostics, chain order).

    Attributes:
        time: context time of the step [s].
        torque: (n,) the torque output, after the clip to the effort limits [N m].
        repulsion_torque: (n,) T_o, the rows' FIRST torques [N m].
        forces: (c,) f of each row [m/s^2].
        inertias: (c,) lambda of each row [kg].
    """

    time: float
    torque: np.ndarray
    repulsion_torque: np.ndarray
    forces: np.ndarray
    inertias: np.ndarray


class KhatibController(ArmController):
    """Operational-space control of the end effector with FIRST repulsion (Khatib, 1986).

    .. pydrake_system::

        name: KhatibController
        input_ports:
        - state
        - ee_reference
        - active_constraints
        - chain_kinematics (optional)
        output_ports:
        - actuation
        - status

    Each control period, on the arm's dynamic model (``arm.plant``, a nominal
    model without a scenario's payload), the end-effector position task
    F = Lambda (a* - Jdot qdot) with a* = xdd_d + K_v (xd_d - xd) + K_p (x_d - x),
    a joint-space posture M (kp (q_ref - q) - kd qdot) through the dynamically
    consistent null-space projector N^T, the compensation of Coriolis, gravity
    and joint damping h, and for every row of ``active_constraints`` (pairs
    within the influence distance of their SOI, from an ObstacleConstraintSystem)
    the FIRST force along its normal, through the row's inertia:
    T = J^T F + N^T T_null + h + sum j^T lambda f, clipped to the effort limits
    (:mod:`oac_drake.core.operational_space`, docs/khatib.md). ``actuation``
    is in the plant's actuation order for the arm; ``status`` is [code, count]:
    OK, OVERLOADED (more pairs within the influence distance than rows), or
    FAULT, after which a damped stop -tau_g - M kd qdot is held. The tip's x,
    J and Jdot qdot come from the chain kinematics of the same state when the
    rows carry them or ``chain_kinematics`` has a value, from the plant
    otherwise (:class:`~oac_drake.systems.tip_motion.TipMotion`).
    """

    step_at_initialization = True  # gravity is compensated from the plant's first step
    chain_from_rows = True

    def __init__(self, arm: ArmKinematics, config: KhatibControllerConfig | None = None):
        """Builds the controller for ``arm``.

        Args:
            arm: the chain and the dynamic model the controller uses; its plant
                may be a separate model of the same arm (same joints and state
                order), e.g. without a payload.
            config: settings; the defaults if None.

        Raises:
            InvalidInputError: a setting out of its range (see KhatibControllerConfig).
        """
        super().__init__()
        config = with_arm_gains(config_or_default(config, KhatibControllerConfig), arm)
        n, m = arm.num_joints, TASK_DIMENSION
        check_khatib_config(config, n)
        self._config = config
        self._repulsion = config.repulsion
        self._limit_repulsion = config.limit_repulsion
        self._project_repulsion = bool(config.project_repulsion)
        self._limits = np.stack([arm.lower_position_limits(), arm.upper_position_limits()])
        self._K = int(config.max_obstacle_rows)
        period = DEFAULT_PERIOD if config.period is None else float(config.period)
        self._plant = plant = arm.plant
        self._instance = arm.model_instance
        self._context = plant.CreateDefaultContext()
        iv = np.array([j.velocity_start() for j in arm.joints])
        start = int(iv[0])
        contiguous = np.array_equal(iv, np.arange(start, start + n))
        self._plant_take = slice(start, start + n) if contiguous else iv
        self._tip_motion = TipMotion(arm, self._plant_take)
        # M and C v - tau_g of the step and of the stop, from the chain.
        self._dynamics = ChainDynamics(arm)
        self._at_rest = np.zeros(n)
        self._arm = arm  # the base checks a chain from the rows against it
        self._q_index = arm.position_indices
        self._q_take, self._v_take = arm.state_selectors()

        def per_joint(value):
            return np.broadcast_to(np.asarray(value, float), (n,)).copy()

        self._effort = (
            arm.effort_limits() if config.effort_limits is None else per_joint(config.effort_limits)
        )
        self._damping = (
            np.array([j.default_damping_vector()[0] for j in arm.joints])
            if config.model_joint_damping
            else np.zeros(n)
        )
        self._max_row_inertia = (
            sum(body.default_mass() for body in arm.bodies)
            if config.max_row_inertia is None
            else float(config.max_row_inertia)
        )
        self._post_kp = per_joint(config.posture_kp)
        self._post_kd = per_joint(config.posture_kd)
        self._last_step: KhatibStep | None = None

        self._declare_inputs(n, m)
        self._declare_packed_state(
            dict(torque=n, status=2, hold_q=n, posture_ref=n),
            defaults={"posture_ref": np.nan},  # NaN: set from q by the first step
            period=period,
            outputs=("torque",),
        )
        self._declare_actuation_output(arm.actuation_indices())
        self._declare_status_output()
        self._compiled = _CompiledKhatibStep(self) if use_numba() else None

    def get_actuation_output_port(self):
        return self._actuation_port

    @property
    def plant(self):
        """The MultibodyPlant of the model the controller computes with."""
        return self._plant

    @property
    def config(self) -> KhatibControllerConfig:
        """The controller's settings."""
        return self._config

    @property
    def last_step(self) -> KhatibStep | None:
        """What the last step computed (None before one and after a fault)."""
        if self._compiled is not None and self._compiled.time is not None:
            return self._compiled.last_step()
        return self._last_step

    def _forget_step(self):
        self._last_step = None
        if self._compiled is not None:
            self._compiled.time = None

    # The hooks ------------------------------------------------------------
    def _start(self, x, state, active):
        """Seeds a run: the posture reference and the hold configuration."""
        q = state[self._q_index]
        x[self._slices["posture_ref"]] = self._posture_start(q)
        x[self._slices["hold_q"]] = np.where(np.isfinite(q), q, 0.0)

    def _hold(self, x, t, state, active):
        """The damped stop about the last finite configuration."""
        s = self._slices
        q, v = state[self._q_take], state[self._v_take]
        q_hold = np.where(np.isfinite(q), q, x[s["hold_q"]])
        v_hold = np.where(np.isfinite(v), v, 0.0)
        M, gravity_torque = self._dynamics.mass_and_bias(q_hold, self._at_rest)  # -tau_g at rest
        torque = gravity_torque - self._config.stop_kd * (M @ v_hold)
        torque = np.where(np.isfinite(torque), torque, 0.0)
        x[s["torque"]] = np.clip(torque, -self._effort, self._effort)
        x[s["status"]][1] = active.count
        self._forget_step()

    def _step(self, x, t, state, reference, active, chain):
        s, c = self._slices, self._config
        q, v = state[self._q_take], state[self._v_take]
        x[s["hold_q"]] = q
        q_ref = x[s["posture_ref"]]
        if q_ref[0] != q_ref[0]:  # NaN: no initialization event ran
            q_ref[:] = self._posture_start(q)

        # The model's M and C v - tau_g from the chain (no context to set).
        M, bias = self._dynamics.mass_and_bias(q, v)
        bias = bias + self._damping * v
        if chain is not None:
            J, jdot_v, X = self._tip_motion.from_chain(chain, v)
        else:
            self._plant.SetPositionsAndVelocities(self._context, self._instance, state)
            J, jdot_v, X = self._tip_motion.from_plant(self._context)

        k = min(active.g.shape[0], self._K)
        overloaded = active.overloaded or active.count > self._K
        x[s["status"]] = (_OVERLOADED if overloaded else _OK, active.count)
        if self._compiled is not None:
            self._compiled.step(x[s["torque"]], float(t), M, bias, J, jdot_v, X, q, v, reference,
                                q_ref, active, k)  # fmt: skip
            return

        M_inv = np.linalg.inv(M)
        inertia = task_space_inertia(J, M_inv, c.inertia_conditioning)
        projector_t = null_space_torque_projector(J, M_inv, inertia)
        acceleration = (
            reference[6:9] + c.task_kd * (reference[3:6] - J @ v) + c.task_kp * (reference[0:3] - X)
        )
        null_torque = M @ (self._post_kp * (q_ref - q) - self._post_kd * v)
        torque = operational_space_torque(
            J, inertia, projector_t, acceleration, jdot_v, null_torque, bias
        )

        rows = active.jacobian[:k]
        forces = first_repulsion(active.g[:k], -active.error_rate[:k], self._repulsion)
        inertias = row_inertias(rows, M_inv, self._max_row_inertia)
        repulsion = repulsion_torques(rows, inertias, forces)
        if self._project_repulsion:
            repulsion = projector_t @ repulsion
        if self._limit_repulsion is not None:
            repulsion = repulsion + joint_limit_torques(
                q, v, self._limits, M_inv, self._limit_repulsion
            )
        torque = np.minimum(np.maximum(torque + repulsion, -self._effort), self._effort)
        x[s["torque"]] = torque
        self._last_step = KhatibStep(float(t), torque, repulsion, forces, inertias)

    def _posture_start(self, q):
        """The posture reference a run starts from: the configured one, or q."""
        reference = self._config.posture_reference
        if reference is None:
            return np.where(np.isfinite(q), q, 0.0)
        return np.asarray(reference, float)


class _CompiledKhatibStep:
    """A :class:`KhatibController`'s step through the numba kernel, buffers made once."""

    def __init__(self, controller: KhatibController):
        config, n = controller._config, controller._n
        assert config.task_kp is not None and config.task_kd is not None  # with_arm_gains
        settings = khatib_kernels.step_settings(
            config.task_kp,
            config.task_kd,
            config.inertia_conditioning,
            controller._max_row_inertia,
            controller._project_repulsion,
            controller._repulsion,
            controller._limit_repulsion,
        )
        self._constants = (controller._post_kp, controller._post_kd, settings)
        self._limits = np.ascontiguousarray(controller._limits)
        self._effort = np.ascontiguousarray(controller._effort, dtype=float)
        self._repulsion = np.zeros(n)
        self._forces = np.zeros(max(controller._K, 1))
        self._inertias = np.zeros(max(controller._K, 1))
        self._k = 0
        self._torque = np.zeros(n)
        self.time: float | None = None
        # Compile or load the kernel now, not in the first control step.
        m = TASK_DIMENSION
        none = controller._no_constraints
        zeros = np.zeros(n)
        self.step(zeros.copy(), 0.0, np.eye(n), zeros, np.ones((m, n)), np.zeros(m),
                  np.zeros(m), zeros, zeros, np.zeros(3 * m), zeros, none, 0)  # fmt: skip
        self.time = None

    def step(self, torque, t, M, bias, J, jdot_v, X, q, v, reference, q_ref, active, k):
        """Writes the torque of this step into ``torque`` (q, v in chain order)."""
        posture_kp, posture_kd, settings = self._constants
        rows, g, rate = active.jacobian, active.g, active.error_rate
        if not rows.flags.writeable:  # numba types read-only arrays apart: one signature
            rows, g, rate = rows.copy(), g.copy(), rate.copy()
        _khatib_step(
            np.ascontiguousarray(M), np.ascontiguousarray(bias), np.ascontiguousarray(J),
            np.ascontiguousarray(jdot_v), np.ascontiguousarray(X), q, v,
            reference, q_ref, posture_kp, posture_kd, settings, rows, g,
            rate, k, self._limits, self._effort, torque, self._repulsion,
            self._forces, self._inertias,
        )  # fmt: skip
        self._torque[:] = torque
        self._k, self.time = k, t

    def last_step(self) -> KhatibStep:
        """The last step as the numpy path's KhatibStep (copies)."""
        k = self._k
        return KhatibStep(
            float(self.time or 0.0),
            self._torque.copy(),
            self._repulsion.copy(),
            self._forces[:k].copy(),
            self._inertias[:k].copy(),
        )


_khatib_step = khatib_kernels.khatib_step
