"""The ``oac-drake`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
import time
import traceback
from pathlib import Path

from oac_drake.analysis.run_checks import expand_names
from oac_drake.errors import InvalidInputError, OacDrakeError, excerpt

SUMMARY_KEYS = (
    ("status", "status", "{}"),
    ("max_soi_penetration_m", "SOI pen [mm]", "{:.2f}", 1e3),
    ("min_clearance_m", "min clear [mm]", "{:.1f}", 1e3),
    ("collisions", "collisions", "{}"),
    ("ee_rms_error_m", "ee rms [mm]", "{:.2f}", 1e3),
    ("ee_final_error_m", "ee final [mm]", "{:.2f}", 1e3),
    ("ee_rot_rms_error_rad", "rot rms [mrad]", "{:.1f}", 1e3),
    ("min_joint_limit_margin_rad", "joint margin [rad]", "{:.3f}"),
    ("max_joint_speed_ratio", "speed / limit", "{:.2f}"),
    ("min_self_clearance_m", "self clear [mm]", "{:.1f}", 1e3),
    ("max_active_constraints", "max c", "{}"),
    ("torque_rate_p99_Nm_per_s", "τ rate p99 [N m/s]", "{:.0f}"),
    ("torque_oscillation_s", "ringing [s]", "{:.3f}"),
    ("active_set_changes", "set changes", "{}"),
    ("controller_step_us_median", "step [us]", "{:.0f}"),
    ("steps_over_period", "late steps", "{}"),
    ("real_time_factor", "RTF", "{:.2f}"),
)


def _format(metrics: dict, key: str, fmt: str, scale: float = 1.0) -> str:
    value = metrics.get(key)
    if value is None:
        return "-"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        value = value * scale
    return fmt.format(value)


def summary_table(rows: list[dict]) -> str:
    """A Markdown table of the main metrics, one row per run."""
    from oac_drake.analysis.markdown import table_row

    header = ["scenario", "controller"] + [spec[1] for spec in SUMMARY_KEYS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for m in rows:
        cells = [str(m.get("scenario")), str(m.get("controller"))]
        cells += [_format(m, *spec[:1], *spec[2:]) for spec in SUMMARY_KEYS]
        lines.append(table_row(cells))
    return "\n".join(lines)


def _write_output(path: str, text: str, flag: str) -> None:
    """Writes ``text`` to the file ``path`` given to ``flag``.

    Raises:
        InvalidInputError: the write failed (a full disk, say: no pre-check
            foresees that); names ``flag``, the file and why.
    """
    from oac_drake.analysis.run_checks import output_error

    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text)
    except OSError as error:
        raise output_error(Path(path), error, flag) from None


def _refuse_one_file(first: tuple, second: tuple) -> None:
    """Refuses two outputs, each (path, flag, what it holds), that name one file."""
    (path, flag, what), (other, other_flag, other_what) = first, second
    if path and other and Path(path).resolve() == Path(other).resolve():
        raise InvalidInputError(
            f"{flag} and {other_flag} name the same file {excerpt(path)}: {other_what} would "
            f"overwrite {what}; give two files"
        )


def _simulate(args) -> int:
    from oac_drake.analysis.run_checks import check_output_file, output_error
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import check_duration, run_scenario

    _refuse_one_file((args.json, "--json", "the metrics"), (args.html, "--html", "the replay"))
    check_duration(args.duration)
    if args.wait and not args.meshcat:
        raise InvalidInputError("--wait keeps the Meshcat viewer open: give --meshcat too")
    if args.policy:
        from oac_drake.diagrams.controller_configs import resolve_controller
        from oac_drake.systems.adaptive_config import AdaptiveControllerConfig

        if not isinstance(resolve_controller(args.controller)[1], AdaptiveControllerConfig):
            raise InvalidInputError(
                f"--policy sets what adaptive and none do with more active pairs than rows; "
                f"{args.controller} has no such cap"
            )
    scenario = load_scenario(args.scenario)
    # After the scenario: the checks make the files' folders.
    check_output_file(args.json, "--json")
    check_output_file(args.html, "--html")
    if args.policy:
        scenario = scenario.replace(overload_policy=args.policy)
    if args.payload is not None:
        scenario = scenario.replace(payload_mass=args.payload)
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        from oac_drake.replay import set_default_view

        meshcat = StartMeshcat()
        set_default_view(meshcat)
        print(f"Meshcat: {meshcat.web_url()}")
    elif args.html:
        from oac_drake.replay import make_meshcat

        meshcat = make_meshcat()
    result = run_scenario(scenario, args.controller, meshcat=meshcat, duration=args.duration)
    print(summary_table([result.metrics]))
    if args.json:
        _write_output(args.json, json.dumps(result.metrics, indent=2) + "\n", "--json")
        print(f"metrics written to {args.json}")
    if args.html and meshcat is not None:  # with --html, meshcat is always made above
        from oac_drake.replay import save_replay

        try:
            path = save_replay(meshcat, args.html)
        except OSError as error:
            raise output_error(Path(args.html), error, "--html") from None
        print(f"replay written to {path} ({path.stat().st_size / 1e6:.1f} MB; opens offline)")
    if meshcat is not None and args.wait:
        input("Replay is in Meshcat; press Enter to quit.")
    return 0


def _controllers(values: list[str], include_baseline: bool) -> list[str]:
    """Controller names from the command line; "all" leaves out "none" if asked."""
    from oac_drake.diagrams.controller_configs import controller_names

    known = controller_names()
    everything = known if include_baseline else [c for c in known if c != "none"]
    controllers = expand_names(values, everything, "--controllers")
    unknown = [c for c in controllers if c not in known]
    if unknown:
        raise InvalidInputError(
            f"--controllers: unknown controller(s) {excerpt(unknown)}; available: {known}"
        )
    return controllers


def _check_arms(values: list[str]) -> list[str]:
    """The registry arm names given to --arms ('all', comma- or space-separated).

    Raises:
        InvalidInputError: a name that is not a registry arm; lists those that are.
    """
    from oac_drake.model.robots import robot_names

    known = robot_names()
    names = expand_names(values, known, "--arms")
    unknown = [name for name in names if name not in known]
    if unknown:
        raise InvalidInputError(f"--arms: unknown arm(s) {excerpt(unknown)}; choose from {known}")
    return names


def _arm_scenarios(names: list[str]) -> list[str]:
    """Every registry-arm scenario of the arms given to --arms."""
    from oac_drake.scenarios.scenario import arm_scenarios

    arms = _check_arms(names)
    return [s for s in arm_scenarios() if s.split("_", 1)[0] in arms]


def _compare(args) -> int:
    from oac_drake.analysis.compare import compare
    from oac_drake.scenarios.scenario import builtin_scenarios

    controllers = _controllers(args.controllers, include_baseline=True)
    if args.arms and args.scenarios is not None:
        raise InvalidInputError(
            "give --arms or --scenarios, not both: --arms runs each arm's own scenarios "
            f"({', '.join(a + '_*' for a in _check_arms(args.arms))})"
        )
    if args.arms:
        scenarios = _arm_scenarios(args.arms)
    else:
        scenarios = expand_names(args.scenarios or ["all"], builtin_scenarios(), "--scenarios")
    start = time.perf_counter()
    rows = compare(
        scenarios,
        controllers,
        args.out,  # as given: check_output_folder refuses an empty name, Path("") is "."
        args.workers,
        args.duration,
        backend=args.backend,
        address=args.address,
        html=args.html,
    )
    print(summary_table(rows))
    failed = [r for r in rows if r.get("status") == "error"]
    for row in failed:
        print(f"run failed: {row['scenario']} / {row['controller']}: {row['error']}")
    replays = ", HTML replays" if args.html else ""
    print(
        f"\n{len(rows)} runs ({len(failed)} failed) in {time.perf_counter() - start:.0f} s; "
        f"results.csv, results.json, report.md, plots{replays} in {args.out}/"
    )
    return 1 if failed else 0


def _sweep(args) -> int:
    from oac_drake.analysis.sweep import FAULTS, summary_markdown, sweep

    controllers = _controllers(args.controllers, include_baseline=False)
    faults = expand_names(args.faults, list(FAULTS), "--faults")
    arms = _check_arms(args.arms) if args.arms else None
    start = time.perf_counter()
    rows, summary = sweep(
        args.trials,
        args.seed,
        controllers,
        faults,
        args.out,  # as given, as for compare
        args.workers,
        args.duration,
        backend=args.backend,
        address=args.address,
        arms=arms,
        arm_limit_rows=args.arm_limit_rows,
    )
    print(summary_markdown(summary))
    print(
        f"\n{len(rows)} runs in {time.perf_counter() - start:.0f} s; "
        f"trials.csv, trials.json, summary.md, log.txt and the trial scenarios in {args.out}/"
    )
    return 0


def _bench(args) -> int:
    from oac_drake.analysis.run_checks import check_output_file
    from oac_drake.bench import run_bench

    _refuse_one_file((args.out, "--out", "the Markdown"), (args.json, "--json", "the JSON"))
    check_output_file(args.out, "--out")
    check_output_file(args.json, "--json")
    report = run_bench(quick=args.quick)
    print(report.markdown)
    for flag, path, text in (
        ("--out", args.out, report.markdown),
        ("--json", args.json, json.dumps(report.data, indent=2, allow_nan=False) + "\n"),
    ):
        if path:
            _write_output(path, text, flag)
            print(f"written to {path}")
    return 0


def _scenarios(args) -> int:
    from oac_drake.scenarios.scenario import arm_scenarios, builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        print(f"{name:16s} {load_scenario(name).description}")
    for name in arm_scenarios():
        print(f"{name:16s} {load_scenario(name).description} (by name, not in 'all')")
    return 0


def _arms(args) -> int:
    import numpy as np

    from oac_drake.model import nominal_arm
    from oac_drake.model.robots import ROBOTS

    print(f"{'name':8s} {'joints':>6s} {'reach [m]':>9s}  model")
    for name, spec in ROBOTS.items():
        arm = nominal_arm(name, "ee", 0.001)
        points, _ = arm.chain_points_at(spec.q0)
        # From X_2, as the scenario check measures it: joint 1 turns about it.
        reach = float(np.linalg.norm(np.diff(points[1:], axis=0), axis=1).sum())
        print(f"{name:8s} {arm.num_joints:6d} {reach:9.3f}  {spec.urdf_path()}")
    return 0


def _add_run_options(parser) -> None:
    """Where the runs of compare and sweep execute."""
    parser.add_argument(
        "--workers", type=int, help="worker processes (default: the cores; at most 4 per core)"
    )
    parser.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="where runs execute: a local process pool or Ray tasks",
    )
    parser.add_argument("--address", help="Ray cluster address (with --backend ray)")


def build_parser() -> argparse.ArgumentParser:
    """The ``oac-drake`` argument parser, one sub-command per action."""
    from oac_drake.diagrams.controller_configs import controller_names

    parser = argparse.ArgumentParser(
        prog="oac-drake", description="Obstacle avoidance for redundant arms on Drake."
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser("simulate", help="run one scenario with one controller")
    sim.add_argument("--scenario", required=True, help="built-in name or YAML file")
    sim.add_argument("--controller", default="adaptive", choices=sorted(controller_names()))
    sim.add_argument("--json", metavar="FILE", help="write the metrics to FILE")
    sim.add_argument("--meshcat", action="store_true", help="draw the run in Meshcat")
    sim.add_argument("--wait", action="store_true", help="with --meshcat: wait before exiting")
    sim.add_argument(
        "--html", metavar="FILE", help="write a replay of the run to FILE (opens offline)"
    )
    sim.add_argument("--duration", type=float, help="simulate this long instead [s]")
    sim.add_argument("--policy", choices=["abort", "closest"], help="override c > r policy")
    sim.add_argument("--payload", type=float, help="override the unknown payload [kg]")
    sim.set_defaults(run=_simulate)

    comp = commands.add_parser("compare", help="run controllers side by side on scenarios")
    comp.add_argument("--scenarios", nargs="+", help="all (the default), or names/files")
    comp.add_argument("--controllers", nargs="+", default=["all"], help="all, or names")
    comp.add_argument(
        "--arms",
        nargs="+",
        metavar="NAME",
        help="instead of --scenarios: these registry arms' scenarios (all, or names)",
    )
    comp.add_argument("--out", default="results", help="output folder")
    _add_run_options(comp)
    comp.add_argument(
        "--duration", type=float, help="run every scenario this long instead of its own [s]"
    )
    comp.add_argument(
        "--html",
        action="store_true",
        help="also write an HTML replay of every run (SCENARIO_CONTROLLER.html, in report.md)",
    )
    comp.set_defaults(run=_compare)

    sw = commands.add_parser("sweep", help="randomized trials with injected faults")
    sw.add_argument("--trials", type=int, default=20, help="number of random scenarios")
    sw.add_argument("--seed", type=int, default=1, help="seed of the trials")
    sw.add_argument("--controllers", nargs="+", default=["all"], help="all, or names")
    sw.add_argument("--faults", nargs="+", default=["all"], help="all, or fault names")
    sw.add_argument(
        "--arms",
        nargs="+",
        metavar="NAME",
        help="registry arms (all, or names): --trials trials on each",
    )
    sw.add_argument(
        "--arm-limit-rows",
        nargs="+",
        metavar="KIND",
        help="turn these arm-limit rows on in every trial: joint_limits, self_collision",
    )
    _add_run_options(sw)
    sw.add_argument("--out", default="sweep", help="output folder")
    sw.add_argument(
        "--duration",
        type=float,
        help="run every trial this long instead of its own [s]; the trial files say so",
    )
    sw.set_defaults(run=_sweep)

    bench = commands.add_parser("bench", help="measure the cost of a control step")
    bench.add_argument("--quick", action="store_true", help="fewer samples (under a minute)")
    bench.add_argument("--out", metavar="FILE", help="write the Markdown table to FILE")
    bench.add_argument("--json", metavar="FILE", help="write the rows and targets as JSON to FILE")
    bench.set_defaults(run=_bench)

    listing = commands.add_parser("scenarios", help="list the built-in scenarios")
    listing.set_defaults(run=_scenarios)

    arms = commands.add_parser("arms", help="list the arms loadable by name (needs [robots])")
    arms.set_defaults(run=_arms)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the ``oac-drake`` command line; returns its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return args.run(args)
    except KeyboardInterrupt:
        # Ctrl-C: what a run had not written is not written; no traceback,
        # nor one from a second Ctrl-C while the worker pool winds down.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("oac-drake: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (| head): Python's own recipe, no traceback.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except OacDrakeError as error:
        # The user's input: one line naming the field or flag, exit 2.
        print(f"oac-drake: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    except SystemExit as error:
        if error.code is None or isinstance(error.code, int):
            raise
        # A failed Drake assertion (pydrake raises SystemExit): a bug of ours.
        traceback.print_exc()
        return 1


if __name__ == "__main__":
    sys.exit(main())
