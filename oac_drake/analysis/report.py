"""report.md: a table per scenario, best of each column marked, and the set-up."""

from __future__ import annotations

import math
import os
import platform
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from oac_drake.analysis.markdown import table_row

#: Columns of the report: key, header, scale, format, which end is best.
COLUMNS = (
    ("status", "status", None, "{}", None),
    ("max_soi_penetration_m", "SOI penetration [mm]", 1e3, "{:.2f}", "min"),
    ("min_clearance_m", "min clearance [mm]", 1e3, "{:.1f}", "max"),
    ("collisions", "collision steps", None, "{}", "min"),
    ("ee_rms_error_m", "ee RMS [mm]", 1e3, "{:.2f}", "min"),
    ("ee_max_error_m", "ee max [mm]", 1e3, "{:.2f}", "min"),
    ("ee_final_error_m", "ee final [mm]", 1e3, "{:.2f}", "min"),
    ("ee_rot_rms_error_rad", "rotation RMS [mrad]", 1e3, "{:.1f}", "min"),
    ("ee_rot_final_error_rad", "rotation final [mrad]", 1e3, "{:.1f}", "min"),
    ("min_joint_limit_margin_rad", "min joint-limit margin [rad]", None, "{:.3f}", "max"),
    ("max_joint_speed_ratio", "max joint speed / limit", None, "{:.2f}", "min"),
    ("min_self_clearance_m", "min self clearance [mm]", 1e3, "{:.1f}", "max"),
    ("max_active_constraints", "max active", None, "{}", None),
    ("torque_effort_N2m2s", "effort [N²m²s]", None, "{:.0f}", "min"),
    ("kinetic_energy_integral_J_s", "KE integral [J s]", None, "{:.3f}", "min"),
    ("torque_rate_p99_Nm_per_s", "torque rate p99 [N m/s]", None, "{:.0f}", "min"),
    ("torque_rate_max_Nm_per_s", "torque rate max [N m/s]", None, "{:.0f}", "min"),
    ("torque_oscillation_s", "torque ringing [s]", None, "{:.3f}", "min"),
    ("active_set_changes", "active-set changes", None, "{}", "min"),
    ("ee_rms_jerk_m_per_s3", "ee RMS jerk [m/s³]", None, "{:.1f}", "min"),
    ("controller_step_us_median", "step median [µs]", None, "{:.0f}", "min"),
    ("controller_step_us_p99", "step p99 [µs]", None, "{:.0f}", "min"),
    ("controller_step_us_max", "step max [µs]", None, "{:.0f}", "min"),
    ("steps_over_period", "steps > period", None, "{}", "min"),
    ("real_time_factor", "RTF", None, "{:.2f}", "max"),
)


def _cell(row: dict, key, scale, fmt) -> str:
    value = row.get(key)
    if value is None or value == "":
        return "-"
    if isinstance(value, float) and scale:
        value *= scale
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def scenario_table(rows: list[dict]) -> str:
    """A Markdown table, controllers as rows; the best value of a column in bold.

    A cell is bold when it reads as the best one does: values that differ
    below the column's precision are shown, and ranked, as equal.
    """
    ok = [r for r in rows if r.get("status") != "error"]
    best = {}
    for key, _, scale, fmt, direction in COLUMNS:
        # NaN left out: min and max with a NaN depend on where it stands.
        values = [
            r[key] for r in ok if isinstance(r.get(key), (int, float)) and not math.isnan(r[key])
        ]
        if direction and values:
            value = min(values) if direction == "min" else max(values)
            best[key] = _cell({key: value}, key, scale, fmt)
    header = ["controller"] + [c[1] for c in COLUMNS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        if row.get("status") == "error":
            lines.append(table_row([row["controller"], f"error: {row.get('error', '')}"]))
            continue
        cells = [row["controller"]]
        for key, _, scale, fmt, _ in COLUMNS:
            text = _cell(row, key, scale, fmt)
            value = row.get(key)
            numeric = isinstance(value, (int, float)) and not math.isnan(value)
            if key in best and numeric and text == best[key]:
                text = f"**{text}**"
            cells.append(text)
        lines.append(table_row(cells))
    return "\n".join(lines)


def _versions() -> str:
    parts = []
    for package in ("oac-drake", "drake", "numpy", "osqp", "scipy"):
        try:
            parts.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(parts)


def write_report(rows: list[dict], plots: dict, out: Path, duration: float | None) -> Path:
    """Writes report.md in ``out``."""
    from oac_drake.scenarios.scenario import load_scenario

    lines = ["# Controller comparison", ""]
    host = platform.node() or "this machine"
    lines.append(
        f"Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC} on {host}: "
        f"{platform.platform()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"{_versions()}."
    )
    lines.append("")
    lines.append(
        "Metrics are computed from logs of the plant, the same way for every controller; "
        "step time and status are what each controller reports. Bold: the best of a column."
    )
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        subset = [r for r in rows if r["scenario"] == scenario]
        lines += ["", f"## {scenario}", ""]
        try:
            s = load_scenario(scenario)
            steps = (
                f"Plant time step {s.time_step * 1e3:g} ms, control period "
                f"{s.control_period * 1e3:g} ms, duration {duration or s.duration:g} s, "
                f"{len(s.obstacles)} obstacle(s), payload {s.payload_mass:g} kg. {s.description}."
            )
            lines += [steps, ""]
        except Exception:  # a scenario file that failed to load is in the rows already
            pass
        lines.append(scenario_table(subset))
        for name, file in plots.get(scenario, {}).items():
            lines += ["", f"![{scenario} {name}]({file})"]
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
