"""Metrics of a run, computed from logs of the plant the same way for every controller."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from oac_drake.core.active_set import select_active
from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.evaluation import CompiledEvaluator
from oac_drake.core.compiled.replay_sets import PackedObstacleSets
from oac_drake.core.compiled.segment_evaluation import CompiledSegmentEvaluator
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.critical_points import critical_points_unchecked, segment_critical_points
from oac_drake.core.link_segments import nearest_per_link, world_segments
from oac_drake.core.obstacles import ObstacleSet, nearest_per_shape
from oac_drake.core.rotations import rotation_matrix, rotation_vector
from oac_drake.errors import InvalidInputError
from oac_drake.measured_clearance import RunClearance
from oac_drake.model.arm import ArmKinematics
from oac_drake.torque_oscillation import TorqueOscillation, oscillating_seconds, torque_oscillations

#: Keys of the metrics dictionary, in report order.
METRIC_KEYS = (
    "status",
    "max_soi_penetration_m",
    "min_clearance_m",
    "collisions",
    "ee_rms_error_m",
    "ee_max_error_m",
    "ee_final_error_m",
    "ee_rot_rms_error_rad",
    "ee_rot_final_error_rad",
    "min_joint_limit_margin_rad",
    "max_joint_speed_ratio",
    "min_self_clearance_m",
    "max_active_constraints",
    "kinetic_energy_integral_J_s",
    "torque_effort_N2m2s",
    "saturated_steps_fraction",
    "torque_rate_p99_Nm_per_s",
    "torque_rate_max_Nm_per_s",
    "torque_oscillation_s",
    "active_set_changes",
    "ee_rms_jerk_m_per_s3",
    "controller_step_us_median",
    "controller_step_us_p99",
    "controller_step_us_max",
    "steps_over_period",
    "real_time_factor",
)

#: Keys whose values are wall-clock measurements: they differ from run to run
#: (and machine to machine); every other key is a deterministic result.
TIMING_KEYS = frozenset(
    {
        "controller_step_us_median",
        "controller_step_us_p99",
        "controller_step_us_max",
        "steps_over_period",
        "real_time_factor",
        "solver_us_median",
        "solver_us_p99",
    }
)


@dataclass
class TimeSeries:
    """Per-sample signals of a run (rows are samples)."""

    times: np.ndarray
    soi_clearance: np.ndarray  # (T,) min over pairs of g = d_c - r_link - r_o
    physical_clearance: np.ndarray  # (T,) min over obstacles of signed distance
    ee_error: np.ndarray  # (T,) |X_d - X|
    ee_position: np.ndarray  # (T, 3) X
    torques: np.ndarray  # (T, n)
    kinetic_energy: np.ndarray  # (T,)
    active_count: np.ndarray  # (T,)
    saturated: np.ndarray | None = None  # (T,) any logged torque at its effort limit
    joint_limit_margin: np.ndarray | None = None  # (T,) min over joints of the distance to a limit
    self_clearance: np.ndarray | None = None  # (T,) min signed distance of non-adjacent links
    rotation_error: np.ndarray | None = None  # (T,) |rotation vector of R_d R^T|, m = 6 only
    # Where the two clearances are SceneGraph's values (None: every sample);
    # elsewhere a lower bound above zero and above the series' minimum.
    physical_measured: np.ndarray | None = None
    self_measured: np.ndarray | None = None
    joint_speed_ratio: np.ndarray | None = None  # (T,) max over joints of |v_i| / v_max,i
    # Episodes of a joint torque ringing fast (torque_oscillation; None: not looked for).
    oscillations: list[TorqueOscillation] | None = None
    # (T, 2n) the arm's logged state [q; v], in the plant's order for its model
    # instance (ArmKinematics.position_indices and velocity_indices map it to
    # chain order); None: not kept.
    states: np.ndarray | None = None


def time_series(
    arm: ArmKinematics,
    logs: dict,
    obstacles_at: Callable[[float], ObstacleSet],
    max_rows: int,
    measured: RunClearance | None = None,
) -> TimeSeries:
    """Replays the logged plant state through the kinematics.

    Args:
        arm: the arm of the run.
        logs: sample_times and data of "state", "reference", "actuation",
            and of "clearance" and "self_clearance" when logged.
        obstacles_at: function t -> ObstacleSet.
        max_rows: r, for counting active constraints the way a controller would.
        measured: the clearances measured after the run, when not logged.

    The SOI penetration is measured on the link volumes the constraints use:
    the arm's capsules when it has them (g = d_c - r_link - r_o), else its
    chain's segments.
    """
    plant = arm.plant
    context = plant.CreateDefaultContext()
    times = logs["state"][0]
    states = logs["state"][1].T
    reference = logs["reference"][1].T
    ee_error = np.empty(times.size)
    ee_position = np.empty((times.size, 3))
    energy = np.empty(times.size)
    # A full-pose reference [X_d; dX_d; ddX_d] has 18 entries, a position one 9.
    rotation = np.empty(times.size) if reference.shape[1] == 18 else None
    last_body, tip_in_body = arm.bodies[-1], arm.tip_in_body
    for i, x in enumerate(states):
        plant.SetPositionsAndVelocities(context, arm.model_instance, x)
        # The tip as ArmKinematics.chain_points gives it, from the last body alone.
        pose = plant.EvalBodyPoseInWorld(context, last_body).GetAsMatrix34()
        ee_position[i] = pose[:, 3] + pose[:, :3] @ tip_in_body
        ee_error[i] = np.linalg.norm(reference[i, :3] - ee_position[i])
        if rotation is not None:
            R = arm.tip_frame.CalcRotationMatrixInWorld(context).matrix()
            rotation[i] = np.linalg.norm(rotation_vector(rotation_matrix(reference[i, 3:6]) @ R.T))
        energy[i] = plant.CalcKineticEnergy(context)
    replay = compiled_soi_replay if use_numba() else soi_replay
    soi, active = replay(arm, times, states, obstacles_at, max_rows)
    physical_measured = self_measured = None
    if "clearance" in logs:
        clearance = logs["clearance"][1]
        physical = clearance.min(axis=0) if clearance.shape[0] else np.full(times.size, np.inf)
        self_clearance = logs["self_clearance"][1][0] if "self_clearance" in logs else None
    elif measured is not None:
        physical, physical_measured = measured.physical, measured.physical_measured
        self_clearance, self_measured = measured.self_clearance, measured.self_measured
    else:
        raise InvalidInputError("time_series needs the clearance logs or the measured clearances")
    torques = logs["actuation"][1].T
    limits = arm.effort_limits()[np.argsort(arm.actuation_indices())]  # actuation order
    saturated = saturated_samples(torques, limits)
    return TimeSeries(
        times,
        soi,
        physical,
        ee_error,
        ee_position,
        torques,
        energy,
        active,
        saturated,
        joint_limit_margins(arm, states),
        self_clearance,
        rotation,
        physical_measured,
        self_measured,
        joint_speed_ratios(arm, states),
        torque_oscillations(times, torques, limits),
        states,
    )


def soi_replay(
    arm: ArmKinematics,
    times: np.ndarray,
    states: np.ndarray,
    obstacles_at: Callable[[float], ObstacleSet],
    max_rows: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the smallest g of any pair and the pairs inside their SOI (numpy).

    The reference for :func:`compiled_soi_replay`. The pairs are counted as a
    controller's constraint system counts them (a shape is one candidate per
    link; a pair at its link's far end is left to the next link), on the
    link volumes the constraints use: the arm's capsules when it has them,
    else its chain's segments.

    Args:
        arm: the arm of the run.
        times: (T,) sample times [s].
        states: (T, 2n) logged [q; v] in the plant's per-instance order.
        obstacles_at: function t -> ObstacleSet.
        max_rows: r, for the selection.

    Returns:
        (T,) smallest g [m] (+inf without obstacles) and (T,) active pair counts.
    """
    soi = np.full(times.size, np.inf)
    active = np.zeros(times.size, dtype=int)
    segments = arm.link_segments
    # Capsules do not join end to end: no pair is left to the next link.
    unclipped = np.full(0 if segments is None else segments.count, np.inf)
    if segments is not None and not segments.count:
        return soi, active  # no link volume: nothing to measure
    for i, (t, x) in enumerate(zip(times, states)):
        obstacles = obstacles_at(t)
        if not obstacles.count:
            continue
        q = x[arm.position_indices]
        if segments is not None:
            volumes = world_segments(segments, arm.forward.poses(q))
            critical = segment_critical_points(volumes.starts, volumes.ends, obstacles.centers)
            g = critical.distances - volumes.radius[:, None] - obstacles.soi_radii[None, :]
            lengths = unclipped
        else:
            points, _ = arm.forward.chain_points(q)
            critical = critical_points_unchecked(points, obstacles.centers)
            g = critical.distances - obstacles.soi_radii[None, :]
            lengths = critical.lengths
        soi[i] = g.min()
        # A shape is one candidate per link, as the constraint system counts it.
        candidates = nearest_per_shape(g, obstacles.shape_ids) if obstacles.grouped else g
        if segments is not None:
            candidates = nearest_per_link(candidates, volumes.links)
        active[i] = select_active(candidates, critical.alpha, lengths, max_rows).count
    return soi, active


def compiled_soi_replay(
    arm: ArmKinematics,
    times: np.ndarray,
    states: np.ndarray,
    obstacles_at: Callable[[float], ObstacleSet],
    max_rows: int,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`soi_replay` through the constraint system's numba evaluators, all samples in one call.

    The samples' obstacle sets are gathered first (fixed obstacles are one
    set for the whole run); the kernel then evaluates every sample as the
    per-step evaluator does.
    """
    n, segments = arm.num_joints, arm.link_segments
    prismatic = arm.prismatic if arm.prismatic.any() else None
    if segments is not None and not segments.count:  # no link volume: nothing to measure
        return np.full(times.size, np.inf), np.zeros(times.size, dtype=int)
    evaluator: CompiledEvaluator | CompiledSegmentEvaluator = (
        CompiledEvaluator(n, max_rows, "closest", prismatic)
        if segments is None
        else CompiledSegmentEvaluator(segments, n, max_rows, "closest", prismatic)
    )
    sets = PackedObstacleSets.of([obstacles_at(t) for t in times])
    q_all, v_all = states[:, arm.position_indices], states[:, n + arm.velocity_indices]
    # +inf and 0 where a sample has no obstacle, as the kernel leaves them.
    return evaluator.replay(CompiledChain(arm.forward).terms, q_all, v_all, sets)


def joint_limit_margins(arm: ArmKinematics, states: np.ndarray) -> np.ndarray:
    """(T,) the smallest distance of any joint to either of its limits, per sample [rad or m].

    Negative past a limit; +inf for an arm without finite limits.

    Args:
        arm: the arm of the run.
        states: (T, 2n) logged [q; v] in the plant's per-instance order.
    """
    q = states[:, arm.position_indices]
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    margins = np.minimum(q - lower, upper - q)
    return np.min(margins, axis=1, initial=np.inf)


def joint_speed_ratios(arm: ArmKinematics, states: np.ndarray) -> np.ndarray | None:
    """(T,) the largest |v_i| / v_max,i over the joints with a velocity limit, per sample.

    Above 1 a joint is past its velocity limit, where a real arm's drive
    faults. The limits are the model's upper velocity limits; joints without
    a finite positive one are left out, and an arm with none gives None.

    Args:
        arm: the arm of the run.
        states: (T, 2n) logged [q; v] in the plant's per-instance order.
    """
    limits = arm.velocity_limits()
    limited = np.isfinite(limits) & (limits > 0.0)
    if not limited.any():
        return None
    v = states[:, arm.num_joints + arm.velocity_indices[limited]]
    return np.max(np.abs(v) / limits[limited], axis=1, initial=0.0)


def _largest(values: np.ndarray | None) -> float | None:
    """The largest value of a series; None without one (or for an empty one)."""
    if values is None or not values.size:
        return None
    return float(values.max())


def _smallest(values: np.ndarray | None) -> float | None:
    """The smallest finite value of a series; None without one."""
    if values is None:
        return None
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


#: Relative tolerance of "at the limit": a torque clipped to its limit equals it
#: up to rounding.
SATURATION_TOLERANCE = 1e-9


def saturated_samples(torques: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """(T,) whether any joint's torque is at (or beyond) its effort limit.

    Args:
        torques: (T, n) logged actuation, in the actuation port's order.
        limits: (n,) effort limits in the same order (inf: no limit).
    """
    return np.any(np.abs(torques) >= limits * (1.0 - SATURATION_TOLERANCE), axis=1)


def torque_rates(times: np.ndarray, torques: np.ndarray) -> np.ndarray:
    """|dtau/dt| of every joint between consecutive samples [N m/s], shape (T-1, n).

    A step in a joint torque within one sample shows as a rate of the step
    over the sample period: what a drive's torque-rate monitor sees.
    """
    if times.size < 2:
        return np.zeros((0, torques.shape[1] if torques.ndim == 2 else 0))
    dt = np.diff(times)[:, None]
    return np.abs(np.diff(torques, axis=0)) / dt


def active_set_changes(active_count: np.ndarray) -> int:
    """Samples at which the number of active constraints differs from the last."""
    return int(np.count_nonzero(np.diff(active_count) != 0))


def rms_jerk(times: np.ndarray, positions: np.ndarray) -> float | None:
    """RMS of the third time derivative of ``positions`` (T, 3) [m/s^3].

    Third differences over uniformly spaced samples; None when the run has
    fewer than four samples or its samples are not uniformly spaced.
    """
    if times.size < 4:
        return None
    dt = np.diff(times)
    if not np.allclose(dt, dt[0], rtol=1e-6, atol=0.0) or dt[0] <= 0:
        return None
    jerk = np.diff(positions, n=3, axis=0) / dt[0] ** 3
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1))))


def summarize(
    series: TimeSeries,
    status: str,
    step_us: np.ndarray,
    real_time_factor: float,
    period: float | None = None,
) -> dict:
    """The metrics dictionary (keys :data:`METRIC_KEYS`).

    ``step_us`` holds the wall-clock duration of every control step [µs] and
    ``period`` the control period [s]: ``steps_over_period`` counts the steps
    that took longer than one period, the deadlines a controller running at
    that rate on this machine would have missed (None without a period).
    """
    dt = np.diff(series.times, prepend=series.times[0])
    finite_soi = series.soi_clearance[np.isfinite(series.soi_clearance)]
    penetration = float(max(0.0, -finite_soi.min())) if finite_soi.size else 0.0
    physical = series.physical_clearance
    # The largest joint rate of each sample interval: a step in any one joint
    # is what trips a drive, so the percentile is over time, not joints.
    rates = torque_rates(series.times, series.torques).max(axis=1, initial=0.0)
    return {
        "status": status,
        "max_soi_penetration_m": penetration,
        "min_clearance_m": float(physical.min()) if np.isfinite(physical).any() else None,
        "collisions": int(np.count_nonzero(physical < 0.0)),
        "ee_rms_error_m": float(np.sqrt(np.mean(series.ee_error**2))),
        "ee_max_error_m": float(series.ee_error.max()),
        "ee_final_error_m": float(series.ee_error[-1]),
        "ee_rot_rms_error_rad": (
            None
            if series.rotation_error is None
            else float(np.sqrt(np.mean(series.rotation_error**2)))
        ),
        "ee_rot_final_error_rad": (
            None if series.rotation_error is None else float(series.rotation_error[-1])
        ),
        "min_joint_limit_margin_rad": _smallest(series.joint_limit_margin),
        "max_joint_speed_ratio": _largest(series.joint_speed_ratio),
        "min_self_clearance_m": _smallest(series.self_clearance),
        "max_active_constraints": int(series.active_count.max()),
        "kinetic_energy_integral_J_s": float(np.sum(series.kinetic_energy * dt)),
        "torque_effort_N2m2s": float(np.sum(np.sum(series.torques**2, axis=1) * dt)),
        "saturated_steps_fraction": (
            float(np.mean(series.saturated))
            if series.saturated is not None and series.saturated.size
            else None
        ),
        "torque_rate_p99_Nm_per_s": float(np.percentile(rates, 99)) if rates.size else None,
        "torque_rate_max_Nm_per_s": float(rates.max()) if rates.size else None,
        "torque_oscillation_s": (
            None if series.oscillations is None else oscillating_seconds(series.oscillations)
        ),
        "active_set_changes": active_set_changes(series.active_count),
        "ee_rms_jerk_m_per_s3": rms_jerk(series.times, series.ee_position),
        "controller_step_us_median": float(np.median(step_us)) if step_us.size else None,
        "controller_step_us_p99": float(np.percentile(step_us, 99)) if step_us.size else None,
        "controller_step_us_max": float(step_us.max()) if step_us.size else None,
        "steps_over_period": (
            int(np.count_nonzero(step_us > 1e6 * period))
            if step_us.size and period is not None
            else None
        ),
        "real_time_factor": float(real_time_factor),
    }
