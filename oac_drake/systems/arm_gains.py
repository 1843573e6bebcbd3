"""Controller gains derived from an arm's own inertia, gravity and effort limits.

Every function here reads the arm's plant (mass matrix, gravity forces,
Jacobians) at a few configurations near the arm's home pose, once, at
construction; nothing is used on a per-step path. The reasoning behind each
rule is in docs/robots.md ("Gains derived from the arm").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.core.validation import mass_matrix_problem
from oac_drake.errors import InvalidModelError
from oac_drake.model.arm import ArmKinematics

#: Configurations sampled (the home pose and perturbations of it), their
#: spread about the home pose [rad or m], and the seed of the perturbations.
SAMPLES = 6
SAMPLE_SPREAD = 0.15
SAMPLE_SEED = 0
#: Posture error [rad] at which a posture row alone may use the joint's effort
#: left after gravity.
POSTURE_ERROR_AT_LIMIT = 0.05
#: Bandwidth and stiffness floor of the joint-space hold [rad/s, N m/rad].
HOLD_BANDWIDTH = 10.0
HOLD_KP_FLOOR = 5.0
#: Geometric mean of the task mass eigenvalues of the shipped arm at its
#: demo pose [kg]: its task and constraint gains were tuned for this mass,
#: and another arm's are scaled by the ratio of its own
#: (tests/test_arm_gains.py measures it again).
SHIPPED_TASK_MASS = 1.93
#: Task error [m] at which the task rows alone may drive a joint to its limit.
TASK_ERROR_AT_LIMIT = 0.005
#: Joint error [rad] at which a joint tracker alone may use half the effort.
TRACKING_ERROR_AT_HALF_EFFORT = 0.05
#: The joint trackers' acceleration gain where effort does not bound it [1/s^2].
TRACKING_KP_MAX = 900.0


class ArmSample(NamedTuple):
    """The arm's dynamics at one configuration, chain order.

    Attributes:
        q: the configuration.
        mass: (n, n) mass matrix M.
        gravity: (n,) generalized gravity forces.
        gravity_stiffness: (n, n) G = d(gravity forces)/dq; a positive n^T G n
            pushes a motion along n further.
        task_jacobian: (3, n) J_e of the tip position.
    """

    q: np.ndarray
    mass: np.ndarray
    gravity: np.ndarray
    gravity_stiffness: np.ndarray
    task_jacobian: np.ndarray


def sample_arm(
    arm: ArmKinematics,
    samples: int = SAMPLES,
    spread: float = SAMPLE_SPREAD,
    seed: int = SAMPLE_SEED,
) -> list[ArmSample]:
    """The home pose and ``samples - 1`` perturbations of it within the limits.

    The perturbations are uniform within +-``spread`` [rad or m] of the home
    pose (``seed`` draws them), clipped to the limits. G is a central
    difference of the gravity forces (step 1e-6), exact to about 1e-9
    relative for these smooth functions.

    Raises:
        InvalidModelError: the mass matrix is not positive-definite.
    """
    plant, n = arm.plant, arm.num_joints
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    home = np.clip(arm.home_positions(), lower, upper)
    offsets = np.random.default_rng(seed).uniform(-spread, spread, (samples - 1, n))
    configurations = np.clip(np.vstack([home, home + offsets]), lower, upper)
    columns = _velocity_columns(arm)
    context = plant.CreateDefaultContext()

    def gravity(q):
        return chain_gravity(arm, context, q)

    result = []
    step = 1e-6
    for q in configurations:
        stiffness = np.empty((n, n))
        for j in range(n):
            dq = np.zeros(n)
            dq[j] = step
            stiffness[:, j] = (gravity(q + dq) - gravity(q - dq)) / (2.0 * step)
        gravity_q = gravity(q)  # leaves the context at q
        mass = plant.CalcMassMatrix(context)[np.ix_(columns, columns)]
        _check_positive_definite(arm, mass)
        points, axes = arm.chain_points(context)
        jacobian = np.cross(axes, points[-1] - points[:-1]).T
        jacobian[:, arm.prismatic] = axes[arm.prismatic].T
        result.append(ArmSample(q, mass, gravity_q, stiffness, jacobian))
    return result


def chain_gravity(arm: ArmKinematics, context, q: np.ndarray) -> np.ndarray:
    """The generalized gravity forces on the arm's joints at ``q``, both in chain order.

    Sets the arm's positions in ``context`` (a context of ``arm.plant``) to ``q``.
    """
    plant = arm.plant
    positions = plant.GetPositions(context, arm.model_instance)
    positions[arm.position_indices] = q
    plant.SetPositions(context, arm.model_instance, positions)
    return plant.CalcGravityGeneralizedForces(context)[_velocity_columns(arm)]


def _velocity_columns(arm: ArmKinematics) -> np.ndarray:
    """The arm's joints' columns in the plant's velocity vector, chain order."""
    return np.array([joint.velocity_start() for joint in arm.joints])


def task_mass(samples: list[ArmSample]) -> tuple[float, float]:
    """(typical, smallest) task mass of the tip [kg] over the samples.

    The task mass is Lambda = (J_e M^{-1} J_e^T)^{-1}, the inertia the task
    rows push at the tip; typical is the median of its eigenvalues'
    geometric mean, smallest the least eigenvalue seen. Singular samples are
    skipped.
    """
    typical, smallest = [], np.inf
    for sample in samples:
        inverse = sample.task_jacobian @ np.linalg.solve(sample.mass, sample.task_jacobian.T)
        mobility = np.linalg.eigvalsh(inverse)
        if mobility.min() <= 1e-9 * mobility.max():  # a singular pose: no task mass
            continue
        eigenvalues = 1.0 / mobility
        typical.append(float(np.exp(np.mean(np.log(eigenvalues)))))
        smallest = min(smallest, float(eigenvalues.min()))
    if not typical:  # every sample singular: the shipped arm's mass, unscaled
        return SHIPPED_TASK_MASS, SHIPPED_TASK_MASS
    return float(np.median(typical)), smallest


class RowScale(NamedTuple):
    """Factors applied to the shipped arm's tuned task and constraint gains.

    Attributes:
        stiffness: multiplies kp0 and the adaptation rates (force per error).
        damping: multiplies kv0.
    """

    stiffness: float
    damping: float


def task_row_scale(
    arm: ArmKinematics,
    period: float,
    shipped_kp0: float,
    shipped_kv0: float,
    samples: list[ArmSample] | None = None,
) -> RowScale:
    """How the shipped arm's task and constraint gains scale to ``arm``.

    The tuned gains are a bandwidth on the shipped arm's task mass
    (:data:`SHIPPED_TASK_MASS`): the same bandwidth on another arm needs the
    gains times the ratio s of its task mass (:func:`task_mass`) to that.
    Two bounds then apply. The effort: a task error of
    :data:`TASK_ERROR_AT_LIMIT` times the stiffness, through the lever
    |J_e column j| of each joint, stays within joint j's effort limit (over
    the samples), which lowers s where the arm's actuators are weak for its
    size (``shipped_kp0`` is the stiffness that is scaled). The discrete
    bounds of a PD whose torque is held over the period, on the smallest
    task mass m: kv0 at most m / period (half the bound 2 m / period) and
    kp0 at most kv0 / period (half the bound 2 kv0 / period; docs/robots.md).
    """
    samples = samples or sample_arm(arm)
    typical, smallest = task_mass(samples)
    scale = typical / SHIPPED_TASK_MASS
    lever = np.max([np.linalg.norm(s.task_jacobian, axis=0) for s in samples], axis=0)
    effort = arm.effort_limits()
    with np.errstate(divide="ignore"):
        allowed = np.where(lever > 1e-9, effort / (lever * TASK_ERROR_AT_LIMIT), np.inf)
    scale = min(scale, float(allowed.min()) / shipped_kp0)
    damping = min(scale, smallest / period / shipped_kv0)
    stiffness = min(scale, damping * shipped_kv0 / (period * shipped_kp0))
    return RowScale(stiffness, damping)


def derived_hold_gains(
    arm: ArmKinematics, period: float, samples: list[ArmSample] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per joint of a joint-space hold or stop, from the arm.

    kp_j = max(floor, w^2 M_jj + 2 G_jj) with w = :data:`HOLD_BANDWIDTH` and
    G_jj the gravity stiffness on the joint (the worst over the samples, 0
    where gravity restores), so gravity cannot tip a held joint; kd_j =
    2 sqrt(kp_j M_jj), critical, at most M_jj / period (half the discrete
    bound of an explicit 1-step damper on the joint's own inertia).
    """
    samples = samples or sample_arm(arm)
    own = np.min([np.diag(s.mass) for s in samples], axis=0)
    typical = np.median([np.diag(s.mass) for s in samples], axis=0)
    stiffness = np.max([np.maximum(np.diag(s.gravity_stiffness), 0.0) for s in samples], axis=0)
    kp = np.maximum(HOLD_KP_FLOOR, HOLD_BANDWIDTH**2 * typical + 2.0 * stiffness)
    kd = np.minimum(2.0 * np.sqrt(kp * typical), own / period)
    return kp, kd


def derived_tracking_kp(arm: ArmKinematics, samples: list[ArmSample] | None = None) -> np.ndarray:
    """Acceleration gains [1/s^2] of a joint tracker (inverse dynamics with a PD acceleration).

    The tracker's torque for a joint error e is about M_jj kp e: kp_j is
    :data:`TRACKING_KP_MAX` unless an error of
    :data:`TRACKING_ERROR_AT_HALF_EFFORT` would then take more than half of
    joint j's effort limit (the largest M_jj over the samples).
    """
    samples = samples or sample_arm(arm)
    inertia = np.max([np.diag(s.mass) for s in samples], axis=0)
    allowed = 0.5 * arm.effort_limits() / (inertia * TRACKING_ERROR_AT_HALF_EFFORT)
    return np.minimum(TRACKING_KP_MAX, allowed)


def _check_positive_definite(arm: ArmKinematics, mass: np.ndarray) -> None:
    """Refuses a mass matrix no gain can be derived from (massless links)."""
    problem = mass_matrix_problem(mass)
    if problem is not None:
        raise InvalidModelError(
            f"the mass matrix of {arm.model_source or 'the arm'} {problem}: no gains can be "
            "derived from it; every moving link needs a mass and moments of inertia"
        )


def rotation_jacobian(arm: ArmKinematics, q: np.ndarray) -> np.ndarray:
    """J_w (3, n): the world joint axes, zero for prismatic joints."""
    _, axes = arm.forward.chain_points(np.asarray(q, float))
    jacobian = axes.T.copy()
    jacobian[:, arm.prismatic] = 0.0
    return jacobian


class TrackerGains(NamedTuple):
    """Task and posture gains of the model-based and velocity-level trackers.

    Attributes:
        task_kp: task acceleration stiffness [1/s^2] (qp, khatib).
        task_kd: task acceleration damping [1/s] (qp, khatib).
        posture_kp: (n,) posture acceleration stiffness [1/s^2] (qp, khatib).
        posture_kd: (n,) posture acceleration damping [1/s] (qp, khatib).
        task_velocity_gain: end-effector position correction [1/s]
            (potential's ``task_gain``, diffik's ``position_gain``).
        centering_gain: joint centering towards the posture [1/s]
            (potential's ``centering_gain``, diffik's ``posture_gain``).
    """

    task_kp: float
    task_kd: float
    posture_kp: tuple[float, ...]
    posture_kd: tuple[float, ...]
    task_velocity_gain: float
    centering_gain: float


#: Outer (velocity-level) loop bandwidth over the inner loop's: the shipped
#: arm's 20 1/s on its sqrt(900) = 30 rad/s task loop.
OUTER_LOOP_RATIO = 2.0 / 3.0


def derived_tracker_gains(
    arm: ArmKinematics,
    shipped: TrackerGains,
    samples: list[ArmSample] | None = None,
) -> TrackerGains:
    """The trackers' gains for ``arm``: the shipped arm's bandwidths, bounded by its actuators.

    These are acceleration gains (the QP and khatib controllers multiply them
    by the arm's own inertia), so the shipped arm's bandwidths carry over to
    any arm as long as its actuators can deliver them:

    - task: kp_t = min(shipped kp_t, min_j (tau_j - |g_j|) / (|J_e,j| Lambda_max
      e_t)), with e_t = :data:`TASK_ERROR_AT_LIMIT`, Lambda_max the largest
      task-mass eigenvalue, |J_e,j| joint j's lever to the tip and g_j its
      gravity load (the worst over the samples): a task error e_t alone
      needs at most the effort gravity leaves; kd_t = 2 sqrt(kp_t), critical
      (the shipped 900 and 60 are);
    - posture, per joint: kp_j = min(shipped kp_p, (tau_j - |g_j|) / (2 M_jj
      e_p)), with e_p = :data:`POSTURE_ERROR_AT_LIMIT` and M_jj the largest
      over the samples: a posture error e_p takes at most half the effort left;
      kd_j = 2 sqrt(kp_j);
    - the velocity-level trackers (potential, diffik) close an outer loop on
      top of a joint tracker: their task gain is :data:`OUTER_LOOP_RATIO`
      times the task bandwidth sqrt(kp_t), their centering gain that ratio
      times the slowest posture bandwidth, each at most the shipped value.

    Args:
        arm: the arm.
        shipped: the shipped arm's gains, the bandwidths aimed at.
        samples: :func:`sample_arm` of the arm, computed if None.
    """
    samples = samples or sample_arm(arm)
    effort = arm.effort_limits()
    gravity = np.max([np.abs(s.gravity) for s in samples], axis=0)
    spare = np.maximum(effort - gravity, 0.0)
    lever = np.max([np.linalg.norm(s.task_jacobian, axis=0) for s in samples], axis=0)
    heaviest = _heaviest_task_mass(samples)
    with np.errstate(divide="ignore", invalid="ignore"):
        task_bound = np.where(
            lever > 1e-9, spare / (lever * heaviest * TASK_ERROR_AT_LIMIT), np.inf
        )
        inertia = np.max([np.diag(s.mass) for s in samples], axis=0)
        posture_bound = spare / (2.0 * inertia * POSTURE_ERROR_AT_LIMIT)
    task_kp = float(min(shipped.task_kp, task_bound.min()))
    posture_kp = np.minimum(np.asarray(shipped.posture_kp, float), posture_bound)
    return TrackerGains(
        task_kp=task_kp,
        task_kd=2.0 * float(np.sqrt(task_kp)),
        posture_kp=tuple(float(v) for v in posture_kp),
        posture_kd=tuple(2.0 * float(np.sqrt(v)) for v in posture_kp),
        task_velocity_gain=float(
            min(shipped.task_velocity_gain, OUTER_LOOP_RATIO * np.sqrt(task_kp))
        ),
        centering_gain=min(
            shipped.centering_gain, OUTER_LOOP_RATIO * float(np.sqrt(posture_kp.min()))
        ),
    )


def _heaviest_task_mass(samples: list[ArmSample]) -> float:
    """The largest task-mass eigenvalue over the samples [kg], singular ones skipped."""
    heaviest = 0.0
    for sample in samples:
        J = sample.task_jacobian
        mobility = np.linalg.eigvalsh(J @ np.linalg.solve(sample.mass, J.T))
        if mobility.min() > 1e-9 * mobility.max():
            heaviest = max(heaviest, float(1.0 / mobility.min()))
    return heaviest if heaviest > 0.0 else SHIPPED_TASK_MASS
