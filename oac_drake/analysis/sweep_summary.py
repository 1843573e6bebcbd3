"""The summary of a sweep: one row per (controller, fault), and its Markdown table."""

from __future__ import annotations

import itertools
import math

import numpy as np

_COMPLETED = ("ok", "overloaded", "relaxed", "barriers_relaxed", "overspeed")


def is_crash(row: dict) -> bool:
    """Whether a run ended in an error or a NaN figure."""
    if row.get("status") == "error":
        return True
    return any(isinstance(v, float) and math.isnan(v) for v in row.values())


def _p99(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if isinstance(r.get(key), (int, float))]
    return float(np.percentile(values, 99)) if values else None


def _smallest(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if isinstance(r.get(key), (int, float))]
    return float(min(values)) if values else None


def summarize_sweep(rows: list[dict], redundancy: int = 4) -> list[dict]:
    """One summary row per (arm, controller, fault), plus an "all" fault row.

    Rows of the registry arms (``sweep --arms``) carry their ``arm``, and each
    arm gets rows of its own (with an ``arm`` entry); the shipped arm's rows
    have none. A row's "c > r" compares its ``max_active_constraints`` with
    its own ``redundancy`` (what ``run_scenario`` reports), else with
    ``redundancy``.
    """
    summary = []
    arms = list(dict.fromkeys(r.get("arm") for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    faults = list(dict.fromkeys(r["fault"] for r in rows)) + ["all"]
    for arm, controller, fault in itertools.product(arms, controllers, faults):
        group = [
            r
            for r in rows
            if r.get("arm") == arm
            and r["controller"] == controller
            and (fault == "all" or r["fault"] == fault)
        ]
        if not group:
            continue
        ran = [r for r in group if not is_crash(r)]
        # A run with a NaN figure elsewhere still measured its collisions.
        measured = [r for r in group if r.get("status") != "error"]
        rms = np.array([r["ee_rms_error_m"] for r in ran]) if ran else np.zeros(0)
        # Each run's own r (a 6-joint arm's is 3), else the shipped arm's.
        within_r = [
            r for r in measured if r["max_active_constraints"] <= r.get("redundancy", redundancy)
        ]
        summary.append(
            {
                **({} if arm is None else {"arm": arm}),
                "controller": controller,
                "fault": fault,
                "trials": len(group),
                "completed": sum(r["status"] in _COMPLETED for r in ran),
                "runs_with_collision": sum(r["collisions"] > 0 for r in measured),
                "collisions_when_c_le_r": sum(r["collisions"] > 0 for r in within_r),
                "trials_c_gt_r": len(measured) - len(within_r),
                # None (no run measured it) rather than a clean 0.
                "worst_soi_penetration_m": max(
                    (v for r in measured if not math.isnan(v := r["max_soi_penetration_m"])),
                    default=None,
                ),
                "worst_joint_limit_margin_rad": _smallest(ran, "min_joint_limit_margin_rad"),
                "worst_joint_speed_ratio": max(
                    (
                        r["max_joint_speed_ratio"]
                        for r in ran
                        if r.get("max_joint_speed_ratio") is not None
                    ),
                    default=None,
                ),
                # Measured, whatever status the steps reported.
                "runs_over_speed": sum((r.get("max_joint_speed_ratio") or 0.0) > 1.0 for r in ran),
                "worst_self_clearance_m": _smallest(ran, "min_self_clearance_m"),
                "ee_rms_p50_m": float(np.percentile(rms, 50)) if rms.size else None,
                "ee_rms_p90_m": float(np.percentile(rms, 90)) if rms.size else None,
                # Smoothness: the p99 over runs of each run's torque-rate p99,
                # the largest rate of any run, the p99 of active-set changes.
                "torque_rate_p99_Nm_per_s": _p99(ran, "torque_rate_p99_Nm_per_s"),
                "torque_rate_max_Nm_per_s": max(
                    (r.get("torque_rate_max_Nm_per_s") or 0.0 for r in ran), default=None
                ),
                "active_set_changes_p99": _p99(ran, "active_set_changes"),
                # Runs with a joint torque ringing fast (torque_oscillation).
                "runs_ringing": sum((r.get("torque_oscillation_s") or 0.0) > 0.0 for r in ran),
                "aborts": sum(r["status"] == "aborted" for r in ran),
                "solver_failures": sum(r["status"] == "solver_failed" for r in ran),
                "barriers_relaxed": sum((r.get("steps_barriers_relaxed") or 0) > 0 for r in ran),
                "faults_latched": sum(r["status"] == "fault" for r in ran),
                # Wall-clock, so machine-dependent: the worst single step,
                # and the steps of all runs that overran the control period.
                "worst_step_us": max(
                    (r.get("controller_step_us_max") or 0.0 for r in ran), default=None
                ),
                "steps_over_period": sum(r.get("steps_over_period") or 0 for r in ran),
                "crashes": sum(is_crash(r) for r in group),
            }
        )
    return summary


def summary_markdown(summary: list[dict]) -> str:
    """The sweep summary as a Markdown table, one row per (controller, fault), per arm.

    A sweep with arm-limit rows on (its rows' ``arm_limit_rows``) says so in
    a line above the table.
    """
    header = [
        "controller",
        "fault",
        "trials",
        "completed",
        "runs w/ collision",
        "collisions (c≤r)",
        "trials c>r",
        "worst SOI pen [mm]",
        "worst joint margin [rad]",
        "worst speed / limit",
        "runs > v_max",
        "worst self clear [mm]",
        "ee RMS p50 [mm]",
        "ee RMS p90 [mm]",
        "τ rate p99 [N m/s]",
        "τ rate max [N m/s]",
        "runs ringing",
        "set changes p99",
        "aborts",
        "solver fails",
        "barriers relaxed",
        "worst step [ms]",
        "steps > period",
        "crashes",
    ]
    with_arm = any("arm" in s for s in summary)  # sweep --arms: a row per arm
    header = ["arm", *header] if with_arm else header
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    limit_rows = summary[0].get("arm_limit_rows") if summary else None
    if limit_rows:
        lines[:0] = [f"Arm-limit rows on in every trial: {', '.join(limit_rows)}", ""]
    for s in summary:

        def mm(v):
            return "-" if v is None else f"{1e3 * v:.2f}"

        def rad(v):
            return "-" if v is None else f"{v:.3f}"

        def num(v):
            return "-" if v is None else f"{v:.0f}"

        lines.append(
            "| "
            + " | ".join(
                [
                    *([s.get("arm", "-")] if with_arm else []),
                    s["controller"],
                    s["fault"],
                    str(s["trials"]),
                    str(s["completed"]),
                    str(s["runs_with_collision"]),
                    str(s["collisions_when_c_le_r"]),
                    str(s["trials_c_gt_r"]),
                    mm(s["worst_soi_penetration_m"]),
                    rad(s.get("worst_joint_limit_margin_rad")),
                    "-"
                    if s.get("worst_joint_speed_ratio") is None
                    else f"{s['worst_joint_speed_ratio']:.2f}",
                    str(s.get("runs_over_speed", 0)),
                    mm(s.get("worst_self_clearance_m")),
                    mm(s["ee_rms_p50_m"]),
                    mm(s["ee_rms_p90_m"]),
                    num(s.get("torque_rate_p99_Nm_per_s")),
                    num(s.get("torque_rate_max_Nm_per_s")),
                    str(s.get("runs_ringing", 0)),
                    num(s.get("active_set_changes_p99")),
                    str(s["aborts"]),
                    str(s["solver_failures"]),
                    str(s.get("barriers_relaxed", 0)),
                    "-" if s.get("worst_step_us") is None else f"{s['worst_step_us'] / 1e3:.1f}",
                    str(s.get("steps_over_period", 0)),
                    str(s["crashes"]),
                ]
            )
            + " |"
        )
    return "\n".join(lines)
