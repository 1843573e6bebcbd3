"""A model-based QP controller (OSQP) with second-order barriers on the obstacle constraints."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector

from oac_drake.core.obstacles import pair_keys
from oac_drake.core.validation import all_finite
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.default_gains import hold_gains
from oac_drake.systems.osqp_problem import OsqpProblem

_log = logging.getLogger(__name__)

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)

#: Task dimension: the QP tracks the end-effector position.
TASK_DIMENSION = 3
# Barrier rows whose Jacobian norm is below this cannot be influenced by the
# joints at this instant; they are left out of the QP for the step.
_MIN_ROW_NORM = 1e-9
# Step (2) of the fallback lowers each barrier bound by this fraction of its
# size on top of t*: OSQP's relative accuracy (eps_rel 1e-5) after scaling.
_RELATIVE_RELAX_MARGIN = 1.0e-3


@dataclass(frozen=True)
class QpControllerConfig:
    """Settings of :class:`QpObstacleController`.

    Attributes:
        period: control period [s]; 1 ms by default.
        task_kp: stiffness of the end-effector task acceleration [1/s^2].
        task_kd: damping of the end-effector task acceleration [1/s].
        posture_kp: joint-space stiffness of the null-space posture task
            [1/s^2] (scalar or per joint, chain order).
        posture_kd: joint-space damping of the posture task [1/s].
        posture_reference: joint angles the posture task pulls towards
            (chain order); the configuration at initialization if None.
        slack_weight: weight w_s of the task slack ||s||^2 [(s^2/m)^2].
        posture_weight: weight w_p of the posture term [(s^2/rad)^2]; keep it
            many orders below ``slack_weight`` so that it only decides the
            redundant (null-space) motion.
        regularization: weight of ||qdd||^2, keeps the problem strictly
            convex in qdd [(s^2/rad)^2].
        barrier_k0: k0 of the barrier gdd + k1 gdot + k0 g >= 0 [1/s^2].
        barrier_k1: k1 of the barrier [1/s]. k0 = lambda^2, k1 = 2 lambda
            makes the barrier a critically damped second-order filter on g.
        influence_distance: pairs with g below this [m] get a barrier row;
            the wiring passes it to the ObstacleConstraintSystem.
        max_obstacle_rows: fixed number of barrier rows of the QP. More pairs
            than this: the closest are kept and the overload is logged.
        position_horizon: horizon T_p of the joint position bounds [s]: qdd
            keeps q + v T_p + qdd T_p^2 / 2 within the position limits.
        velocity_horizon: horizon T_v of the joint velocity bounds [s]: qdd
            keeps v + qdd T_v within the velocity limits.
        position_margin: the position limits are tightened by this [rad].
        velocity_scale: the velocity limits are scaled by this (<= 1).
        effort_limits: torque limits (chain order) [N m]; the actuators'
            effort limits if None.
        model_joint_damping: include the joints' viscous damping in the
            inverse dynamics, treated implicitly as in the discrete plant.
        stop_kd: joint damping of the damped stop after a solver failure or a
            fault [N m s/rad] (scalar or per joint, chain order); None: the
            arm's defaults (:func:`~oac_drake.systems.default_gains.hold_gains`).
        infeasible_fallback: what a step does when the QP cannot be solved:
            "relax_barriers" (default) solves for the least barrier violation
            the joint and torque limits allow and then tracks within that
            (status BARRIERS_RELAXED); "damped_stop" applies the damped stop
            at once (status SOLVER_FAILED).
        barrier_relax_tolerance: a barrier relaxation below this [m/s^2, on
            the normalized rows] is solver noise, not a relaxation.
        barrier_relax_length: depth scale L [m] of the relaxation's weights
            exp(-g / L) (clipped to e^-7..e^7): a pair L deeper in its SOI
            weighs e times more.
        relaxed_tolerance: a step whose task-slack norm exceeds this [m/s^2]
            counts as relaxed (status RELAXED).
        eps_abs, eps_rel, max_iter, check_termination, adaptive_rho_interval,
        rho, scaling: OSQP settings. A fixed ``adaptive_rho_interval`` keeps
            the solves deterministic (OSQP's default ties it to the measured
            setup time); ``scaling`` is off because every row is normalized
            each step (OSQP's Ruiz scaling is computed once, at setup, and
            made the warm-started solves slower and less reliable).
    """

    period: float = 0.001
    task_kp: float = 900.0
    task_kd: float = 60.0
    posture_kp: float | tuple = 25.0
    posture_kd: float | tuple = 10.0
    posture_reference: tuple[float, ...] | None = None
    slack_weight: float = 1.0e6
    posture_weight: float = 1.0e-4
    regularization: float = 1.0e-8
    barrier_k0: float = 900.0
    barrier_k1: float = 60.0
    influence_distance: float = 0.08
    max_obstacle_rows: int = 16
    position_horizon: float = 0.1
    velocity_horizon: float = 0.02
    position_margin: float = 0.02
    velocity_scale: float = 0.95
    effort_limits: tuple[float, ...] | None = None
    model_joint_damping: bool = True
    stop_kd: float | tuple | None = None
    infeasible_fallback: str = "relax_barriers"
    barrier_relax_length: float = 0.02
    barrier_relax_tolerance: float = 1.0e-3
    relaxed_tolerance: float = 1.0e-6
    eps_abs: float = 1.0e-5
    eps_rel: float = 1.0e-5
    max_iter: int = 4000
    check_termination: int = 5
    adaptive_rho_interval: int = 25
    rho: float = 1.0
    scaling: int = 0


class QpStep(NamedTuple):
    """What one control step computed (diagnostics, chain order).

    Attributes:
        time: context time of the step [s].
        status: the ControllerStatus code reported.
        osqp_status: OSQP's status value (0 if OSQP did not run).
        iterations: OSQP iterations.
        qdd: (n,) joint accelerations of the solution (zeros on failure).
        slack: (3,) task slack s [m/s^2].
        torque: (n,) torque output (after clipping) [N m].
        barrier_jacobian: (c, n) J_c of the barrier rows used.
        barrier_lower: (c,) lower bounds of J_c qdd.
        barrier_drift: (c,) estimate of d(J_c)/dt v - d(u^T dX_o)/dt.
        g: (c,) constraint values of the rows.
        g_dot: (c,) their rates.
    """

    time: float
    status: int
    osqp_status: int
    iterations: int
    qdd: np.ndarray
    slack: np.ndarray
    torque: np.ndarray
    barrier_jacobian: np.ndarray
    barrier_lower: np.ndarray
    barrier_drift: np.ndarray
    g: np.ndarray
    g_dot: np.ndarray


class QpObstacleController(ArmController):
    """Operational-space QP control with second-order barriers on every obstacle pair.

    This controller USES THE MODEL: the arm's mass matrix, bias (Coriolis and
    centrifugal) and gravity terms and joint damping, from a MultibodyPlant
    (``arm.plant``, evaluated on a scratch context). It is model-based, unlike
    the model-free :class:`AdaptiveConfigurationController`, and only as good
    as that model (a payload missing from the model is not compensated).

    Each control period it solves, with OSQP, a QP in the joint accelerations
    qdd (n) and a task slack s (3)::

        min  w_s ||s||^2 + w_p ||qdd - a_p||^2 + w_r ||qdd||^2
        s.t. J_e qdd + Jdot_e v - s = a_task                       (task, equality)
             J_c,i qdd >= -k1 gdot_i - k0 g_i - drift_i             (every pair i)
             qdd_min(q, v) <= qdd <= qdd_max(q, v)                   (joint limits)
             -tau_max <= (M + dt D) qdd + C v - tau_g + D v <= tau_max  (torques)

    with a_task = ddX_d + K_d (dX_d - J_e v) + K_p (X_d - X) and the posture
    acceleration a_p = K_p,post (q_0 - q) - K_d,post v. The task rows are
    equalities relaxed only through s (the limit of the weighted task cost
    ||J_e qdd + Jdot_e v - a_task - s||^2_W as W grows): when obstacle, limit or
    torque rows make the task infeasible, tracking gives way first (s != 0,
    status RELAXED); obstacle rows have no slack. The posture term acts in the
    null space of the task by weighting: w_p / w_s = 1e-10 (defaults), so its
    pull on the task is a slack of ~1e-8 m/s^2 (~1e-7 while a barrier binds
    hard), below the RELAXED tolerance of 1e-6: RELAXED marks real conflicts,
    and the redundant motion is decided by the posture term. With these
    weights the Hessian P is constant (only the linear cost term changes), so
    no explicit projector is needed and P is not updated. The torque is
    tau = (M + dt D) qdd + C v - tau_g + D v, clipped to the effort limits; the
    dt D term models the implicit joint damping of the discrete plant, so the
    plant realizes qdd exactly. The loop has the usual one-step delay: the
    torque computed from the sample at t acts from t + period.

    Barrier rows. g = d_c - r_o and gdot = J_c v - u^T dX_o come from the
    ``active_constraints`` input, which must list every pair with g below the
    influence distance, closest first (an ObstacleConstraintSystem with
    ``influence_distance > 0`` and enough rows). The barrier
    gdd + k1 gdot + k0 g >= 0 needs gdd = J_c qdd + dJ_c/dt v - d(u^T dX_o)/dt.
    The drift term is approximated by a backward finite difference over the
    control step, per pair (matched by link and obstacle id)::

        drift ~ [(J_c(t) - J_c(t - dt)) v(t) - (b(t) - b(t - dt))] / dt,
        b = J_c v - gdot = u^T dX_o,

    which includes the curvature of the distance, the sliding of the critical
    point along its link, the rotation of u and the obstacle's acceleration; it
    is first-order accurate (error O(dt) times the rate of change of the drift).
    A pair seen for the first time (or after a gap) gets drift 0 for that step.
    Rows with a zero Jacobian (uncontrollable at that instant) are skipped.

    End-effector drift Jdot_e v is exact: Drake's bias acceleration of the tip
    (CalcBiasTranslationalAcceleration).

    Joint limits: qdd keeps q + v T_p + qdd T_p^2 / 2 inside the position
    limits (tightened by a margin) and v + qdd T_v inside the (scaled)
    velocity limits; if the two bounds contradict, the position bound alone
    is kept.

    Sparsity and solver. The constraint matrix has a fixed pattern with
    ``max_obstacle_rows`` dense barrier rows; unused rows hold zeros and
    bounds (-inf, inf). Every row is normalized to unit norm each step.
    OSQP is set up once (at the first step after initialization) and each step
    only updates q, l, u and Ax (P is constant), warm-started from the previous
    solution.
    If more pairs than rows arrive, the closest are kept (status OVERLOADED,
    logged).

    Failures. If OSQP does not report "solved" (e.g. the barriers cannot all
    hold within the torque and joint limits: two obstacles pushing a link
    opposite ways, or one arriving faster than the torques can move the link
    away), a damped stop would leave the arm in the way of what is coming.
    Instead (``infeasible_fallback="relax_barriers"``) the step is solved
    lexicographically:

    1. a least-violation QP: min sum_i w_i t_i^2 (+ a tiny ||qdd||^2)
       subject to J_c qdd + t >= lower (normalized rows), the joint-limit and
       the torque rows, with w_i = exp(-g_i / L) (``barrier_relax_length``):
       a pair deeper in its SOI, nearer contact, gives way least. It is always
       feasible when the limits are, and t* is the least relaxation of the
       barriers the limits allow;
    2. the task QP again, with each barrier bound lowered by t*_i plus
       ``barrier_relax_tolerance`` plus 0.1 % of the bound (t* is only as
       accurate as the solver): the best tracking among the least-violating
       accelerations. If it fails too, the step uses the qdd of (1), which
       gives up tracking for that step (logged; the status is then RELAXED if
       no barrier needed relaxing).

    The status is BARRIERS_RELAXED when some t*_i exceeds the tolerance
    (logged at most once per simulated second, with the largest t* and the
    number of such steps since the last message); if (1) fails as
    well (the joint and torque limits contradict each other), or with
    ``infeasible_fallback="damped_stop"``, the status is SOLVER_FAILED, a
    warning is logged and a damped stop is applied: tau = -tau_g - K_d,stop v,
    clipped to the effort limits. The next step is warm-started from the last
    good solution. A non-finite input latches FAULT with the same damped stop
    (about the last finite configuration). The controller never raises in a
    step and never outputs NaN.

    Contexts. What the control law depends on (the posture reference, the
    barrier rows' finite-difference memory, the hold configuration) is
    discrete state, so each context has its own. The OSQP problems and their
    warm start, and the diagnostics (``last_step``, ``relaxed_steps``, the
    solve and step times), belong to the system: with two contexts stepped in
    turn, each solve starts from the other's last iterate (same solutions,
    to OSQP's tolerance; other iteration counts) and the diagnostics mix.

    Status priority: FAULT, SOLVER_FAILED, BARRIERS_RELAXED, OVERLOADED,
    RELAXED, OK; the second entry of ``status`` is the number of pairs the
    constraint system reported.

    .. pydrake_system::

        name: QpObstacleController
        input_ports:
        - state
        - ee_reference
        - active_constraints
        - chain_kinematics (unused)
        output_ports:
        - actuation
        - status

    Input ports:
        state: the arm's [q; v] (2n) in the plant's per-instance order.
        ee_reference: [X_d; dX_d; ddX_d] (9), see MinimumJerkTrajectorySource.
        active_constraints: (abstract) ActiveConstraints from an
            ObstacleConstraintSystem with an influence distance; leave
            unconnected for no obstacles.
        chain_kinematics: declared by every ArmController; this controller
            takes its kinematics from its plant model and ignores it.

    Output ports:
        actuation: joint torques (n), in the order of the plant's actuation
            input port for the arm's model instance.
        status: [code, count], code a ControllerStatus.
    """

    def __init__(self, arm: ArmKinematics, config: QpControllerConfig | None = None):
        """
        Args:
            arm: the chain and the dynamic model the controller uses. Its plant
                may be the simulated plant itself or a separate model of the
                same arm (same joints and state order), e.g. without a payload.
            config: settings; the defaults if None.

        After each step, :attr:`last_step` (a :class:`QpStep`) holds what the
        step computed, for diagnostics and tests.
        """
        super().__init__()
        config = config or QpControllerConfig()
        n, m = arm.num_joints, TASK_DIMENSION
        _check_config(config, n)
        self._arm, self._config = arm, config
        self._n, self._m = n, m
        self._K = int(config.max_obstacle_rows)
        self._dt = float(config.period)
        plant = arm.plant
        self._plant = plant
        self._instance = arm.model_instance
        self._context = plant.CreateDefaultContext()
        self._world = plant.world_frame()
        self._tip = arm.tip_frame
        self._origin = np.zeros((3, 1))
        self._plant_v = np.array([j.velocity_start() for j in arm.joints])
        # The chain's velocities are usually one block of the plant's in chain
        # order: then the per-step gathers are plain slices (views).
        start = int(self._plant_v[0])
        contiguous = np.array_equal(self._plant_v, np.arange(start, start + n))
        self._plant_take = slice(start, start + n) if contiguous else self._plant_v
        iv = self._plant_v
        self._mass_take = (self._plant_take,) * 2 if contiguous else np.ix_(iv, iv)
        self._q_index = arm.position_indices
        self._q_take, self._v_take = arm.state_selectors()  # per step
        self._actuation_index = arm.actuation_indices()

        # Limits and gains, chain order.
        effort = (
            arm.effort_limits()
            if config.effort_limits is None
            else np.broadcast_to(np.asarray(config.effort_limits, float), (n,)).copy()
        )
        self._effort = effort
        self._q_min = arm.lower_position_limits() + config.position_margin
        self._q_max = arm.upper_position_limits() - config.position_margin
        self._v_max = arm.velocity_limits() * config.velocity_scale
        # Per step, both sides of each bound in one (2, n) operation.
        self._q_limits = np.stack([self._q_max, self._q_min])
        self._v_limits = np.stack([self._v_max, -self._v_max])
        self._effort_limits = np.stack([-effort, effort])
        self._damping = (
            np.array([j.default_damping_vector()[0] for j in arm.joints])
            if config.model_joint_damping
            else np.zeros(n)
        )
        self._post_kp = np.broadcast_to(np.asarray(config.posture_kp, float), (n,)).copy()
        self._post_kd = np.broadcast_to(np.asarray(config.posture_kd, float), (n,)).copy()
        self._dt_damping = self._dt * np.diag(self._damping)
        stop_kd = hold_gains(arm)[1] if config.stop_kd is None else config.stop_kd
        self._stop_kd = np.broadcast_to(np.asarray(stop_kd, float), (n,)).copy()
        self._no_rows = np.zeros((0, n))
        self._no_rows.setflags(write=False)

        self._build_pattern()
        self._solver = None
        self._x_good = None
        self._y_good = None
        self._failing = 0
        self._warned: dict = {}  # key -> (time of the last warning, steps kept quiet)
        self._overloaded = False
        self._solve_ns: list[int] = []
        self._relaxed = 0
        self.last_step: QpStep | None = None

        # Discrete state (one vector, chain order).
        K = self._K
        sizes = {
            "torque": n,
            "status": 2,
            "hold_q": n,
            "posture_ref": n,
            "memory_time": 1,
            "memory_keys": K,
            "memory_jacobian": K * n,
            "memory_b": K,
        }
        # NaN posture reference: not set yet (the first step sets it to q).
        self._declare_packed_state(sizes, defaults={"posture_ref": np.nan})

        self._declare_inputs(n, m)
        state_ticket = self._declare_events(self._dt)
        self._actuation_port = self.DeclareVectorOutputPort(
            "actuation",
            BasicVector(n),
            self._packed_output("torque", self._actuation_index),
            prerequisites_of_calc=state_ticket,
        )
        self._status_port = self.DeclareVectorOutputPort(
            "status",
            BasicVector(2),
            self._packed_output("status"),
            prerequisites_of_calc=state_ticket,
        )

    # Ports and properties -----------------------------------------------
    def get_actuation_output_port(self):
        return self._actuation_port

    def get_status_output_port(self):
        return self._status_port

    @property
    def config(self) -> QpControllerConfig:
        return self._config

    @property
    def max_obstacle_rows(self) -> int:
        """Number of barrier rows of the QP."""
        return self._K

    def solve_times_us(self) -> np.ndarray:
        """Wall-clock duration of every OSQP ``solve()`` call so far [us]."""
        return np.asarray(self._solve_ns, dtype=float) / 1e3

    def relaxed_steps(self) -> int:
        """Number of steps whose task slack norm exceeded the relaxed tolerance."""
        return self._relaxed

    # QP structure --------------------------------------------------------
    def _build_pattern(self):
        """Constant (diagonal) P, and the fixed sparsity of A with its CSC value map."""
        n, m, K = self._n, self._m, self._K
        nx = n + m
        self._nx = nx
        self._row_task = slice(0, m)
        self._row_obs = slice(m, m + K)
        self._row_box = slice(m + K, m + K + n)
        self._row_tau = slice(m + K + n, m + K + 2 * n)
        self._rows = m + K + 2 * n
        mask = np.zeros((self._rows, nx), dtype=bool)
        mask[self._row_task, :n] = True
        mask[self._row_task, n:] = np.eye(m, dtype=bool)
        mask[self._row_obs, :n] = True
        mask[self._row_box, :n] = np.eye(n, dtype=bool)
        mask[self._row_tau, :n] = True
        # Column-major (CSC) order of the pattern's entries.
        cols, rows = np.nonzero(mask.T)
        self._A_rows, self._A_cols = rows, cols
        self._A_dense = np.zeros(mask.shape)
        self._A_dense[self._row_task, n:] = -np.eye(m)
        self._A_dense[self._row_box, :n] = np.eye(n)
        c = self._config
        self._P = sp.diags(
            np.concatenate(
                [
                    np.full(n, 2.0 * (c.posture_weight + c.regularization)),
                    np.full(m, 2.0 * c.slack_weight),
                ]
            ),
            format="csc",
        )
        self._l = np.zeros(self._rows)
        self._u = np.zeros(self._rows)
        self._q_cost = np.zeros(nx)

        # Least-violation QP of the fallback: z = [qdd (n), t (K)], rows = the
        # barrier (with +t), joint-limit and torque rows of the task QP.
        self._relax_rows = slice(m, self._rows)
        relax_mask = np.zeros((K + 2 * n, n + K), dtype=bool)
        relax_mask[:, :n] = mask[self._relax_rows, :n]
        relax_mask[:K, n:] = np.eye(K, dtype=bool)
        cols, rows = np.nonzero(relax_mask.T)
        self._R_rows, self._R_cols = rows, cols
        self._R_dense = np.zeros(relax_mask.shape)
        self._R_dense[:K, n:] = np.eye(K)
        self._R_P = sp.diags(np.concatenate([np.full(n, 2.0e-8), np.full(K, 2.0)]), format="csc")
        self._R_Px = self._R_P.data.copy()
        self._relax_solver = None

    def _osqp_settings(self, relaxation: bool = False) -> dict:
        """OSQP settings of the task QP, or of the fallback's relaxation QP.

        The relaxation runs only on failing steps, on badly scaled data (a
        violation can reach 1e3 m/s^2 on one row and 0 on the next): it gets
        OSQP's own (Ruiz) scaling and four times the iterations.
        """
        c = self._config
        settings = dict(
            warm_starting=True,
            polishing=False,
            verbose=False,
            eps_abs=c.eps_abs,
            eps_rel=c.eps_rel,
            max_iter=c.max_iter,
            check_termination=c.check_termination,
            adaptive_rho_interval=c.adaptive_rho_interval,
            rho=c.rho,
            scaling=c.scaling,
        )
        if relaxation:  # OSQP's default rho (0.1) and Ruiz scaling
            settings.update(max_iter=4 * c.max_iter, rho=0.1, scaling=10)
        return settings

    def _setup_solver(self):
        A_dense = self._A_dense.copy()
        # Placeholder values in unused barrier rows so that OSQP's scaling
        # treats them like the normalized rows they will hold.
        unused = ~np.isfinite(self._l[self._row_obs]) & ~np.isfinite(self._u[self._row_obs])
        obs = A_dense[self._row_obs]
        obs[unused, : self._n] = 1.0 / np.sqrt(self._n)
        A_dense[self._row_obs] = obs
        solver = OsqpProblem(
            self._P,
            self._q_cost.copy(),
            sp.csc_matrix(
                (A_dense[self._A_rows, self._A_cols], (self._A_rows, self._A_cols)),
                shape=A_dense.shape,
            ),
            self._l.copy(),
            self._u.copy(),
            **self._osqp_settings(),
        )
        # Setup used the placeholders; the real (zero) values go in now.
        solver.update(Ax=self._A_dense[self._A_rows, self._A_cols])
        self._solver = solver

    def _relax_barriers(self, g):
        """Step (1) of the fallback: the least barrier violation the limits allow.

        ``g`` holds the constraint values of the barrier rows in use. Returns
        (qdd, t) or None if that QP fails too.
        """
        n = self._n
        R = self._R_dense
        R[:, :n] = self._A_dense[self._relax_rows, :n]
        lo, hi = self._l[self._relax_rows], self._u[self._relax_rows]
        values = R[self._R_rows, self._R_cols]
        try:
            if self._relax_solver is None:
                solver = OsqpProblem(
                    self._R_P,
                    np.zeros(n + self._K),
                    sp.csc_matrix((values, (self._R_rows, self._R_cols)), shape=R.shape),
                    lo.copy(),
                    hi.copy(),
                    **self._osqp_settings(relaxation=True),
                )
                self._relax_solver = solver
            else:
                self._relax_solver.update(lower=lo, upper=hi, Ax=values)
            # Deeper pairs are nearer contact: they give way least.
            depth = np.clip(-g / self._config.barrier_relax_length, -7.0, 7.0)
            self._R_Px[n:] = 2.0
            self._R_Px[n : n + g.size] = 2.0 * np.exp(depth)
            self._relax_solver.update(Px=self._R_Px)
            status, _, z, _ = self._relax_solver.solve()
            ok = status == _SOLVED and np.isfinite(z).all()
        except Exception as error:  # a step must never raise
            _log.warning("OSQP raised %r in the barrier relaxation", error)
            self._relax_solver, ok = None, False
        if not ok:
            if self._relax_solver is not None:  # do not warm-start from diverged iterates
                self._relax_solver.warm_start(
                    x=np.zeros(n + self._K), y=np.zeros(self._R_dense.shape[0])
                )
            return None
        return z[:n], np.maximum(z[n:], 0.0)

    def _fallback(self, n, now, g):
        """Steps (1) and (2) of the fallback at time ``now``, barrier rows' values
        ``g``: (status, qdd, slack) or None.

        slack is None when step (2) failed and qdd is that of step (1).
        """
        relaxed = self._relax_barriers(g)
        if relaxed is None:
            return None
        qdd_relax, t = relaxed
        tolerance = self._config.barrier_relax_tolerance
        relaxing = bool(np.max(t, initial=0.0) > tolerance)
        obs = self._l[self._row_obs]
        kept = obs.copy()
        # t* is only as accurate as the solver, i.e. relative to the size of the
        # bound: lower each bound by that much more, or step (2) is left a
        # sliver OSQP cannot find.
        self._l[self._row_obs] = obs - t - (tolerance + _RELATIVE_RELAX_MARGIN * np.abs(obs))
        status, _, _, sol = self._solve(report=False)
        self._l[self._row_obs] = kept
        if status == ControllerStatus.OK:
            qdd, slack = sol[:n], sol[n:]
        else:
            qdd, slack = qdd_relax, None
            self._warn(
                "resolve",
                now,
                "the task QP failed again within the relaxed barriers: using the "
                "least-violation acceleration, tracking given up for the step",
            )
        if relaxing:
            self._warn(
                "relaxed",
                now,
                "the obstacle barriers cannot all hold within the joint and torque "
                "limits: relaxed by up to %.3g m/s^2 (BARRIERS_RELAXED)",
                float(t.max()),
            )
            return ControllerStatus.BARRIERS_RELAXED, qdd, slack
        return ControllerStatus.OK, qdd, slack

    # Events --------------------------------------------------------------
    def _initialize(self, context, discrete_state):
        x = np.zeros(self._state_size)
        state = self._state_port.Eval(context)
        q = state[self._q_index]
        x[self._slices["posture_ref"]] = self._posture_start(q)
        x[self._slices["hold_q"]] = np.where(np.isfinite(q), q, 0.0)
        x[self._slices["memory_time"]] = -np.inf
        self._solver = self._relax_solver = None
        self._x_good = self._y_good = None
        self._failing = 0
        self._warned = {}
        self._overloaded = False
        self._relaxed = 0
        # A first torque now, so that the plant's first step is not unactuated.
        self._advance(x, context.get_time(), *self._inputs(context))
        discrete_state.set_value(self._state_index, x)
        self._solve_ns.clear()
        self._step_times_ns.clear()
        self._relaxed = 0

    def _posture_start(self, q):
        """The posture reference a run starts from: the configured one, or q."""
        reference = self._config.posture_reference
        return np.where(np.isfinite(q), q, 0.0) if reference is None else reference

    def _inputs(self, context):
        active = self._active_constraints(context)
        return self._state_port.Eval(context), self._reference_port.Eval(context), active

    def _update(self, context, discrete_state):
        start = time.perf_counter_ns()
        x = self._mutable_packed_state(discrete_state)
        self._advance(x, context.get_time(), *self._inputs(context))
        self._step_times_ns.append(time.perf_counter_ns() - start)

    # The step ------------------------------------------------------------
    def _advance(self, x, t, state, reference, active):
        n, s = self._n, self._slices
        state = np.asarray(state, float)
        q, v = state[self._q_take], state[self._v_take]
        # int(): comparing a numpy float with an IntEnum costs microseconds.
        latched = int(x[s["status"]][0]) == ControllerStatus.FAULT
        if not latched and not _finite_inputs(state, reference, active):
            _log.error("non-finite input at the QP controller: damped stop (FAULT latched)")
            x[s["status"]][0] = ControllerStatus.FAULT
            latched = True
        if latched:
            q_hold = np.where(np.isfinite(q), q, x[s["hold_q"]])
            v_hold = np.where(np.isfinite(v), v, 0.0)
            torque = self._damped_stop(q_hold, v_hold)
            x[s["torque"]] = torque
            x[s["status"]][1] = active.count
            self._record(t, ControllerStatus.FAULT, 0, 0, np.zeros(n), np.zeros(3), torque)
            return
        x[s["hold_q"]] = q
        q_ref = x[s["posture_ref"]]
        if q_ref[0] != q_ref[0]:  # NaN: no initialization event ran
            q_ref[:] = self._posture_start(q)

        plant, ctx = self._plant, self._context
        plant.SetPositionsAndVelocities(ctx, self._instance, state)
        iv = self._plant_take
        M = plant.CalcMassMatrix(ctx)[self._mass_take]
        bias = plant.CalcBiasTerm(ctx)[iv] - plant.CalcGravityGeneralizedForces(ctx)[iv]
        J_e = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, self._tip, self._origin[:, 0], self._world, self._world
        )[:, iv]
        Jdv_e = plant.CalcBiasTranslationalAcceleration(
            ctx, JacobianWrtVariable.kV, self._tip, self._origin, self._world, self._world
        )[:, 0]
        X = plant.CalcPointsPositions(ctx, self._tip, self._origin, self._world)[:, 0]

        # Torque model: tau = A_tau qdd + h (implicit joint damping, as the plant).
        A_tau = M + self._dt_damping
        h = bias + self._damping * v

        c, m = self._config, self._m
        Xd, dXd, ddXd = reference[:m], reference[m : 2 * m], reference[2 * m :]
        a_task = ddXd + c.task_kd * (dXd - J_e @ v) + c.task_kp * (Xd - X)

        # Cost: P is constant; only the posture's linear term changes.
        a_post = self._post_kp * (q_ref - q) - self._post_kd * v
        self._q_cost[:n] = -2.0 * c.posture_weight * a_post

        A, lo, hi = self._A_dense, self._l, self._u
        # Task rows: J_e qdd - s = a_task - Jdot_e v.
        A[self._row_task, :n] = J_e
        lo[self._row_task] = hi[self._row_task] = a_task - Jdv_e

        # Barrier rows.
        rows = self._barrier_rows(x, t, v, active)
        J_c, lower, drift, g, g_dot, keep = rows
        k = J_c.shape[0]
        # The barrier block, written in place (the row ranges are slices).
        obs, lo_obs = A[self._row_obs, :n], lo[self._row_obs]
        if k:
            norms = np.sqrt(np.add.reduce(J_c * J_c, axis=1))
            usable = keep & (norms > _MIN_ROW_NORM)
            scale = np.where(usable, 1.0 / np.where(usable, norms, 1.0), 0.0)
            obs[:k] = J_c * scale[:, None]
            lo_obs[:k] = np.where(usable, lower * scale, -np.inf)
        obs[k:] = 0.0
        lo_obs[k:] = -np.inf
        hi[self._row_obs] = np.inf

        # Joint position and velocity bounds on qdd (rows: upper, lower).
        Tp, Tv = c.position_horizon, c.velocity_horizon
        position = (self._q_limits - q - v * Tp) * (2.0 / Tp**2)
        velocity = (self._v_limits - v) * (1.0 / Tv)
        hi_b = np.minimum(position[0], velocity[0])
        lo_b = np.maximum(position[1], velocity[1])
        bad = lo_b > hi_b  # then the position bound wins: it is the harder limit
        lo[self._row_box] = np.where(bad, position[1], lo_b)
        hi[self._row_box] = np.where(bad, position[0], hi_b)

        # Torque rows, normalized.
        tau_scale = 1.0 / np.sqrt(np.add.reduce(A_tau * A_tau, axis=1))
        A[self._row_tau, :n] = A_tau * tau_scale[:, None]
        torque_bounds = (self._effort_limits - h) * tau_scale
        lo[self._row_tau], hi[self._row_tau] = torque_bounds

        status, osqp_status, iterations, sol = self._solve()
        qdd, slack = sol[:n], sol[n:]
        if status != ControllerStatus.OK and c.infeasible_fallback == "relax_barriers":
            fallback = self._fallback(n, t, g)
            if fallback is not None:
                status, qdd, slack = fallback
                if slack is None:  # the task residual of the least-violation qdd
                    slack = A[self._row_task, :n] @ qdd - lo[self._row_task]
        if status == ControllerStatus.SOLVER_FAILED:
            self._warn("failed", t, "OSQP failed (%s): damped stop", _osqp_status_name(osqp_status))
            qdd, slack = np.zeros(n), np.zeros(m)
            torque = self._damped_stop(q, v, positions_set=True)
        else:  # OK, or BARRIERS_RELAXED by the fallback
            torque = np.minimum(np.maximum(A_tau @ qdd + h, -self._effort), self._effort)
            if status == ControllerStatus.OK:
                if math.sqrt(slack @ slack) > c.relaxed_tolerance:
                    status = ControllerStatus.RELAXED
                    self._relaxed += 1
                if active.overloaded or active.count > self._K:
                    status = ControllerStatus.OVERLOADED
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
        x[s["torque"]] = torque
        x[s["status"]] = (status, active.count)
        self._record(
            t,
            status,
            osqp_status,
            iterations,
            qdd,
            slack,
            torque,
            J_c,
            lower,
            drift,
            g,
            g_dot,
        )

    def _barrier_rows(self, x, t, v, active):
        """Barrier rows of the kept pairs, and the finite-difference memory update.

        Returns (J_c, lower, drift, g, g_dot, keep), chain-order columns; lower
        is the bound of J_c qdd (before normalization).
        """
        n, K, s = self._n, self._K, self._slices
        k = min(active.g.shape[0], K)
        J_c = np.asarray(active.jacobian[:k], float)
        g = np.asarray(active.g[:k], float)
        g_dot = -np.asarray(active.error_rate[:k], float)
        keys = pair_keys(active.links[:k], active.obstacle_ids[:k])
        b = J_c @ v - g_dot
        prev_keys = x[s["memory_keys"]]
        prev_J = x[s["memory_jacobian"]].reshape(K, n)
        prev_b = x[s["memory_b"]]
        dt = t - x[s["memory_time"]][0]
        drift = np.zeros(k)
        if k and 0.0 < dt <= 2.0 * self._dt:
            match = keys[:, None] == prev_keys[None, :]
            found = match.any(axis=1)
            j = match.argmax(axis=1)
            fd = ((J_c - prev_J[j]) @ v - (b - prev_b[j])) / dt
            drift = np.where(found, fd, 0.0)
        lower = -self._config.barrier_k1 * g_dot - self._config.barrier_k0 * g - drift
        keep = np.isfinite(lower)
        # Memory for the next step (only when time moved on).
        if not dt == 0.0:  # in place: prev_* are views of this memory, read above
            x[s["memory_time"]] = t
            prev_keys[:k], prev_J[:k], prev_b[:k] = keys, J_c, b
            prev_keys[k:], prev_J[k:], prev_b[k:] = 0.0, 0.0, 0.0
        return J_c, lower, drift, g, g_dot, keep

    def _solve(self, report=True):
        """Runs OSQP on the current data: (status, osqp status, iterations, x).

        ``report=False`` (the fallback's re-solve) neither logs a failure nor
        counts it.
        """
        try:
            if self._solver is None:
                self._setup_solver()
            else:
                self._solver.update(
                    q=self._q_cost,
                    lower=self._l,
                    upper=self._u,
                    Ax=self._A_dense[self._A_rows, self._A_cols],
                )
            start = time.perf_counter_ns()
            osqp_status, iterations, sol, dual = self._solver.solve()
            if report:  # the fallback's re-solves are not the step's solve time
                self._solve_ns.append(time.perf_counter_ns() - start)
            ok = osqp_status == _SOLVED and math.isfinite(sol.sum())
        except Exception as error:  # a step must never raise
            _log.warning("OSQP raised %r", error)
            self._solver = None
            osqp_status, iterations, sol, ok = 0, 0, np.zeros(self._nx), False
        if ok:
            if self._failing and report:
                _log.info("task QP solved again after %d steps it failed", self._failing)
                self._failing = 0
            self._x_good = sol
            self._y_good = dual
            return ControllerStatus.OK, osqp_status, iterations, sol
        if report:
            self._failing += 1
        if self._solver is not None and self._x_good is not None:
            self._solver.warm_start(x=self._x_good, y=self._y_good)
        return ControllerStatus.SOLVER_FAILED, osqp_status, iterations, sol

    def _warn(self, key, t, message, *args):
        """A warning at most once per simulated second per ``key``.

        A solver failing on and off (every other step while a barrier is
        infeasible) would otherwise log a line per step.
        """
        last, quiet = self._warned.get(key, (-np.inf, 0))
        if t - last >= 1.0:
            suffix = f" ({quiet} more such steps since the last message)" if quiet else ""
            _log.warning(message + suffix, *args)
            self._warned[key] = (t, 0)
        else:
            self._warned[key] = (last, quiet + 1)

    def _damped_stop(self, q, v, positions_set=False):
        """Gravity compensation minus joint damping, clipped to the effort limits."""
        plant, ctx = self._plant, self._context
        if not positions_set:
            positions = np.zeros(self._n)
            positions[self._q_index] = q
            plant.SetPositions(ctx, self._instance, positions)
        gravity = plant.CalcGravityGeneralizedForces(ctx)[self._plant_v]
        torque = -gravity - self._stop_kd * v
        torque = np.where(np.isfinite(torque), torque, 0.0)
        return np.clip(torque, -self._effort, self._effort)

    def _record(
        self,
        t,
        status,
        osqp_status,
        iterations,
        qdd,
        slack,
        torque,
        J_c=None,
        lower=None,
        drift=None,
        g=None,
        g_dot=None,
    ):
        empty = _EMPTY
        self.last_step = QpStep(
            float(t),
            int(status),
            osqp_status,
            iterations,
            qdd,
            slack,
            torque,
            self._no_rows if J_c is None else J_c,
            empty if lower is None else lower,
            empty if drift is None else drift,
            empty if g is None else g,
            empty if g_dot is None else g_dot,
        )


def _osqp_status_name(value: int) -> str:
    known = osqp.SolverStatus._value2member_map_
    return osqp.SolverStatus(value).name if value in known else str(value)


def _finite_inputs(state, reference, active) -> bool:
    return all_finite(state, reference, active.g, active.error_rate, active.jacobian)


def _check_config(c: QpControllerConfig, n: int) -> None:
    def positive(name):
        value = getattr(c, name)
        if not (np.isfinite(value) and value > 0):
            raise InvalidInputError(f"{name} must be a finite number > 0; got {value!r}")

    for name in ("period", "slack_weight", "position_horizon", "velocity_horizon"):
        positive(name)
    for name in (
        "task_kp",
        "task_kd",
        "posture_weight",
        "regularization",
        "barrier_k0",
        "barrier_k1",
        "influence_distance",
        "position_margin",
    ):
        value = getattr(c, name)
        if not (np.isfinite(value) and value >= 0):
            raise InvalidInputError(f"{name} must be a finite number >= 0; got {value!r}")
    if c.infeasible_fallback not in ("relax_barriers", "damped_stop"):
        raise InvalidInputError(
            "infeasible_fallback must be 'relax_barriers' or 'damped_stop'; "
            f"got {c.infeasible_fallback!r}"
        )
    if not (np.isfinite(c.barrier_relax_length) and c.barrier_relax_length > 0):
        raise InvalidInputError(
            f"barrier_relax_length must be a finite number > 0; got {c.barrier_relax_length!r}"
        )
    if not (np.isfinite(c.barrier_relax_tolerance) and c.barrier_relax_tolerance >= 0):
        raise InvalidInputError(
            "barrier_relax_tolerance must be a finite number >= 0; "
            f"got {c.barrier_relax_tolerance!r}"
        )
    if not 0 < c.velocity_scale <= 1:
        raise InvalidInputError(f"velocity_scale must be in (0, 1]; got {c.velocity_scale}")
    if int(c.max_obstacle_rows) != c.max_obstacle_rows or c.max_obstacle_rows < 0:
        raise InvalidInputError(
            f"max_obstacle_rows must be an integer >= 0; got {c.max_obstacle_rows!r}"
        )
    for name in ("posture_kp", "posture_kd", "stop_kd", "effort_limits", "posture_reference"):
        value = getattr(c, name)
        if value is None:
            continue
        array = np.asarray(value, float)
        if array.ndim > 1 or (array.ndim == 1 and array.size != n):
            raise InvalidInputError(f"{name} must be a scalar or {n} values; got {value!r}")
        if not np.isfinite(array).all():
            raise InvalidInputError(f"{name} must be finite; got {value!r}")
        if name == "effort_limits" and np.any(array <= 0):
            raise InvalidInputError(f"effort_limits must be > 0; got {value!r}")
