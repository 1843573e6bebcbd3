"""`oac-drake bench --quick` runs and reports every row (structure, not figures)."""

import re

from oac_drake.bench import python_systems
from oac_drake.cli import main


def test_quick_bench_structure(tmp_path, capsys):
    out = tmp_path / "bench.md"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    report = out.read_text()
    assert report.startswith("# Benchmarks")
    assert "| plant alone, one 1 ms step |" in report
    assert "`adaptive` controller step" in report and "`qp` controller step" in report
    for k in ("1", "10", "100", "1,000", "10,000"):
        assert f"| constraint module, {k} static obstacles |" in report
        assert f"| constraint module, {k} moving obstacles |" in report
    costs, _, rest = report.partition("Speed targets")
    rows = [line for line in costs.splitlines() if line.startswith("| ") and "µs" not in line]
    floor = [row for row in rows if "idle Python LeafSystem" in row]
    assert len(floor) == 1 and re.search(r"\| \d+\.\d+ \(\d+\.\d+ × plant alone\) \|$", floor[0])
    for row in rows[1:]:
        if row in floor:  # an RTF only: it has no step of its own
            continue
        median = row.split("|")[2].strip()
        assert re.fullmatch(r"\d+(\.\d+)?", median), row
    assert "Peak memory" in report
    perception = [
        line for line in rows if line.startswith("| PointCloudObstacles, one camera frame")
    ]
    assert len(perception) == 1 and "76,800 points in" in perception[0]
    assert re.search(r"target ≤ 2 ms: (met|NOT met)\)", perception[0])
    # The loop target's budget is worked out from this run's plant RTF.
    budget = re.search(
        r"may take (\d+\.\d) µs of wall time, of which the plant takes (\d+\.\d) µs: "
        r"(-?\d+\.\d) µs are left",
        report,
    )
    assert budget, report
    total, plant, left = map(float, budget.groups())
    plant_rtf = float(report.split("| plant alone, one 1 ms step |")[1].split("|")[4])
    assert abs(plant - 1e3 / plant_rtf) < 0.1 + 0.01 * plant
    assert abs(total - plant / 0.7) < 0.1 + 0.01 * total and abs(total - plant - left) <= 0.15
    loop = re.search(
        r"The `adaptive` loop alone takes (\d+\.\d) µs per step: its controller step "
        r"(\d+\.\d) µs, the plant (\d+\.\d) µs, and (-?\d+\.\d) µs for the rest: the "
        r"loop's other systems and Drake's calls into its (\d+) Python LeafSystems \(([^)]*)\)",
        report,
    )
    assert loop, report
    whole, step, plant_part, others = map(float, loop.groups()[:4])
    assert abs(whole - step - plant_part - others) <= 0.15
    assert int(loop.group(5)) == len(loop.group(6).split(", "))
    assert "loop alone" in report and "measured run" in report
    targets = [line for line in rest.splitlines() if line.startswith("| ")][1:]
    assert len(targets) == 5  # the quick run has no diffik, so no ratio to it
    assert all(line.rstrip(" |").endswith(("| met", "NOT met")) for line in targets), targets


def test_python_systems_lists_ours_not_drakes():
    names = python_systems("adaptive")
    assert {"controller", "obstacle_constraints", "ee_trajectory"} <= set(names)
    assert "plant" not in names and "scene_graph" not in names
