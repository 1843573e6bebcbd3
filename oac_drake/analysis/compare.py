"""Runs every (scenario, controller) pair in worker processes and writes the results."""

from __future__ import annotations

import csv
import json
import multiprocessing
import os
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.metrics import METRIC_KEYS

#: Signals kept from each run for the plots, sampled every PLOT_PERIOD seconds.
PLOT_PERIOD = 0.01


@dataclass(frozen=True)
class RunSpec:
    """One run: a scenario (built-in name or file) and a controller name."""

    scenario: str
    controller: str
    duration: float | None = None
    keep_series: bool = True


def run_one(spec: RunSpec) -> dict:
    """Runs one pair; never raises: a failure becomes a row with its error.

    Returns a dict with "metrics" (one row) and "series" (arrays for plots,
    or None after a failure).
    """
    # Imports here: each worker process builds its own Drake objects.
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    try:
        scenario = load_scenario(spec.scenario)
        result = run_scenario(scenario, spec.controller, duration=spec.duration)
    except Exception as error:  # recorded, never the end of the comparison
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
        return {"metrics": metrics, "series": None}
    s = result.series
    stride = max(1, int(round(PLOT_PERIOD / max(scenario.control_period, 1e-9))))
    series = {
        "time": s.times[::stride],
        "soi_clearance": s.soi_clearance[::stride],
        "physical_clearance": s.physical_clearance[::stride],
        "ee_error": s.ee_error[::stride],
        "torques": s.torques[::stride],
        "kinetic_energy": s.kinetic_energy[::stride],
    }
    return {"metrics": metrics, "series": series}


def run_many(specs: list[RunSpec], workers: int | None, progress: bool, desc: str) -> dict:
    """Runs the specs in worker processes (spawned: no Drake state is shared).

    A run that raises, or a worker that dies, becomes an error row.
    """
    from tqdm import tqdm

    workers = workers or os.cpu_count() or 1
    results: dict[RunSpec, dict] = {}
    bar = tqdm(total=len(specs), desc=desc, unit="run", disable=not progress)
    if workers == 1:
        for spec in specs:
            results[spec] = run_one(spec)
            bar.update()
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(run_one, spec): spec for spec in specs}
            for future in as_completed(futures):
                spec = futures[future]
                try:
                    results[spec] = future.result()
                except Exception as error:  # a worker that died
                    results[spec] = {
                        "metrics": {
                            "scenario": Path(spec.scenario).stem,
                            "controller": spec.controller,
                            "status": "error",
                            "error": f"worker failed: {type(error).__name__}: {error}",
                        },
                        "series": None,
                    }
                bar.update()
    bar.close()
    return results


def compare(
    scenarios: list[str],
    controllers: list[str],
    out: Path,
    workers: int | None = None,
    duration: float | None = None,
    progress: bool = True,
) -> list[dict]:
    """Runs every pair, writes results.csv, results.json, report.md and plots.

    Args:
        scenarios: built-in names or YAML paths.
        controllers: controller names.
        out: output folder (created).
        workers: worker processes; the machine's cores if None.
        duration: shorten every run to this many seconds (tests).
        progress: show a progress bar.

    Returns:
        The rows (one per run), in scenario-then-controller order.
    """
    from oac_drake.analysis.plots import plot_scenario
    from oac_drake.analysis.report import write_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = [RunSpec(s, c, duration) for s in scenarios for c in controllers]
    results = run_many(specs, workers, progress, "compare")
    ordered = [results[spec] for spec in specs]
    rows = [r["metrics"] for r in ordered]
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
    write_report(rows, plots, out, duration)
    return rows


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
