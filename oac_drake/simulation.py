"""Running a scenario with a controller and measuring it."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.validation import check_number, mass_matrix_problem
from oac_drake.diagrams.controller_configs import ControllerConfig
from oac_drake.diagrams.controller_wiring import AddedController
from oac_drake.diagrams.scenario_diagram import ScenarioDiagram, build_scenario_diagram
from oac_drake.errors import InvalidInputError, InvalidModelError, excerpt
from oac_drake.measured_clearance import measure_run_clearance
from oac_drake.metrics import TimeSeries, summarize, time_series
from oac_drake.scenarios.run_length import check_run_length
from oac_drake.scenarios.scenario import MAX_CONTROL_PERIOD, Scenario
from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.torque_oscillation import oscillation_report

_log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """What a run produced: the metrics and the signals behind them.

    ``status_codes`` and ``constraint_counts`` are the controller's own status
    port, per logged sample: its ControllerStatus code and the number of pairs
    it was handed (for the adaptive controller, the pairs within its
    activation zone).
    """

    metrics: dict
    series: TimeSeries
    status_codes: np.ndarray
    built: ScenarioDiagram
    constraint_counts: np.ndarray


#: How close [relative] a run's end must be to a step time to be taken as it:
#: floating-point rounding of the step times, far below a step.
END_TOLERANCE = 1e-12


def on_step_grid(end: float, time_step: float) -> float:
    """``end``, or the step time k * time_step it is within rounding of, as Drake computes it.

    Drake places the k-th step at k * time_step, which can round above the
    end a user means (1001 * 0.001 = 1.0010000000000001 > 1.001): advancing
    to ``end`` itself would then leave that last sample out.
    """
    steps = round(end / time_step)
    grid = steps * time_step
    return grid if abs(grid - end) <= END_TOLERANCE * max(end, 1.0) else end


def check_duration(duration: float | None) -> float | None:
    """``duration`` if it is None or a finite number > 0 [s].

    Raises:
        InvalidInputError: otherwise (a negative or NaN end time would fail in
            Drake's simulator, an infinite one would never end).
    """
    if duration is None:
        return None
    check_number(duration, "duration", low=0, low_open=True, unit="s")
    return float(duration)


def _check_log_period(log_period) -> None:
    if log_period is not None:  # None: the plant's time step
        check_number(
            log_period, "log_period", low=0, low_open=True, high=MAX_CONTROL_PERIOD, unit="s"
        )


def run_scenario(
    scenario: Scenario,
    controller: str | ControllerConfig = "adaptive",
    *,
    meshcat=None,
    duration: float | None = None,
    measure_every: int | None = None,
    **build_options,
) -> RunResult:
    """Simulates ``scenario`` under ``controller`` and computes its metrics.

    Args:
        scenario: what to run.
        controller: a controller name (see
            :func:`~oac_drake.diagrams.controller_configs.controller_names`)
            or a controller config.
        meshcat: draw the run there (and record it) if given.
        duration: simulate this long instead of ``scenario.duration``.
        measure_every: also measure SceneGraph's clearances exactly at every
            this many samples (for plots; the metrics need none of them).
        build_options: passed to :func:`build_scenario_diagram`;
            ``log_clearance=True`` measures the clearances during the run, at
            every sample.

    The physical and self clearances are measured after the run
    (:func:`~oac_drake.measured_clearance.measure_run_clearance`), at the
    samples where they can be below zero or at their minimum: the series'
    ``physical_measured`` and ``self_measured`` flag them.

    Raises:
        InvalidInputError: a bad duration or ``measure_every``,
            ``monitors=False``, or what :func:`build_scenario_diagram` refuses.
    """
    duration = check_duration(duration)
    if not isinstance(scenario, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario; got {excerpt(scenario)}")
    scenario = scenario.checked()
    end = scenario.duration if duration is None else duration
    check_run_length(end, scenario.time_step, scenario.control_period)
    _check_log_period(build_options.get("log_period"))
    if measure_every is not None and (
        not isinstance(measure_every, int) or isinstance(measure_every, bool) or measure_every < 1
    ):
        raise InvalidInputError(
            f"measure_every must be None or a whole number of samples >= 1; got "
            f"{excerpt(measure_every)}"
        )
    if build_options.get("monitors", True) is False:
        raise InvalidInputError(
            "run_scenario measures the run and needs its monitors: monitors=False is for "
            "build_scenario_diagram only"
        )
    if end > scenario.duration:  # the builder checks the obstacles' paths over the duration
        scenario = scenario.replace(duration=end)
    built = build_scenario_diagram(scenario, controller, meshcat=meshcat, **build_options)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_state(context)
    _check_mass_matrix(built, context)
    if meshcat is not None:
        meshcat.StartRecording()
    wall = time.perf_counter()
    try:
        simulator.Initialize()
        built.fill_actuation_delay(context)
        simulator.AdvanceTo(on_step_grid(end, scenario.time_step))
    except RuntimeError as error:
        # Drake's own errors (ours keep their Python types): on a valid
        # scenario they come from the model, e.g. a mass matrix that is not
        # positive-definite.
        raise InvalidModelError(
            f"scenario {scenario.name!r}: the simulation failed at "
            f"t = {context.get_time():.4g} s: {excerpt(str(error), 300)[1:-1]}"
        ) from error
    wall = time.perf_counter() - wall
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    logs = {
        name: (logger.FindLog(context).sample_times(), logger.FindLog(context).data())
        for name, logger in built.loggers.items()
    }
    source = built.obstacle_source
    sample_times = logs["state"][0]
    made = source.obstacles_over(sample_times)
    obstacles_at = _remembered(source.obstacles_at, sample_times, made)
    measured = None
    if "clearance" not in logs:
        times, states = logs["state"][0], logs["state"][1].T
        also = None if measure_every is None else np.arange(0, times.size, measure_every)
        measured = measure_run_clearance(
            built, context, times, states, also, obstacles_at=obstacles_at
        )
    series = time_series(built.arm, logs, obstacles_at, built.controller.redundancy, measured)
    codes = logs["status"][1][0].astype(int)
    metrics = summarize(
        series,
        _status_word(codes),
        built.controller.step_times_us(),
        end / wall,
        scenario.control_period,
    )
    status_times = logs["status"][0]
    sample = float(np.median(np.diff(status_times))) if status_times.size > 1 else 0.0
    # A status is logged every sample and holds for a control period: a count
    # of samples is a count of steps times control_period / sample.
    steps_per_sample = sample / scenario.control_period if sample > 0.0 else 1.0
    metrics.update(_controller_report(built.controller, codes, steps_per_sample))
    metrics["redundancy"] = built.controller.redundancy  # r, for the sweep's c > r
    if series.oscillations:
        joints = built.arm.joints
        names = [joints[i].name() for i in np.argsort(built.arm.actuation_indices())]
        _log.warning("%s", oscillation_report(series.oscillations, names))
    metrics["scenario"] = scenario.name
    metrics["controller"] = built.controller_name
    counts = logs["status"][1][1].astype(int)
    return RunResult(metrics, series, codes, built, counts)


def _remembered(
    obstacles_at: Callable[[float], ObstacleSet],
    times: np.ndarray,
    made_at_times: list[ObstacleSet],
) -> Callable[[float], ObstacleSet]:
    """``obstacles_at``, the logged samples' sets made beforehand and any other time's once.

    The clearance measurement and the metrics' replay both ask for every
    sample's set; ``made_at_times`` are those of ``times`` (from
    ``ObstacleSource.obstacles_over``).
    """
    made: dict[float, ObstacleSet] = dict(zip(times.tolist(), made_at_times))

    def remembered(t: float) -> ObstacleSet:
        found = made.get(t)
        if found is None:
            found = made[t] = obstacles_at(t)
        return found

    return remembered


def _check_mass_matrix(built: ScenarioDiagram, root_context) -> None:
    """Refuses a model whose mass matrix at the initial pose is not positive-definite.

    Massless links make it so: Drake would fail later, or the arm would not move at all.

    Raises:
        InvalidModelError: naming the model.
    """
    plant = built.plant
    mass = plant.CalcMassMatrix(plant.GetMyContextFromRoot(root_context))
    problem = mass_matrix_problem(mass)
    if problem is not None:
        raise InvalidModelError(
            f"scenario {built.scenario.name!r}: the mass matrix of "
            f"{excerpt(built.scenario.arm_model or 'the shipped arm')} at the initial pose "
            f"{problem}; every moving link needs a mass and moments of inertia"
        )


def _controller_report(
    controller: AddedController, codes: np.ndarray, steps_per_sample: float = 1.0
) -> dict:
    """What a controller says about itself: step counts per status, solver times.

    ``codes`` is its status per logged sample, ``steps_per_sample`` the
    control steps a sample stands for (the sample period over the control
    period; 1 when they are equal).
    """

    def steps(where: np.ndarray) -> int:
        return int(round(np.count_nonzero(where) * steps_per_sample))

    held = (codes == ControllerStatus.ABORTED) | (codes == ControllerStatus.FAULT)
    report: dict[str, int | float | None] = {
        "steps_relaxed": steps(codes == ControllerStatus.RELAXED),
        "steps_solver_failed": steps(codes == ControllerStatus.SOLVER_FAILED),
        "steps_barriers_relaxed": steps(codes == ControllerStatus.BARRIERS_RELAXED),
        "steps_overspeed": steps(codes == ControllerStatus.OVERSPEED),
        "steps_held": steps(held),
    }
    if controller.relaxed_steps is not None:
        report["steps_relaxed"] = int(controller.relaxed_steps())
    if controller.solve_times_us is not None:
        solve = controller.solve_times_us()
        report["solver_us_median"] = float(np.median(solve)) if solve.size else None
        report["solver_us_p99"] = float(np.percentile(solve, 99)) if solve.size else None
    return report


def _status_word(codes: np.ndarray) -> str:
    """The run's outcome: the worst status any step reported."""
    if codes.size == 0:
        return "ok"
    worst_first = (
        ControllerStatus.FAULT,
        ControllerStatus.ABORTED,
        ControllerStatus.SOLVER_FAILED,
        ControllerStatus.BARRIERS_RELAXED,
    )
    for code in worst_first:
        if np.any(codes == code):
            return code.name.lower()
    if np.any(codes == ControllerStatus.OVERLOADED):
        return "overloaded"
    if np.any(codes == ControllerStatus.RELAXED):
        return "relaxed"
    if np.any(codes == ControllerStatus.OVERSPEED):
        return "overspeed"
    return "ok"
