"""compare: files, columns, and a failing run recorded as an error row."""

import csv
import json

import pytest
import yaml

from oac_drake.analysis.compare import RunSpec, compare, run_one
from oac_drake.analysis.report import scenario_table
from oac_drake.errors import InvalidInputError, ScenarioError
from oac_drake.metrics import METRIC_KEYS
from oac_drake.scenarios.scenario import load_scenario


def test_compare_writes_every_file_and_records_failures(tmp_path):
    broken = load_scenario("elbow_sphere").to_dict()
    broken.update(name="broken", arm_model=str(tmp_path / "missing_arm.urdf"))
    broken_file = tmp_path / "broken.yaml"
    broken_file.write_text(yaml.safe_dump(broken))
    out = tmp_path / "out"
    rows = compare(
        ["elbow_sphere", "moving_sphere", str(broken_file)],
        ["none", "adaptive"],
        out,
        workers=2,
        duration=0.3,
        progress=False,
    )
    assert len(rows) == 6
    errors = [r for r in rows if r["status"] == "error"]
    assert {r["scenario"] for r in errors} == {"broken"}
    assert all("missing_arm.urdf" in r["error"] for r in errors)
    for name in ("results.csv", "results.json", "report.md"):
        assert (out / name).is_file()
    with open(out / "results.csv") as stream:
        table = list(csv.DictReader(stream))
    assert len(table) == 6
    assert set(METRIC_KEYS) <= set(table[0])
    assert json.loads((out / "results.json").read_text())[0]["scenario"] == "elbow_sphere"
    for scenario in ("elbow_sphere", "moving_sphere"):
        for plot in ("clearance", "ee_error", "torques", "torque_rate", "kinetic_energy"):
            png = out / f"{scenario}_{plot}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    assert "## elbow_sphere" in report and "error:" in report and "drake" in report
    assert "torque rate p99" in report and "active-set changes" in report


def test_table_marks_the_best_of_each_column():
    rows = [
        {
            "scenario": "s",
            "controller": "a",
            "status": "ok",
            "ee_rms_error_m": 0.002,
            "collisions": 3,
        },
        {
            "scenario": "s",
            "controller": "b",
            "status": "ok",
            "ee_rms_error_m": 0.001,
            "collisions": 0,
        },
    ]
    table = scenario_table(rows)
    line_a, line_b = table.splitlines()[2:]
    assert "**1.00**" in line_b and "**0**" in line_b
    assert "**" not in line_a


@pytest.mark.parametrize("order", [(0, 1, 2), (1, 0, 2), (2, 1, 0)])
def test_a_nan_cell_neither_wins_nor_hides_the_best(order):
    """With a NaN first in the column no cell was bold; with it second, 1.00 was."""
    values = [float("nan"), 0.001, 0.002]
    rows = [
        {"scenario": "s", "controller": f"c{i}", "status": "ok", "ee_rms_error_m": values[i]}
        for i in order
    ]
    lines = {line.split(" | ")[0]: line for line in scenario_table(rows).splitlines()[2:]}
    assert "**1.00**" in lines["| c1"]
    assert "**" not in lines["| c0"] and "**" not in lines["| c2"]


def test_cells_that_read_the_same_are_bold_together():
    """6e-7 m of SOI penetration reads 0.00 mm, as 0 does: both are the best."""
    rows = [
        {"scenario": "s", "controller": c, "status": "ok", "max_soi_penetration_m": v}
        for c, v in (("a", 0.0), ("b", 6.0e-7), ("c", 0.002))
    ]
    lines = {line.split(" | ")[0]: line for line in scenario_table(rows).splitlines()[2:]}
    assert "**0.00**" in lines["| a"] and "**0.00**" in lines["| b"]
    assert "**" not in lines["| c"]


def test_scenarios_are_checked_before_any_run(tmp_path):
    with pytest.raises(ScenarioError, match="nope"):
        compare(["elbow_sphere", "nope"], ["none"], tmp_path, workers=1, progress=False)
    twin = load_scenario("elbow_sphere").to_dict()
    (tmp_path / "twin.yaml").write_text(yaml.safe_dump(twin))
    with pytest.raises(InvalidInputError, match="both named 'elbow_sphere'"):
        compare(["elbow_sphere", str(tmp_path / "twin.yaml")], ["none"], tmp_path, progress=False)
    assert not list(tmp_path.glob("*.csv"))


@pytest.mark.parametrize(
    "options, match",
    [
        (dict(duration=-1.0), "duration"),
        (dict(duration=float("nan")), "duration"),
        (dict(duration=float("inf")), "duration"),
        (dict(workers=0), "workers"),
        (dict(workers=-2), "workers"),
    ],
)
def test_bad_run_options_are_refused(tmp_path, options, match):
    with pytest.raises(InvalidInputError, match=match):
        compare(["elbow_sphere"], ["none"], tmp_path, progress=False, **options)


def test_a_drake_assertion_becomes_an_error_row(monkeypatch):
    """A failed Drake assertion is one run's row, not the end of the comparison.

    pydrake raises SystemExit for a failed Drake assertion.
    """
    import oac_drake.simulation

    def assertion_failure(*args, **kwargs):
        raise SystemExit("Failure at some/file.cc:42 in f(): condition 'x' failed.")

    monkeypatch.setattr(oac_drake.simulation, "run_scenario", assertion_failure)
    row = run_one(RunSpec("elbow_sphere", "none", 0.1))["metrics"]
    assert row["status"] == "error" and "condition 'x' failed" in row["error"]


def test_scenario_names_that_are_not_file_names_still_give_plots(tmp_path):
    data = load_scenario("elbow_sphere").to_dict()
    data["name"] = "my/elbow sphere"
    (tmp_path / "odd.yaml").write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    rows = compare(
        [str(tmp_path / "odd.yaml")], ["none"], out, workers=1, duration=0.1, progress=False
    )
    assert rows[0]["status"] != "error"
    assert (out / "my_elbow_sphere_clearance.png").is_file()


def test_a_runs_warnings_reach_the_console_with_its_names(tmp_path, monkeypatch, caplog):
    """Compare passes each run's warnings on, after the runs, named by scenario and controller."""
    import logging

    import oac_drake.simulation as simulation

    real = simulation.run_scenario

    def warning_run(scenario, controller, **kwargs):
        logging.getLogger("oac_drake.systems.qp_controller").warning("joint %d too fast", 2)
        return real(scenario, controller, **kwargs)

    monkeypatch.setattr(simulation, "run_scenario", warning_run)
    with caplog.at_level(logging.WARNING):
        compare(["elbow_sphere"], ["none"], tmp_path, workers=1, duration=0.05, progress=False)
    assert [(r.name, r.getMessage()) for r in caplog.records] == [
        (
            "oac_drake.analysis.compare",
            "elbow_sphere / none: WARNING oac_drake.systems.qp_controller: joint 2 too fast",
        )
    ]


def test_a_second_compare_into_the_folder_leaves_none_of_the_first_ones_plots(tmp_path):
    from oac_drake.analysis.plots import plot_files

    out = tmp_path / "out"
    runs = {"duration": 0.05, "progress": False, "workers": 1}
    compare(["elbow_sphere", "two_spheres"], ["none", "adaptive"], out, html=True, **runs)
    first = {p.name for p in out.iterdir()}
    assert set(plot_files("two_spheres")) <= first and "two_spheres_none.html" in first
    (out / "notes.txt").write_text("mine")  # not the compare's
    compare(["elbow_sphere"], ["none"], out, html=True, **runs)
    second = {p.name for p in out.iterdir()}
    expected = {"results.csv", "results.json", "report.md", "notes.txt", "elbow_sphere_none.html"}
    assert second == expected | set(plot_files("elbow_sphere"))
