"""`oac-drake bench --quick --json` runs and reports every row (structure and sanity, not speed)."""

import json
import math

import pytest

from oac_drake.bench import python_systems
from oac_drake.cli import main

ROW_FIELDS = {
    "key",
    "what",
    "median_us",
    "p99_us",
    "to_plant_step",
    "to_diffik_step",
    "real_time_factor",
    "to_plant_alone_rtf",
}


@pytest.fixture(scope="module")
def quick_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert (
        main(["bench", "--quick", "--out", str(out / "b.md"), "--json", str(out / "b.json")]) == 0
    )
    return json.loads((out / "b.json").read_text()), (out / "b.md").read_text()


def test_the_quick_report_says_what_it_leaves_out(quick_bench):
    data, markdown = quick_bench
    assert not any(row["key"] == "controller:diffik" for row in data["rows"])
    assert "`--quick` runs `adaptive` and `qp` only: no `diffik` step" in markdown


def test_quick_bench_rows(quick_bench):
    data, _ = quick_bench
    rows = {row["key"]: row for row in data["rows"]}
    assert len(rows) == len(data["rows"])  # keys are unique
    expected = {"plant", "python_floor", "structure_floor", "controller:adaptive"}
    expected |= {"controller:qp", "solver:qp"}
    expected.add("perception:point_cloud")
    expected |= {f"path:adaptive:{key}" for key in ("noise", "scene", "pose")}
    expected |= {
        f"constraints:{kind}:{k}"
        for kind in ("static", "moving")
        for k in (1, 10, 100, 1000, 10000)
    }
    assert expected <= set(rows), sorted(expected - set(rows))
    plant = rows["plant"]
    for row in data["rows"]:
        assert ROW_FIELDS <= set(row), row
        assert row["to_diffik_step"] is None  # the quick run has no diffik
        if row["median_us"] is not None:
            assert row["median_us"] > 0, row
            assert row["p99_us"] is None or row["p99_us"] >= row["median_us"], row
            assert math.isclose(row["to_plant_step"], row["median_us"] / plant["median_us"])
        if row["real_time_factor"] is not None:
            assert row["real_time_factor"] > 0
            assert math.isclose(
                row["to_plant_alone_rtf"], row["real_time_factor"] / plant["real_time_factor"]
            )
    assert plant["to_plant_step"] == 1.0 and plant["to_plant_alone_rtf"] == 1.0
    assert rows["python_floor"]["median_us"] is None and rows["python_floor"]["real_time_factor"]
    structure = rows["structure_floor"]
    assert structure["median_us"] > 0 and structure["real_time_factor"] > 0
    for name in ("adaptive", "qp"):
        assert rows[f"controller:{name}"]["measured_run_real_time_factor"] > 0
    # The paths elbow_sphere's loop does not take: loops alone, no step of their own.
    for key in ("noise", "scene", "pose"):
        path = rows[f"path:adaptive:{key}"]
        assert path["median_us"] is None and path["real_time_factor"] > 0, path
    # The perception row is measured on a full 320x240 cloud, thinned to fewer obstacles.
    frame = rows["perception:point_cloud"]
    assert frame["points_in"] == 320 * 240 and 0 < frame["points_out"] < frame["points_in"]
    # The QP solve is a part of the qp controller's step.
    assert rows["solver:qp"]["median_us"] < rows["controller:qp"]["median_us"]


def test_quick_bench_budget_and_targets(quick_bench):
    data, markdown = quick_bench
    rows = {row["key"]: row for row in data["rows"]}
    budget = data["budget"]
    assert math.isclose(budget["plant_wall_us"], 1e3 / rows["plant"]["real_time_factor"])
    loop = budget["adaptive_loop_wall_us"]
    step = rows["controller:adaptive"]["median_us"]
    assert math.isclose(loop, step + budget["plant_wall_us"] + budget["adaptive_rest_us"])
    assert {"controller", "obstacle_constraints"} <= set(budget["adaptive_python_systems"])
    growth = (
        rows["constraints:static:10000"]["median_us"] / rows["constraints:static:1000"]["median_us"]
    )
    assert math.isclose(data["growth_1k_to_10k"], growth)
    assert data["peak_memory_10k_mb"] > 0
    targets = data["targets"]
    assert len(targets) == 8  # no diffik in the quick run: no ratio to it
    for t in targets:
        assert t["met"] == (
            t["measured"] <= t["limit"] if t["at_most"] else t["measured"] >= t["limit"]
        )
    assert data["run"]["kernels"] in ("numba", "numpy") and data["run"]["quick"] is True
    # The Markdown is made from the same rows.
    assert markdown.startswith("# Benchmarks")
    for row in data["rows"]:
        assert f"| {row['what']} |" in markdown
    assert markdown.count("| met |") + markdown.count("| NOT met |") == len(targets)


def test_the_structure_floor_steps_once_a_period_and_keeps_each_turns_median():
    from oac_drake.bench.measure import StructureFloor

    floor = StructureFloor(0.01)
    counts = [len(floor._times)]  # the 50 ms of warm-up
    for _ in range(2):
        assert floor() > 0
        counts.append(len(floor._times))
    assert len(floor.step_medians_us) == 2 and min(floor.step_medians_us) > 0
    # One update a period (a turn's first may fall at the end of the one before).
    assert counts[0] == 50 and counts[1] + counts[2] == 20


def test_python_systems_lists_ours_not_drakes():
    names = python_systems("adaptive")
    assert {"controller", "obstacle_constraints"} <= set(names)
    assert "plant" not in names and "scene_graph" not in names


def test_the_reference_is_a_drake_system():
    # elbow_sphere's reference is a polynomial in time: Drake's TrajectorySource.
    assert "ee_trajectory" not in python_systems("adaptive")


def test_perception_stages_are_parts_of_a_frame():
    from oac_drake.bench.perception import perception_stages

    stages = perception_stages(10)
    assert set(stages) == {
        "frame_us",
        "thinning_us",
        "arm_filter_and_cap_us",
        "clusters_and_plumbing_us",
    }
    # The thinning is one part of the frame: far from all of it, on any machine.
    assert 0 < stages["thinning_us"] < stages["frame_us"]


def test_the_baselines_take_their_turns_with_the_loops(monkeypatch):
    """Each repeat runs every baseline, then every controller: ratios of one spell's runs."""
    from types import SimpleNamespace

    import oac_drake.simulation
    from oac_drake.bench import measure

    order = []
    metrics = {"controller_step_us_median": 1.0, "controller_step_us_p99": 2.0}

    def run(scenario, name, duration):
        if duration != 0.05:  # not the warm-up
            order.append(name)
        return SimpleNamespace(metrics=metrics)

    monkeypatch.setattr(oac_drake.simulation, "run_scenario", run)
    monkeypatch.setattr(measure, "lean_loop_rtf", lambda scenario, name, duration: 1.0)
    factors = {"plant": iter([3.0, 5.0, 4.0]), "floor": iter([2.0, 1.0, 2.5])}

    def turn(name):
        order.append(name)
        return next(factors[name])

    others = {name: (lambda name=name: turn(name)) for name in factors}
    _, best = measure.controller_runs(["adaptive", "qp"], 0.1, repeats=3, others=others)
    assert order == ["plant", "floor", "adaptive", "qp"] * 3
    assert best == {"plant": 5.0, "floor": 2.5}
