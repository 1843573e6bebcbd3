"""PNG plots of one scenario, every controller on the same axes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from oac_drake.analysis.names import file_name  # noqa: E402


def plot_scenario(scenario: str, runs: dict[str, dict], out: Path) -> dict[str, str]:
    """Writes the four plots of a scenario; returns {plot name: file name}."""
    files = {}
    colors = {name: f"C{i}" for i, name in enumerate(runs)}

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, s in runs.items():
        ax.plot(
            s["time"], 1e3 * _finite(s["soi_clearance"]), color=colors[name], label=f"{name}: SOI"
        )
        ax.plot(
            s["time"],
            1e3 * _finite(s["physical_clearance"]),
            color=colors[name],
            linestyle="--",
            label=f"{name}: physical",
        )
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set(
        xlabel="time [s]",
        ylabel="clearance [mm]",
        title=f"{scenario}: SOI clearance (solid) and physical clearance (dashed)",
    )
    ax.legend(fontsize=7, ncol=2)
    files["clearance"] = _save(fig, out, f"{scenario}_clearance.png")

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, s in runs.items():
        ax.plot(s["time"], 1e3 * s["ee_error"], color=colors[name], label=name)
    ax.set(xlabel="time [s]", ylabel="end-effector error [mm]", title=f"{scenario}: tracking error")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.legend(fontsize=8)
    files["ee_error"] = _save(fig, out, f"{scenario}_ee_error.png")

    fig, axes = plt.subplots(
        len(runs), 1, figsize=(8, 2.0 * len(runs) + 1), sharex=True, squeeze=False
    )
    for ax, (name, s) in zip(axes[:, 0], runs.items()):
        ax.plot(s["time"], s["torques"])
        ax.set_ylabel(f"{name}\n[N m]", fontsize=8)
    axes[0, 0].set_title(f"{scenario}: joint torques (joints 1-7)")
    axes[-1, 0].set_xlabel("time [s]")
    files["torques"] = _save(fig, out, f"{scenario}_torques.png")

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, s in runs.items():
        rate = np.asarray(s["torque_rate"])
        ax.plot(s["time"][: rate.size], rate, color=colors[name], label=name, linewidth=0.8)
    ax.set(
        xlabel="time [s]",
        ylabel="torque rate [N m/s]",
        title=f"{scenario}: largest joint torque rate (max over each plotted interval)",
    )
    ax.set_yscale("symlog", linthresh=10.0)
    ax.legend(fontsize=8)
    files["torque_rate"] = _save(fig, out, f"{scenario}_torque_rate.png")

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, s in runs.items():
        ax.plot(s["time"], s["kinetic_energy"], color=colors[name], label=name)
    ax.set(xlabel="time [s]", ylabel="kinetic energy [J]", title=f"{scenario}: kinetic energy")
    ax.legend(fontsize=8)
    files["kinetic_energy"] = _save(fig, out, f"{scenario}_kinetic_energy.png")
    return files


def _finite(values: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(values), values, np.nan)


#: The plots :func:`plot_scenario` writes for a scenario, by kind.
PLOT_KINDS = ("clearance", "ee_error", "torques", "torque_rate", "kinetic_energy")


def plot_files(scenario: str) -> list[str]:
    """The file names of a scenario's plots, as :func:`plot_scenario` writes them."""
    return [file_name(f"{scenario}_{kind}.png") for kind in PLOT_KINDS]


def _save(fig, out: Path, name: str) -> str:
    name = file_name(name)
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name
