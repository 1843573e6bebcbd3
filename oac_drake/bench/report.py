"""One bench run's figures as rows: the machine-readable JSON and the Markdown table.

Every row carries the same fields (``what``, ``median_us``, ``p99_us``, the
ratios to the plant's step and to ``diffik``'s, the real-time factor and its
ratio to the plant-alone one); a figure a row does not have is None (``null``
in the JSON, "-" in the table). The Markdown is made from the rows, so the two
never disagree.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import metadata
from typing import Any

from oac_drake.bench import measure
from oac_drake.bench.perception import perception_frame

#: Environment variables that set the number of threads of the numeric libraries.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OPENBLAS_CORETYPE")


@dataclass(frozen=True)
class BenchReport:
    """One bench run.

    Attributes:
        data: the figures, JSON-ready (see the module's docstring).
        markdown: the same figures as the report of docs/benchmarks.md.
    """

    data: dict[str, Any]
    markdown: str


def _versions() -> str:
    parts = []
    for package in ("oac-drake", "drake", "numpy", "numba", "osqp"):
        try:
            parts.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(parts)


class _Rows:
    """Builds rows with their ratios to this run's plant step, diffik step and plant RTF."""

    def __init__(self, plant: dict, diffik_us: float | None):
        self.plant = plant
        self.diffik_us = diffik_us
        self.rows: list[dict[str, Any]] = []

    def add(self, key: str, what: str, median=None, p99=None, rtf=None, **extra) -> None:
        plant_rtf = self.plant["real_time_factor"]
        self.rows.append(
            {
                "key": key,
                "what": what,
                "median_us": median,
                "p99_us": p99,
                "to_plant_step": None if median is None else median / self.plant["median_us"],
                "to_diffik_step": (
                    None if median is None or not self.diffik_us else median / self.diffik_us
                ),
                "real_time_factor": rtf,
                "to_plant_alone_rtf": None if rtf is None else rtf / plant_rtf,
                **extra,
            }
        )


def _rows(
    plant, floor, structure, loops, static, moving, perception, paths
) -> list[dict[str, Any]]:
    rows = _Rows(plant, loops.get("diffik", {}).get("median_us"))
    rows.add(
        "plant",
        "plant alone, one 1 ms step",
        plant["median_us"],
        plant["p99_us"],
        plant["real_time_factor"],
    )
    rows.add(
        "python_floor",
        "plant closed by an idle Python LeafSystem (reads the state, writes a constant "
        "torque, computes nothing)",
        rtf=floor,
    )
    rows.add(
        "structure_floor",
        "plant closed by two idle Python LeafSystems wired as the `adaptive` loop is (rows "
        "from the state; a controller step reading the state, a reference and the rows, "
        "writing its torque and status groups): the design's floor, before any arithmetic",
        structure["median_us"],
        rtf=structure["real_time_factor"],
    )
    for name, r in loops.items():
        rows.add(
            f"controller:{name}",
            f"`{name}` controller step (its systems, constraint module included)",
            r["median_us"],
            r["p99_us"],
            r["lean_real_time_factor"],
            measured_run_real_time_factor=r["real_time_factor"],
        )
        if r.get("solver_us_median") is not None:
            rows.add(f"solver:{name}", f"`{name}`: its QP solve alone", r["solver_us_median"])
    for key, what, _name, _changes in measure.PATH_LOOPS:
        if key in paths:
            rows.add(f"path:adaptive:{key}", f"`adaptive` loop alone: {what}", rtf=paths[key])
    for label, table in (("static", static), ("moving", moving)):
        for k, r in table.items():
            rows.add(
                f"constraints:{label}:{k}",
                f"constraint module, {k:,} {label} obstacles",
                r["median_us"],
                r["p99_us"],
                obstacles=k,
            )
    rows.add(
        "perception:point_cloud",
        f"PointCloudObstacles, one camera frame ({perception['width']}×{perception['height']} "
        f"cloud, {perception['points_in']:,} points in, {perception['points_out']} obstacles "
        "out; rendering excluded)",
        perception["median_us"],
        perception["p99_us"],
        points_in=perception["points_in"],
        points_out=perception["points_out"],
    )
    return rows.rows


def _targets(by_key: dict[str, dict], growth: float) -> list[dict[str, Any]]:
    """The speed targets of the compiled per-step path against this run's rows."""
    targets: list[dict[str, Any]] = []

    def target(what: str, value: float, unit: str, limit: float, at_most: bool) -> None:
        met = value <= limit if at_most else value >= limit
        targets.append(
            {
                "what": what,
                "measured": value,
                "unit": unit,
                "limit": limit,
                "at_most": at_most,
                "met": bool(met),
            }
        )

    adaptive, qp = by_key.get("controller:adaptive"), by_key.get("controller:qp")
    diffik = by_key.get("controller:diffik")
    if adaptive:
        target(
            "`adaptive` loop RTF / plant-alone RTF",
            adaptive["to_plant_alone_rtf"],
            "×",
            0.45,
            False,
        )
        target("`adaptive` step", adaptive["median_us"], "µs", 20.0, True)
        if diffik:
            target("`adaptive` step / `diffik` step", adaptive["to_diffik_step"], "×", 0.1, True)
    if qp:
        target("`qp` loop RTF / plant-alone RTF", qp["to_plant_alone_rtf"], "×", 0.25, False)
        target("`qp` step, OSQP included", qp["median_us"], "µs", 60.0, True)
    for label, limit in (("static", 200.0), ("moving", 400.0)):
        row = by_key[f"constraints:{label}:10000"]
        target(f"constraint module, 10,000 {label}", row["median_us"], "µs", limit, True)
    target("growth from 1,000 to 10,000 static", growth, "×", 10.0, True)
    frame = by_key["perception:point_cloud"]
    target("PointCloudObstacles, one 320×240 frame", frame["median_us"], "µs", 2000.0, True)
    return targets


def _cell(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _markdown(data: dict[str, Any]) -> str:
    run = data["run"]
    by_key = {row["key"]: row for row in data["rows"]}
    lines = [
        "# Benchmarks",
        "",
        f"Run {run['utc']} with `oac-drake bench{' --quick' if run['quick'] else ''}`, "
        f"{run['seconds']:.0f} s; per-step kernels: {run['kernels']}.",
        f"Machine: {run['machine']}; {run['versions']}.",
        "Threads: " + ", ".join(f"{k}={v}" for k, v in run["threads"].items()) + ".",
        "",
        "Per-step costs in microseconds (median, p99). Ratios are medians divided by the "
        "plant's own 1 ms step and by the `diffik` controller's step, both measured in "
        "this run"
        + (
            " (`--quick` runs `adaptive` and `qp` only: no `diffik` step, no ratio to it, "
            "no first-run cost)"
            if run["quick"]
            else ""
        )
        + f". Loop figures are the best of {run['repeats']} run(s) each (lowest "
        "median step, highest real-time factor), the controllers, the plant alone, the idle "
        "loop and the other loops taking turns, so that a neighbour's load on a shared "
        "machine is not charged to one row and not another. "
        "A controller's real-time factor is its loop alone on elbow_sphere (no monitors, "
        "no loggers); the measured run's follows it: the whole `run_scenario` call, "
        "build, loggers and metrics included (the clearances are measured after the loop).",
        "",
        "| what | median [µs] | p99 [µs] | × plant step | × diffik step | real-time factor "
        "| × plant-alone RTF |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in data["rows"]:
        rtf = _cell(row["real_time_factor"])
        if row.get("measured_run_real_time_factor") is not None:
            rtf += f" (measured run {row['measured_run_real_time_factor']:.2f})"
        lines.append(
            f"| {row['what']} | {_cell(row['median_us'], 1)} | {_cell(row['p99_us'], 1)} "
            f"| {_cell(row['to_plant_step'])} | {_cell(row['to_diffik_step'])} | {rtf} "
            f"| {_cell(row['to_plant_alone_rtf'])} |"
        )
    budget = data["budget"]
    lines += [
        "",
        f"From 1,000 to 10,000 static obstacles the module's cost grows "
        f"{data['growth_1k_to_10k']:.1f}× (10× would be linear). Peak memory of evaluating "
        f"10,000 obstacles (Python allocations, tracemalloc): {data['peak_memory_10k_mb']:.1f} MB.",
        "",
        f"Wall time per 1 ms step: the plant alone {budget['plant_wall_us']:.1f} µs; the idle "
        f"Python LeafSystem adds {budget['python_floor_us']:.1f} µs.",
    ]
    if "adaptive_loop_wall_us" in budget:
        lines[-1] += (
            f" The `adaptive` loop alone takes {budget['adaptive_loop_wall_us']:.1f} µs per "
            f"step: its controller step {by_key['controller:adaptive']['median_us']:.1f} µs, "
            f"the plant {budget['plant_wall_us']:.1f} µs, and {budget['adaptive_rest_us']:.1f} "
            f"µs for the rest: the loop's other systems and Drake's calls into its "
            f"{len(budget['adaptive_python_systems'])} Python LeafSystems "
            f"({', '.join(budget['adaptive_python_systems'])})."
        )
        floor_row = by_key["structure_floor"]
        lines[-1] += (
            " Two idle Python systems wired as that loop is already take "
            f"{floor_row['median_us']:.1f} µs of a controller step and bring the loop to "
            f"{floor_row['to_plant_alone_rtf']:.2f} × the plant-alone real-time factor: "
            "the `adaptive` targets' room for the arithmetic is what is left of theirs."
        )
    first = data["first_run_seconds"]
    if first:
        lines += [
            "",
            "Compile cost: a new process that imports the package and runs 10 ms of "
            "elbow_sphere with `adaptive` takes "
            f"{first['numba_empty_cache']:.2f} s with an empty numba cache (the kernels "
            f"compile and are cached), {first['numba_warm_cache']:.2f} s with the cache "
            f"warm, and {first['numpy']:.2f} s on the numpy path (`OAC_DRAKE_KERNELS=numpy`).",
        ]
    lines += ["", "Speed targets, from the figures above:", ""]
    lines += ["| target | measured | limit | status |", "|---|---|---|---|"]
    for t in data["targets"]:
        digits = 1 if t["unit"] == "µs" else 2
        lines.append(
            f"| {t['what']} | {t['measured']:.{digits}f} {t['unit']} "
            f"| {'≤' if t['at_most'] else '≥'} {t['limit']:g} {t['unit']} "
            f"| {'met' if t['met'] else 'NOT met'} |"
        )
    return "\n".join(lines) + "\n"


def run_bench(quick: bool = False) -> BenchReport:
    """Runs every measurement; returns the rows and the Markdown report."""
    from oac_drake.core.compiled.switch import kernel_backend

    started = time.perf_counter()
    steps = 300 if quick else 3000
    duration = 0.5 if quick else 4.0
    samples = 30 if quick else 300
    repeats = 1 if quick else 3
    controllers = ["adaptive", "qp", "diffik", "potential", "khatib"]
    if quick:
        controllers = [c for c in controllers if c in ("adaptive", "qp")]
    plant = measure.plant_step(steps)
    # The plant alone, the idle loop and the other loops take their turns
    # with the controllers: every real-time factor of the run is then a best
    # of the same spells of the machine, and their ratios compare like with like.
    others: dict[str, Callable[[], float]] = {
        "plant": measure.best_rtf_turn(measure.held_plant(), duration),
        "python_floor": measure.best_rtf_turn(measure.idle_loop(), duration),
        "structure_floor": (structure_turn := measure.StructureFloor(duration)),
        **measure.path_loop_turns(duration),
    }
    loops, best = measure.controller_runs(controllers, duration, repeats, others)
    plant["real_time_factor"] = best["plant"]
    floor = best["python_floor"]
    structure = {
        "median_us": min(structure_turn.step_medians_us),
        "real_time_factor": best["structure_floor"],
    }
    paths = {key: best[f"path:{key}"] for key, *_ in measure.PATH_LOOPS}
    static = measure.constraint_module(measure.OBSTACLE_COUNTS, samples, moving=False)
    moving = measure.constraint_module(measure.OBSTACLE_COUNTS, samples, moving=True)
    memory = measure.peak_memory_10k()
    perception = perception_frame(3 if quick else 30)
    first_run = None if quick else measure.first_run_seconds()
    rows = _rows(plant, floor, structure, loops, static, moving, perception, paths)
    by_key = {row["key"]: row for row in rows}
    growth = static[10_000]["median_us"] / static[1_000]["median_us"]
    plant_wall = 1e3 / plant["real_time_factor"]  # µs of wall time per 1 ms step
    budget: dict[str, Any] = {
        "plant_wall_us": plant_wall,
        "python_floor_us": 1e3 / floor - plant_wall,
    }
    if "adaptive" in loops:
        loop_wall = 1e3 / loops["adaptive"]["lean_real_time_factor"]
        budget["adaptive_loop_wall_us"] = loop_wall
        budget["adaptive_rest_us"] = loop_wall - loops["adaptive"]["median_us"] - plant_wall
        budget["adaptive_python_systems"] = measure.python_systems("adaptive")
    data = {
        "run": {
            "utc": f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC}",
            "seconds": time.perf_counter() - started,
            "quick": quick,
            "repeats": repeats,
            "kernels": kernel_backend(),
            "machine": f"{platform.platform()}, {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} cores, Python {platform.python_version()}",
            "versions": _versions(),
            "threads": {v: os.environ.get(v, "unset") for v in THREAD_VARIABLES},
        },
        "rows": rows,
        "growth_1k_to_10k": growth,
        "peak_memory_10k_mb": memory,
        "first_run_seconds": first_run,
        "budget": budget,
        "targets": _targets(by_key, growth),
    }
    return BenchReport(data, _markdown(data))
