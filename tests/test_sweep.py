"""A few sweep trials under make test: every fault runs, nothing crashes."""

import json

import numpy as np
import pytest

from oac_drake.analysis.sweep import (
    FAULTS,
    random_scenario,
    summarize_sweep,
    summary_markdown,
    sweep,
)
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import load_scenario


def test_trials_are_repeatable_and_valid():
    a = random_scenario(3, seed=1, fault="none")
    b = random_scenario(3, seed=1, fault="none")
    assert a == b
    assert a != random_scenario(4, seed=1, fault="none")
    assert 1 <= len(a.obstacles) <= 6


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_changes_the_scenario(fault):
    base = random_scenario(0, seed=2, fault="none")
    faulty = random_scenario(0, seed=2, fault=fault)
    if fault == "none":
        assert faulty == base
        return
    assert faulty != base
    if fault == "payload":
        assert 0.0 <= faulty.payload_mass <= 5.0
    if fault == "fast_obstacle":
        assert max(np.linalg.norm(o.velocity) for o in faulty.obstacles) == pytest.approx(0.5)
    if fault == "appearing_obstacle":
        assert max(o.appear_time for o in faulty.obstacles) > 0.0


def _segment_distance(p, a, b):
    t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(p - (a + t * (b - a)))


@pytest.mark.parametrize("trial", range(0, 40, 4))
def test_fault_free_trials_leave_room_to_avoid(trial):
    """A fault-free trial's SOIs keep clear of the base, the task and each other.

    Every obstacle of a fault-free trial keeps, over the whole run, its SOI
    5 cm clear of the base column, 3 cm clear of the end-effector reference,
    and 8 cm clear of every other SOI (unless both are static and overlap
    deeply): a link is never caught between two SOIs, nor an SOI on the task.
    """
    from pydrake.multibody.plant import MultibodyPlant

    from oac_drake.model.arm import add_arm

    scenario = random_scenario(trial, seed=1, fault="none")
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant)
    start = arm.chain_points_at(np.asarray(scenario.initial_positions))[0][-1]
    goal = np.asarray(scenario.waypoints[0])
    times = np.linspace(0.0, scenario.duration, 301)
    tau = np.clip((times - scenario.start_delay) / scenario.durations[0], 0.0, 1.0)
    ee = start + (10 * tau**3 - 15 * tau**4 + 6 * tau**5)[:, None] * (goal - start)
    paths = [
        np.asarray(o.center) + times[:, None] * np.asarray(o.velocity) for o in scenario.obstacles
    ]
    base = (np.zeros(3), np.array([0.0, 0.0, 0.36]))
    for o, path in zip(scenario.obstacles, paths):
        assert min(_segment_distance(p, *base) for p in path) >= o.soi_radius + 0.05 - 2e-3
        assert np.min(np.linalg.norm(path - ee, axis=1)) >= o.soi_radius + 0.03 - 2e-3
    for i, (a, pa) in enumerate(zip(scenario.obstacles, paths)):
        for b, pb in zip(scenario.obstacles[i + 1 :], paths[i + 1 :]):
            distance = np.linalg.norm(pa - pb, axis=1)
            static = not np.any(a.velocity) and not np.any(b.velocity)
            if static and distance[0] < max(a.soi_radius, b.soi_radius):
                continue
            assert np.min(distance - a.soi_radius - b.soi_radius) >= 0.08 - 2e-3


@pytest.mark.slow
def test_small_sweep_runs_every_fault_without_crash(tmp_path):
    faults = ["none", "noise", "delay", "fast_obstacle", "start_inside_soi"]
    rows, summary = sweep(
        5, 1, ["adaptive", "qp"], faults, tmp_path, workers=2, duration=1.0, progress=False
    )
    assert len(rows) == 10
    assert not [r for r in rows if r["crash"]], [r.get("error") for r in rows if r["crash"]]
    assert {r["fault"] for r in rows} == set(faults)
    assert (tmp_path / "summary.md").read_text().startswith("| controller | fault |")
    assert len(json.loads((tmp_path / "trials.json").read_text())) == 10
    assert len(list((tmp_path / "trials").glob("*.yaml"))) == 5
    totals = [s for s in summary if s["fault"] == "all"]
    assert {s["controller"] for s in totals} == {"adaptive", "qp"}
    assert all(s["trials"] == 5 for s in totals)


def test_summary_counts_crashes_and_overloads():
    rows = [
        {
            "controller": "a",
            "fault": "none",
            "status": "ok",
            "collisions": 0,
            "max_active_constraints": 2,
            "max_soi_penetration_m": 0.001,
            "ee_rms_error_m": 0.002,
            "controller_step_us_max": 800.0,
            "steps_over_period": 0,
            "max_joint_speed_ratio": 0.7,
        },
        {
            "controller": "a",
            "fault": "none",
            "status": "aborted",
            "collisions": 3,
            "max_active_constraints": 6,
            "max_soi_penetration_m": 0.03,
            "ee_rms_error_m": 0.1,
            "controller_step_us_max": 6500.0,
            "steps_over_period": 40,
            "max_joint_speed_ratio": 2.5,
        },
        {"controller": "a", "fault": "none", "status": "error", "error": "boom"},
    ]
    (none, _) = summarize_sweep(rows)
    assert none["crashes"] == 1 and none["aborts"] == 1
    assert none["runs_with_collision"] == 1 and none["collisions_when_c_le_r"] == 0
    assert none["trials_c_gt_r"] == 1
    # Timing over the runs that ran: the worst step, and all overruns added up.
    assert none["worst_step_us"] == 6500.0 and none["steps_over_period"] == 40
    assert "| 6.5 | 40 |" in summary_markdown([none])
    # The fastest joint of any run that ran, against its limit.
    assert none["worst_joint_speed_ratio"] == 2.5
    # and how many runs passed one (0.7 and 2.5: one), next to it.
    assert none["runs_over_speed"] == 1
    assert "| 2.50 | 1 |" in summary_markdown([none])


def test_unknown_fault_is_refused(tmp_path):
    with pytest.raises(InvalidInputError, match="gremlins"):
        sweep(1, 1, ["adaptive"], ["gremlins"], tmp_path, progress=False)


@pytest.mark.parametrize("trials", [0, -3])
def test_a_sweep_without_trials_is_refused(tmp_path, trials):
    with pytest.raises(InvalidInputError, match="trials"):
        sweep(trials, 1, ["adaptive"], ["none"], tmp_path, progress=False)


def test_arm_limit_rows_go_into_every_trial_and_row(tmp_path):
    rows, summary = sweep(
        2,
        1,
        ["adaptive"],
        ["none"],
        tmp_path,
        workers=1,
        duration=0.2,
        progress=False,
        arm_limit_rows=["self_collision", "joint_limits", "self_collision"],
    )
    expected = ["self_collision", "joint_limits"]
    for path in sorted((tmp_path / "trials").glob("*.yaml")):
        assert load_scenario(path).arm_limit_rows == expected
    assert [r["arm_limit_rows"] for r in rows] == [expected, expected]
    assert not [r for r in rows if r["crash"]], [r.get("error") for r in rows]
    assert all(s["arm_limit_rows"] == expected for s in summary)
    text = (tmp_path / "summary.md").read_text()
    assert text.startswith("Arm-limit rows on in every trial: self_collision, joint_limits")


def test_a_sweep_without_arm_limit_rows_records_none(tmp_path):
    rows, summary = sweep(1, 1, ["adaptive"], ["none"], tmp_path, duration=0.1, progress=False)
    assert rows[0]["arm_limit_rows"] == [] and summary[0]["arm_limit_rows"] == []
    assert load_scenario(next((tmp_path / "trials").glob("*.yaml"))).arm_limit_rows == []


def test_unknown_arm_limit_rows_are_refused(tmp_path):
    with pytest.raises(InvalidInputError, match=r"elbow_pads.*joint_limits.*self_collision"):
        sweep(1, 1, ["adaptive"], ["none"], tmp_path, progress=False, arm_limit_rows=["elbow_pads"])
    assert not (tmp_path / "trials").exists()


def test_runs_warnings_go_to_the_log_file_and_one_line_to_the_console(
    tmp_path, monkeypatch, caplog
):
    """A sweep's runs keep their warnings in log.txt; the console gets one line."""
    import logging

    import oac_drake.simulation as simulation

    real = simulation.run_scenario

    def warning_run(scenario, controller, **kwargs):
        controller_log = logging.getLogger("oac_drake.systems.adaptive_controller")
        controller_log.warning("joint %d too fast", 3)
        controller_log.warning("joint %d too fast again", 3)
        controller_log.info("not a warning")
        return real(scenario, controller, **kwargs)

    monkeypatch.setattr(simulation, "run_scenario", warning_run)
    with caplog.at_level(logging.INFO):
        sweep(2, 1, ["adaptive"], ["none"], tmp_path, workers=1, duration=0.05, progress=False)
    lines = (tmp_path / "log.txt").read_text().splitlines()
    prefix = "adaptive: WARNING oac_drake.systems.adaptive_controller: joint 3 too fast"
    assert lines == [
        f"trial_0000 {prefix}",
        f"trial_0000 {prefix} again",
        f"trial_0001 {prefix}",
        f"trial_0001 {prefix} again",
    ]
    console = [(r.name, r.levelno, r.getMessage()) for r in caplog.records]
    assert ("oac_drake.systems.adaptive_controller", logging.INFO, "not a warning") in console
    warnings = [c for c in console if c[1] >= logging.WARNING]
    assert warnings == [
        (
            "oac_drake.analysis.sweep",
            logging.WARNING,
            f"2 of 2 runs logged warnings (4 lines), in {tmp_path / 'log.txt'}",
        )
    ]
    # The loggers propagate again after the runs.
    assert logging.getLogger("oac_drake").propagate and logging.getLogger("drake").propagate


def test_a_second_sweep_into_the_folder_leaves_only_its_own_trial_files(tmp_path):
    sweep(3, 1, ["none"], ["none"], tmp_path, workers=1, duration=0.05, progress=False)
    (tmp_path / "trials" / "notes.yaml").write_text("kept: true\n")  # not a trial file
    sweep(1, 2, ["none"], ["none"], tmp_path, workers=1, duration=0.05, progress=False)
    names = sorted(p.name for p in (tmp_path / "trials").glob("*.yaml"))
    assert names == ["notes.yaml", "trial_0000.yaml"]


def test_the_summary_counts_c_above_each_runs_own_r():
    """A 6-joint arm has r = 3: four active pairs are more than it has rows."""
    from oac_drake.analysis.sweep_summary import summarize_sweep

    def row(r, active, collisions):
        return {
            "controller": "none", "fault": "start_inside_soi", "status": "ok", "crash": False,
            "redundancy": r, "max_active_constraints": active, "collisions": collisions,
            "max_soi_penetration_m": 0.01, "ee_rms_error_m": 0.001, "active_set_changes": 1,
        }  # fmt: skip

    summary = summarize_sweep([row(3, 4, 1001), row(3, 3, 0), row(4, 4, 5)])
    entry = summary[0]
    assert entry["trials_c_gt_r"] == 1 and entry["collisions_when_c_le_r"] == 1


def test_a_run_with_a_nan_figure_keeps_its_collisions_and_a_crashed_group_no_clean_soi():
    """A NaN elsewhere dropped a run's collisions, and a group of errors read 0.00 mm."""
    from oac_drake.analysis.sweep_summary import summarize_sweep, summary_markdown

    diverged = {
        "controller": "k", "fault": "none", "status": "ok", "max_active_constraints": 1,
        "collisions": 3, "max_soi_penetration_m": 0.05, "ee_rms_error_m": float("nan"),
    }  # fmt: skip
    errored = {"controller": "q", "fault": "none", "status": "error", "error": "boom"}
    by_controller = {s["controller"]: s for s in summarize_sweep([diverged, errored])}
    k, q = by_controller["k"], by_controller["q"]
    assert k["crashes"] == 1 and k["runs_with_collision"] == 1
    assert k["worst_soi_penetration_m"] == 0.05
    assert q["crashes"] == 1 and q["worst_soi_penetration_m"] is None
    q_line = next(line for line in summary_markdown([q]).splitlines() if line.startswith("| q "))
    assert "0.00" not in q_line


def test_a_shortened_sweep_writes_its_duration_into_the_trial_files(tmp_path):
    """A trial file, given to simulate, reruns the run as it was made."""
    rows, _ = sweep(1, 1, ["none"], ["none"], tmp_path, workers=1, duration=0.05, progress=False)
    trial = load_scenario(str(tmp_path / "trials" / "trial_0000.yaml"))
    assert trial.duration == 0.05
    from oac_drake.simulation import run_scenario

    again = run_scenario(trial, "none").metrics
    assert again["ee_rms_error_m"] == rows[0]["ee_rms_error_m"]


def test_a_sweep_stopped_before_its_results_leaves_none_of_an_earlier_sweeps(
    tmp_path, monkeypatch, capsys
):
    """Its trials replace the earlier ones first: the earlier results would misname them."""
    import importlib

    from oac_drake import cli
    from oac_drake.analysis.sweep import RESULT_FILES

    compare = importlib.import_module("oac_drake.analysis.compare")  # not the function

    sweep(2, 1, ["none"], ["none"], tmp_path, workers=1, duration=0.05, progress=False)
    assert all((tmp_path / name).is_file() for name in RESULT_FILES)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "run_many", interrupted)
    argv = ["sweep", "--trials", "1", "--seed", "7", "--controllers", "none", "--faults", "none"]
    code = cli.main([*argv, "--out", str(tmp_path), "--duration", "0.05", "--workers", "1"])
    assert code == 130 and "oac-drake: interrupted" in capsys.readouterr().err
    assert not any((tmp_path / name).exists() for name in RESULT_FILES)
    assert [p.name for p in (tmp_path / "trials").glob("*.yaml")] == ["trial_0000.yaml"]


def test_each_arm_of_a_sweep_over_arms_gets_summary_rows_of_its_own():
    """With --arms z1 ur5 both arms' runs went into one row per controller and fault."""
    from oac_drake.analysis.sweep_summary import summarize_sweep

    def row(arm, penetration):
        return {
            "arm": arm, "controller": "qp", "fault": "none", "status": "ok", "crash": False,
            "redundancy": 3, "max_active_constraints": 1, "collisions": 0,
            "max_soi_penetration_m": penetration, "ee_rms_error_m": 0.001,
            "active_set_changes": 1,
        }  # fmt: skip

    summary = summarize_sweep([row("z1", 0.004), row("ur5", 0.0), row("z1", 0.001)])
    worst = {(s["arm"], s["fault"]): s["worst_soi_penetration_m"] for s in summary}
    assert worst == {("z1", "none"): 0.004, ("z1", "all"): 0.004, ("ur5", "none"): 0.0,
                     ("ur5", "all"): 0.0}  # fmt: skip
    table = summary_markdown(summary).splitlines()
    assert table[0].startswith("| arm | controller |") and table[2].startswith("| z1 | qp |")
