"""Runs every (scenario, controller) pair in worker processes and writes the results."""

from __future__ import annotations

import csv
import json
import logging
import multiprocessing
import os
import signal
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.analysis.names import file_name
from oac_drake.analysis.run_checks import (
    check_backend,
    check_output_folder,
    check_run,
    check_workers,
    import_ray,
    output_error,
)
from oac_drake.analysis.run_log import collected_warnings
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.metrics import METRIC_KEYS, torque_rates

_log = logging.getLogger(__name__)

#: Signals kept from each run for the plots, sampled every PLOT_PERIOD seconds.
PLOT_PERIOD = 0.01


@dataclass(frozen=True)
class RunSpec:
    """One run: a scenario (built-in name or file) and a controller name."""

    scenario: str
    controller: str
    duration: float | None = None
    keep_series: bool = True
    replay: bool = False


def run_one(spec: RunSpec) -> dict:
    """Runs one pair; never raises: a failure becomes a row with its error.

    Returns a dict with "metrics" (one row), "series" (arrays for plots,
    or None after a failure), "log" (the run's warnings, held back from the
    console: :func:`~oac_drake.analysis.run_log.collected_warnings`) and,
    with ``spec.replay``, "replay": the run's offline HTML replay as a
    string (the caller writes it; None after a failure).
    """
    with collected_warnings() as log:
        result = _run_one(spec)
    result["log"] = log
    return result


def _run_one(spec: RunSpec) -> dict:
    # Imports here: each worker process builds its own Drake objects.
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    try:
        scenario = load_scenario(spec.scenario)
        replay = None
        # The plotted samples' clearances measured exactly, not bounded.
        every = _plot_stride(scenario.time_step) if spec.keep_series else None
        if spec.replay:
            from oac_drake.replay import record_run

            result, replay = record_run(
                scenario, spec.controller, spec.duration, measure_every=every
            )
        else:
            result = run_scenario(
                scenario, spec.controller, duration=spec.duration, measure_every=every
            )
    # SystemExit too: pydrake turns a failed Drake assertion into one, and a
    # run must not take the whole comparison (or its worker) down with it.
    except (Exception, SystemExit) as error:  # recorded, never the end of the comparison
        return {
            "metrics": {
                "scenario": Path(spec.scenario).stem,
                "controller": spec.controller,
                "status": "error",
                "error": f"{type(error).__name__}: {error}",
                "traceback": traceback.format_exc(limit=3),
            },
            "series": None,
        }
    metrics = dict(result.metrics)
    metrics["scenario"] = scenario.name
    metrics["error"] = ""
    if not spec.keep_series:
        return {"metrics": metrics, "series": None, "replay": replay}
    s = result.series
    stride = _plot_stride(scenario.time_step)
    series = {
        "time": s.times[::stride],
        "soi_clearance": s.soi_clearance[::stride],
        "physical_clearance": s.physical_clearance[::stride],
        "ee_error": s.ee_error[::stride],
        "torques": s.torques[::stride],
        "torque_rate": _block_max(
            torque_rates(s.times, s.torques).max(axis=1, initial=0.0), stride
        ),
        "kinetic_energy": s.kinetic_energy[::stride],
    }
    return {"metrics": metrics, "series": series, "replay": replay}


def _plot_stride(time_step: float) -> int:
    """Samples between two plotted ones."""
    return max(1, int(round(PLOT_PERIOD / time_step)))


def _block_max(values: np.ndarray, stride: int) -> np.ndarray:
    """The largest value of each block of ``stride`` samples.

    The plots keep every ``stride``-th sample; a torque step lasts one sample,
    so its rate is kept as the block's maximum rather than dropped.
    """
    blocks = -(-values.size // stride)
    padded = np.zeros(blocks * stride)
    padded[: values.size] = values
    return padded.reshape(blocks, stride).max(axis=1)


def _error_row(spec: RunSpec, message: str) -> dict:
    return {
        "metrics": {
            "scenario": Path(spec.scenario).stem,
            "controller": spec.controller,
            "status": "error",
            "error": message,
        },
        "series": None,
    }


def run_many(
    specs: list[RunSpec],
    workers: int | None,
    progress: bool,
    desc: str,
    backend: str = "local",
    address: str | None = None,
) -> dict:
    """Runs the specs in parallel and returns {spec: result}, as results arrive.

    ``local`` uses a pool of spawned processes on this machine; ``ray`` runs
    each spec as a Ray task (on the cluster at ``address``, or on a local Ray
    instance with ``workers`` CPUs). Specs and results are plain data: Drake
    objects never cross processes. A run that raises becomes an error row
    inside its worker; a worker that dies is retried once by Ray, and a task
    that fails twice (or a local worker that dies) becomes an error row.
    """
    from tqdm import tqdm

    check_backend(backend, address)
    workers = check_workers(workers) or os.cpu_count() or 1
    bar = tqdm(total=len(specs), desc=desc, unit="run", disable=not progress)
    try:
        if backend == "ray":
            return _run_ray(specs, workers, address, bar)
        return _run_local(specs, workers, bar)
    finally:
        bar.close()


def _run_local(specs, workers, bar) -> dict:
    results: dict[RunSpec, dict] = {}
    if workers == 1:
        for spec in specs:
            results[spec] = run_one(spec)
            bar.update()
        return results
    # spawn: every worker is a fresh interpreter, no Drake state is shared.
    context = multiprocessing.get_context("spawn")
    # The workers leave Ctrl-C to this process, which stops them (below).
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_ignore_sigint)
    try:
        futures = {pool.submit(run_one, spec): spec for spec in specs}
        for future in as_completed(futures):
            spec = futures[future]
            try:
                results[spec] = future.result()
            except Exception as error:  # a worker that died
                results[spec] = _error_row(spec, f"worker failed: {type(error).__name__}: {error}")
            bar.update()
    except KeyboardInterrupt:
        # The pool's own shutdown would wait for the runs under way.
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return results


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_ray(specs, workers, address, bar) -> dict:
    ray = import_ray()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = not ray.is_initialized()
    if started:
        try:
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        except ConnectionError as error:  # e.g. 'auto' with no cluster running
            where = f"--address {excerpt(address)}" if address else "--backend ray"
            raise InvalidInputError(f"{where}: Ray cannot start: {error}") from None
    try:
        task = ray.remote(num_cpus=1, max_retries=1)(run_one)
        refs = {task.remote(spec): spec for spec in specs}
        results: dict[RunSpec, dict] = {}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                spec = refs[ref]
                try:
                    results[spec] = ray.get(ref)
                except Exception as error:  # failed twice: its worker died again
                    results[spec] = _error_row(
                        spec, f"ray task failed twice: {type(error).__name__}: {error}"
                    )
                bar.update()
        return results
    finally:
        if started:
            ray.shutdown()


def _remove_earlier_outputs(out: Path) -> None:
    """Removes the plots and replays of the runs an earlier compare into ``out`` listed.

    A compare of fewer scenarios or controllers would otherwise leave the
    earlier ones' files beside its own report. Called once the runs are
    done, so that an interrupted compare leaves the earlier outputs whole.
    """
    from oac_drake.analysis.plots import plot_files

    try:
        earlier = json.loads((out / "results.json").read_text())
    except (OSError, ValueError):
        return  # no earlier compare here, or not one of ours
    if not isinstance(earlier, list):
        return
    for row in earlier:
        if not (isinstance(row, dict) and isinstance(row.get("scenario"), str)):
            continue
        names = plot_files(row["scenario"])
        if isinstance(row.get("controller"), str):
            names.append(file_name(f"{row['scenario']}_{row['controller']}.html"))
        for name in names:
            (out / name).unlink(missing_ok=True)


def compare(
    scenarios: list[str],
    controllers: list[str],
    out: str | Path,
    workers: int | None = None,
    duration: float | None = None,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    html: bool = False,
) -> list[dict]:
    """Runs every pair, writes results.csv, results.json, report.md and plots.

    Args:
        scenarios: built-in names or YAML paths.
        controllers: controller names.
        out: output folder (created).
        workers: worker processes; the machine's cores if None.
        duration: run every scenario this many seconds instead of its own.
        progress: show a progress bar.
        backend: "local" (process pool) or "ray"; see :func:`run_many`.
        address: a Ray cluster address for the "ray" backend.
        html: also write an offline HTML replay of every run,
            ``SCENARIO_CONTROLLER.html`` beside the plots, linked from report.md.

    Returns:
        The rows (one per run), in scenario-then-controller order.
    """
    from oac_drake.analysis.plots import plot_scenario
    from oac_drake.analysis.report import write_report
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import check_duration

    check_duration(duration)
    check_workers(workers)
    check_backend(backend, address)
    if not scenarios or not controllers:
        raise InvalidInputError("compare needs at least one scenario and one controller")
    repeated = sorted({c for c in controllers if controllers.count(c) > 1})
    if repeated:
        raise InvalidInputError(f"controllers {excerpt(repeated)} are named more than once")
    # Every scenario loads before any run starts, and names are unique, also
    # as file names: they key the report's sections and the plots' files.
    names: dict[str, str] = {}
    files: dict[str, str] = {}
    for spec in scenarios:
        scenario = load_scenario(spec)
        check_run(scenario, duration)
        name = scenario.name
        if name in names:
            raise InvalidInputError(
                f"scenarios {excerpt(names[name])} and {excerpt(spec)} are both named "
                f"{excerpt(name)}; rename one (the name keys the report and the plots)"
            )
        if file_name(name) in files:
            raise InvalidInputError(
                f"scenarios {excerpt(files[file_name(name)])} and {excerpt(name)} make the "
                f"same file names {excerpt(file_name(name))}; rename one (names differing "
                "only in characters other than A-Z, a-z, 0-9, '_', '.', '-' collide)"
            )
        names[name] = spec
        files[file_name(name)] = name
    out = check_output_folder(out)
    specs = [RunSpec(s, c, duration, replay=html) for s in scenarios for c in controllers]
    results = run_many(specs, workers, progress, "compare", backend, address)
    ordered = [results[spec] for spec in specs]
    rows = [r["metrics"] for r in ordered]
    for run, result in zip(specs, ordered):  # a few runs: their warnings, named, on the console
        for message in result.get("log", ()):
            _log.warning("%s / %s: %s", result["metrics"]["scenario"], run.controller, message)
    try:
        _remove_earlier_outputs(out)
        _write_tables(rows, out)
        plots = {}
        for scenario in dict.fromkeys(row["scenario"] for row in rows):
            runs = {
                r["metrics"]["controller"]: r["series"]
                for r in ordered
                if r["metrics"]["scenario"] == scenario and r["series"] is not None
            }
            if runs:
                plots[scenario] = plot_scenario(scenario, runs, out)
        report = write_report(rows, plots, out, duration)
        if html:
            _write_replays(ordered, out, report)
    except OSError as error:  # a full disk, say: check_output_folder cannot foresee it
        raise output_error(out, error) from None
    return rows


def _write_replays(ordered: list[dict], out: Path, report: Path) -> None:
    """Writes each run's replay beside the plots and links them from report.md."""
    from oac_drake.replay import write_html

    lines = ["", "## Replays", ""]
    lines.append(
        "Offline Meshcat replays (open in a browser, no server needed; play them under "
        '"Open Controls" > Animations): the arm, obstacles and SOIs, the reference path, '
        "and the active constraints (critical points, segments to the obstacle centres)."
    )
    lines.append("")
    for result in ordered:
        page = result.pop("replay", None)
        row = result["metrics"]
        if page is None:
            continue
        name = file_name(f"{row['scenario']}_{row['controller']}.html")
        write_html(page, out / name)
        lines.append(f"- {row['scenario']} / {row['controller']}: [{name}]({name})")
    with open(report, "a") as stream:
        stream.write("\n".join(lines) + "\n")


def _columns(rows: list[dict]) -> list[str]:
    columns = ["scenario", "controller", *METRIC_KEYS]
    for row in rows:
        columns += [k for k in row if k not in columns and k != "traceback"]
    return columns


def _write_tables(rows: list[dict], out: Path) -> None:
    (out / "results.json").write_text(json.dumps(rows, indent=2, default=_plain) + "\n")
    columns = _columns(rows)
    with open(out / "results.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in columns})


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
