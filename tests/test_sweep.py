"""A few sweep trials under make test: every fault runs, nothing crashes."""

import json

import numpy as np
import pytest

from oac_drake.analysis.sweep import FAULTS, random_scenario, summarize_sweep, sweep
from oac_drake.errors import InvalidInputError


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
        },
        {
            "controller": "a",
            "fault": "none",
            "status": "aborted",
            "collisions": 3,
            "max_active_constraints": 6,
            "max_soi_penetration_m": 0.03,
            "ee_rms_error_m": 0.1,
        },
        {"controller": "a", "fault": "none", "status": "error", "error": "boom"},
    ]
    (none, _) = summarize_sweep(rows)
    assert none["crashes"] == 1 and none["aborts"] == 1
    assert none["runs_with_collision"] == 1 and none["collisions_when_c_le_r"] == 0
    assert none["trials_c_gt_r"] == 1


def test_unknown_fault_is_refused(tmp_path):
    with pytest.raises(InvalidInputError, match="gremlins"):
        sweep(1, 1, ["adaptive"], ["gremlins"], tmp_path, progress=False)
