"""``oac-drake sweep``: randomized trials with injected faults, every controller."""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import numpy as np
import yaml

from oac_drake.analysis.sweep_summary import is_crash, summarize_sweep, summary_markdown
from oac_drake.core.link_segments import world_segments
from oac_drake.scenarios.scenario import ObstacleConfig, Scenario

_log = logging.getLogger(__name__)

#: The faults a trial can carry ("none" is the fault-free case).
FAULTS = (
    "none",
    "payload",
    "noise",
    "saturation",
    "delay",
    "appearing_obstacle",
    "fast_obstacle",
    "start_inside_soi",
)

#: The most trials a sweep may hold: each runs every controller for ~4 s of
#: simulated time, so 1000 trials of 4 controllers already take hours.
MAX_TRIALS = 1000

_NOMINAL = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
_LINK_RADIUS = 0.07  # the shipped arm's thickest capsule


def _point_on_arm(rng, chain, links: tuple[int, int] = (1, 5)) -> tuple[np.ndarray, ...]:
    """A random point on a link in ``links`` and a unit direction normal to it.

    By default links 2-5 (upper arm and forearm): the wrist links go where the
    end-effector task takes them, so an obstacle there could only be avoided
    by giving up the task.
    """
    link = int(rng.integers(*links))
    a, b = chain[link], chain[link + 1]
    point = a + rng.uniform(0.2, 0.8) * (b - a)
    axis = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    direction = rng.normal(size=3)
    direction -= axis * (direction @ axis)
    return point, direction / max(np.linalg.norm(direction), 1e-9), axis


def _segment_distance(points, a, b):
    """Distance from a point (3,) or points (N, 3) to the segment a-b."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[..., None] * ab), axis=-1)


def _clear_of(chain, center, radius, soi, margin, volumes=None) -> bool:
    """The SOI is clear of the links (by margin) and the sphere clear of the base.

    The links are the chain's segments, or ``volumes`` (the arm's capsules in
    the world, :class:`~oac_drake.core.link_segments.WorldSegments`) if given.
    """
    from oac_drake.core.critical_points import (
        critical_points_unchecked,
        segment_critical_points,
    )

    if volumes is None:
        d = critical_points_unchecked(chain, np.asarray(center)[None, :]).distances.min()
    else:
        critical = segment_critical_points(
            volumes.starts, volumes.ends, np.asarray(center)[None, :]
        )
        d = (critical.distances[:, 0] - volumes.radius).min()
    base = np.linalg.norm(np.asarray(center)[:2]) - 0.1 - radius  # base cylinder
    return d - soi > margin and (center[2] - radius > 0.2 or base > margin)


def random_scenario(trial: int, seed: int, fault: str, arm_model: str | None = None) -> Scenario:
    """Trial ``trial`` of the sweep seeded ``seed``, carrying ``fault``.

    ``arm_model`` is a registry arm's name (None: the shipped arm): the poses
    are drawn about its home pose, on its upper arm and forearm (the links
    between its second joint and its third-last one), and the base column
    runs up to its shoulder.

    The end effector moves between the end points of two random poses near a
    nominal elbow-bent pose; 1 to 6 obstacles are placed beside the upper arm
    and forearm along the joint-space interpolation between the two poses
    (where the arm would pass without avoidance), each SOI reaching 10-60 % of
    its radius past the link, clear of the start pose and of the end
    effector's straight path; 30 % of them fly by their point at 0.1-0.2 m/s.

    A drawn obstacle is kept only if the trial stays avoidable with it
    (:func:`_avoidable`): over the whole run its SOI keeps clear of the fixed
    base column, of the end effector's reference position at the same
    instant, and of every other obstacle's SOI by a gap the arm can use.
    A trial no controller could pass says nothing about any of them. Most
    draws fail these rules, so a trial that wanted many obstacles often ends
    with fewer (400 draws; then more until there is at least one).
    """
    from pydrake.multibody.plant import MultibodyPlant

    from oac_drake.model.arm import add_arm

    rng = np.random.default_rng([seed, trial])
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, arm_model)
    assert arm is not None
    n = arm.num_joints
    nominal = _NOMINAL if arm_model is None else arm.home_positions()
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    q_start = np.clip(nominal + rng.uniform(-0.35, 0.35, n), lower, upper)
    q_goal = np.clip(nominal + rng.uniform(-0.35, 0.35, n), lower, upper)
    links = (1, 5) if arm_model is None else (1, max(2, n - 2))
    goal = arm.chain_points_at(q_goal)[0][-1]
    move = float(rng.uniform(2.0, 3.0))
    delay = 0.3
    duration = delay + move + 0.7
    start_chain = arm.chain_points_at(q_start)[0]
    # An arm with capsules starts with them clear of every SOI, as the chain would.
    start_volumes = (
        None
        if arm.link_segments is None
        else world_segments(arm.link_segments, arm.forward.poses(q_start))
    )
    start_ee = start_chain[-1]
    obstacles: list[ObstacleConfig] = []
    times = np.linspace(0.0, duration, 201)  # ~20 ms apart: ~1 cm of relative motion
    tau = np.clip((times - delay) / move, 0.0, 1.0)
    ee_path = start_ee + (10 * tau**3 - 15 * tau**4 + 6 * tau**5)[:, None] * (goal - start_ee)
    wanted = int(rng.integers(1, 7))
    for attempt in range(2000):
        # 400 draws to reach the wanted count; then only until there is one.
        if len(obstacles) >= (wanted if attempt < 400 else 1):
            break
        s = float(rng.uniform(0.3, 0.9))
        chain = arm.chain_points_at((1 - s) * q_start + s * q_goal)[0]
        point, direction, axis = _point_on_arm(rng, chain, links)
        radius = float(rng.uniform(0.03, 0.06))
        soi = radius + _LINK_RADIUS + float(rng.uniform(0.03, 0.06))
        center = point + direction * soi * float(rng.uniform(0.4, 0.9))
        velocity = np.zeros(3)
        if rng.random() < 0.3:  # moving: flies by that point at 0.1-0.2 m/s
            speed = float(rng.uniform(0.1, 0.2))
            arrival = delay + s * move
            velocity = np.cross(axis, direction) * speed
            center = center - velocity * arrival
        if not _clear_of(start_chain, center, radius, soi, 0.02, start_volumes):
            continue
        if _segment_distance(center, start_ee, goal) < soi + 0.03:
            continue  # on the end effector's own path: not avoidable
        if not _avoidable(center, velocity, soi, times, ee_path, obstacles):
            continue
        obstacles.append(
            ObstacleConfig(
                center=center.tolist(), radius=radius, soi_radius=soi, velocity=velocity.tolist()
            )
        )
    changes: dict = {}
    if fault == "payload":
        changes["payload_mass"] = float(rng.uniform(0.0, 5.0))
    elif fault == "noise":
        changes.update(position_noise=0.002, velocity_noise=0.02, noise_seed=trial)
    elif fault == "saturation":
        changes["torque_saturation"] = True
    elif fault == "delay":
        changes["actuation_delay_steps"] = 1
    elif fault in ("appearing_obstacle", "fast_obstacle", "start_inside_soi"):
        start = (start_chain, start_volumes)
        obstacles.append(_fault_obstacle(rng, fault, arm, q_start, q_goal, delay, move, start))
    return Scenario(
        name=f"trial_{trial:04d}" if arm_model is None else f"trial_{arm_model}_{trial:04d}",
        description=f"sweep seed {seed}, trial {trial}, fault {fault}",
        arm_model=arm_model,
        initial_positions=q_start.tolist(),
        waypoints=[goal.tolist()],
        durations=[move],
        start_delay=delay,
        duration=duration,
        obstacles=obstacles,
        **changes,
    )


#: The arm's fixed column: base to shoulder joint [m]; no joint moves it aside.
_BASE_COLUMN = (np.zeros(3), np.array([0.0, 0.0, 0.36]))
#: Clearances [m] that keep a trial avoidable (see :func:`_avoidable`).
_BASE_GAP = 0.05  # SOI to the base column
_EE_GAP = 0.03  # SOI to the end effector's reference, which the task pins
_PAIR_GAP = 0.08  # SOI to SOI: a link squeezed between two SOIs has no way out


def _avoidable(center, velocity, soi, times, ee_path, others) -> bool:
    """An obstacle moving from ``center`` at ``velocity`` leaves the trial avoidable.

    Checked at ``times`` (the whole run): the SOI stays ``_BASE_GAP`` clear of
    the base column (which no joint can move), ``_EE_GAP`` clear of the end
    effector's reference position at the same instant (the task pins it, and
    the wrist around it), and ``_PAIR_GAP`` clear of every SOI in ``others``
    (an arm link caught between two SOIs closer than that is pushed both ways
    at once), unless both are static and overlap so deeply (one centre inside
    the other's SOI) that they leave no slot.
    """
    path = np.asarray(center)[None, :] + times[:, None] * np.asarray(velocity)[None, :]
    a, b = _BASE_COLUMN
    if np.min(_segment_distance(path, a, b)) < soi + _BASE_GAP:
        return False
    if np.min(np.linalg.norm(path - ee_path, axis=1)) < soi + _EE_GAP:
        return False
    for other in others:
        other_path = (
            np.asarray(other.center)[None, :] + times[:, None] * np.asarray(other.velocity)[None, :]
        )
        distance = np.linalg.norm(path - other_path, axis=1)
        if not np.any(velocity) and not np.any(other.velocity):
            # Two static SOIs that overlap deeply make one blob with no slot to be
            # caught in; a shallow overlap or a narrow gap is a slot.
            if distance[0] < max(soi, other.soi_radius):
                continue
        if np.min(distance - soi - other.soi_radius) < _PAIR_GAP:
            return False
    return True


def _fault_obstacle(rng, fault, arm, q_start, q_goal, delay, move, start) -> ObstacleConfig:
    """The obstacle a fault adds, drawn again until it is clear of the fixed base.

    ``start``: the start pose's chain points and link volumes (None: the
    chain, as thick as the shipped arm's thickest capsule). The obstacle
    inside an SOI at the start is drawn 2 cm clear of one link, and again
    until it is 1 cm clear of every link: across a bent joint it overlapped
    the next one, and the trial began in collision.
    """
    chain, volumes = start
    for _ in range(100):
        obstacle = _draw_fault_obstacle(rng, fault, arm, q_start, q_goal, delay, move)
        center, r = np.asarray(obstacle.center), obstacle.physical_radius
        thickness = _LINK_RADIUS if volumes is None else 0.0  # volumes carry their radii
        if fault == "start_inside_soi" and not _clear_of(
            chain, center, r, r + thickness, 0.01, volumes
        ):
            continue
        if center[2] - r > 0.2 or np.linalg.norm(center[:2]) > 0.1 + r:
            return obstacle
    return obstacle


def _draw_fault_obstacle(rng, fault, arm, q_start, q_goal, delay, move):
    radius = 0.04
    soi = radius + _LINK_RADIUS + 0.05
    if fault == "start_inside_soi":
        point, direction, _ = _point_on_arm(rng, arm.chain_points_at(q_start)[0])
        # Inside the SOI, with the physical sphere still clear of the capsule.
        center = point + direction * (radius + _LINK_RADIUS + 0.02)
        return ObstacleConfig(center=center.tolist(), radius=radius, soi_radius=soi)
    s = float(rng.uniform(0.3, 0.7))
    appear = delay + s * move
    chain = arm.chain_points_at((1 - s) * q_start + s * q_goal)[0]
    point, direction, _ = _point_on_arm(rng, chain)
    if fault == "appearing_obstacle":
        center = point + direction * (radius + _LINK_RADIUS + 0.03)
        return ObstacleConfig(
            center=center.tolist(), radius=radius, soi_radius=soi, appear_time=appear
        )
    # fast_obstacle: 0.5 m/s straight at that point, passing through by the end.
    speed = 0.5
    velocity = -direction * speed
    center = point - velocity * appear
    passing = dict(velocity=velocity.tolist(), vanish_time=appear + 0.6)
    return ObstacleConfig(center=center.tolist(), radius=radius, soi_radius=soi, **passing)


#: The files a sweep writes into its folder besides the trials.
RESULT_FILES = ("trials.json", "trials.csv", "summary.json", "summary.md", "log.txt")


def check_arm_limit_rows(names: list[str] | None) -> tuple[str, ...]:
    """The arm-limit row kinds a sweep turns on, each once, in the order given.

    Raises:
        InvalidInputError: a name that is not one of
            :data:`~oac_drake.scenarios.scenario.ARM_LIMIT_ROWS`, or not a string.
    """
    from oac_drake.errors import InvalidInputError, excerpt
    from oac_drake.scenarios.scenario import ARM_LIMIT_ROWS

    if names is None:
        return ()
    if isinstance(names, str):
        names = [names]
    unknown = [name for name in names if name not in ARM_LIMIT_ROWS]
    if unknown:
        raise InvalidInputError(
            f"unknown arm-limit row kind(s) {excerpt(unknown)}; choose from {list(ARM_LIMIT_ROWS)}"
        )
    return tuple(dict.fromkeys(names))


def sweep(
    trials: int,
    seed: int,
    controllers: list[str],
    faults: list[str],
    out: str | Path,
    workers: int | None = None,
    duration: float | None = None,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    arms: list[str] | None = None,
    arm_limit_rows: list[str] | None = None,
) -> tuple[list[dict], list[dict]]:
    """Generates the trials, runs every controller on each, writes the results.

    ``arms`` names registry arms: each gets ``trials`` trials of its own
    (:func:`random_scenario` on that arm); None is the shipped arm.
    ``arm_limit_rows`` (a subset of
    :data:`~oac_drake.scenarios.scenario.ARM_LIMIT_ROWS`) goes into every
    trial's scenario (its ``arm_limit_rows``, written to trials/*.yaml) and
    into every row of trials.json and summary.json.

    Trial i carries fault ``faults[i % len(faults)]``. Writes the trial
    scenarios (trials/*.yaml, rerunnable with ``simulate``), trials.csv,
    trials.json, summary.json, summary.md and log.txt (each run's warnings,
    as "trial controller: message", held back from the console) in ``out``. ``backend`` and
    ``address`` choose where the runs execute (see
    :func:`oac_drake.analysis.compare.run_many`); the rows do not depend on it.

    Returns:
        The per-run rows and the summary rows.
    """
    from tqdm import tqdm

    from oac_drake.analysis.compare import RunSpec, run_many
    from oac_drake.analysis.run_checks import (
        check_backend,
        check_output_folder,
        check_run,
        check_workers,
        output_error,
    )
    from oac_drake.errors import InvalidInputError, excerpt
    from oac_drake.model.robots import robot_names
    from oac_drake.simulation import check_duration

    unknown = [f for f in faults if f not in FAULTS]
    if unknown:
        raise InvalidInputError(f"unknown fault(s) {unknown}; choose from {list(FAULTS)}")
    if not faults or not controllers:
        raise InvalidInputError("sweep needs at least one fault and one controller")
    if isinstance(trials, bool) or not (isinstance(trials, int) and 1 <= trials <= MAX_TRIALS):
        raise InvalidInputError(
            f"trials must be an integer in [1, {MAX_TRIALS}]; got {excerpt(trials)}"
        )
    if isinstance(seed, bool) or not (isinstance(seed, int) and seed >= 0):
        raise InvalidInputError(f"seed must be an integer >= 0; got {excerpt(seed)}")
    check_duration(duration)
    check_workers(workers)
    check_backend(backend, address)
    unknown = [arm for arm in arms or () if arm not in robot_names()]
    if unknown:
        raise InvalidInputError(
            f"--arms: unknown arm(s) {excerpt(unknown)}; choose from {robot_names()}"
        )
    limit_rows = check_arm_limit_rows(arm_limit_rows)
    out = check_output_folder(out)
    folder = check_output_folder(out / "trials", "--out")
    plan = []
    arm_models: list[str | None] = list(arms) if arms else [None]
    for arm_model in arm_models:
        for trial in tqdm(range(trials), desc="trials", unit="trial", disable=not progress):
            fault = faults[trial % len(faults)]
            scenario = random_scenario(trial, seed, fault, arm_model)
            if limit_rows:
                scenario = scenario.replace(arm_limit_rows=list(limit_rows))
            # Refused here, as simulate does: in a worker it only counts as a crash.
            check_run(scenario, duration)
            if duration is not None:  # the trial file is the run: simulate reruns it as run
                scenario = scenario.replace(duration=float(duration))
            path = folder / f"{scenario.name}.yaml"
            try:
                path.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
            except OSError as error:  # a full disk, say: check_output_folder cannot foresee it
                raise output_error(out, error) from None
            plan.append((arm_model, trial, fault, path))
    # A trial file left by an earlier sweep into the same folder would read
    # as one of this sweep's: only this sweep's trials stay.
    written = {path for *_, path in plan}
    for stale in folder.glob("trial_*.yaml"):
        if stale not in written:
            stale.unlink(missing_ok=True)
    # Nor may an earlier sweep's results sit beside these trials, should this one stop.
    for name in RESULT_FILES:
        (out / name).unlink(missing_ok=True)
    specs = {
        (arm_model, trial, controller): RunSpec(str(path), controller, duration, keep_series=False)
        for arm_model, trial, _, path in plan
        for controller in controllers
    }
    results = run_many(list(specs.values()), workers, progress, "sweep", backend, address)
    rows, log = [], []
    for arm_model, trial, fault, path in plan:
        for controller in controllers:
            result = results[specs[arm_model, trial, controller]]
            log += [f"{path.stem} {controller}: {line}" for line in result.get("log", ())]
            row = dict(result["metrics"])
            row.update(trial=trial, fault=fault, seed=seed, crash=is_crash(row))
            row["arm_limit_rows"] = list(limit_rows)
            if arm_model is not None:
                row["arm"] = arm_model
            rows.append(row)
    summary = summarize_sweep(rows)
    for entry in summary:
        entry["arm_limit_rows"] = list(limit_rows)
    try:
        _write_results(rows, summary, out)
        (out / "log.txt").write_text("".join(line + "\n" for line in log))
    except OSError as error:  # a full disk, say: check_output_folder cannot foresee it
        raise output_error(out, error) from None
    if log:  # a line, not hundreds: the runs' own warnings are in the file
        warned = len({line.split(":", 1)[0] for line in log})
        _log.warning(
            "%d of %d runs logged warnings (%d lines), in %s",
            warned,
            len(rows),
            len(log),
            out / "log.txt",
        )
    return rows, summary


def _write_results(rows: list[dict], summary: list[dict], out: Path) -> None:
    (out / "trials.json").write_text(json.dumps(rows, indent=2) + "\n")
    columns = list(dict.fromkeys(k for row in rows for k in row if k != "traceback"))
    with open(out / "trials.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(summary_markdown(summary) + "\n")
