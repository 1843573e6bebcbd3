"""The command line: simulate writes the metrics, bad input exits cleanly."""

import json

import pytest

from oac_drake.cli import main
from oac_drake.metrics import METRIC_KEYS


def test_simulate_json(tmp_path, capsys):
    out = tmp_path / "m.json"
    code = main(
        [
            "simulate",
            "--scenario",
            "elbow_sphere",
            "--controller",
            "none",
            "--duration",
            "0.3",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    metrics = json.loads(out.read_text())
    assert set(METRIC_KEYS) <= set(metrics)
    assert "elbow_sphere" in capsys.readouterr().out


def test_unknown_scenario_is_a_clear_error(capsys):
    assert main(["simulate", "--scenario", "nowhere.yaml"]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err


def test_compare_exits_non_zero_when_a_run_failed(tmp_path, capsys):
    import yaml

    from oac_drake.scenarios.scenario import load_scenario

    broken = load_scenario("elbow_sphere").to_dict()
    broken.update(name="broken", arm_model=str(tmp_path / "missing.urdf"))
    (tmp_path / "broken.yaml").write_text(yaml.safe_dump(broken))
    argv = ["compare", "--scenarios", str(tmp_path / "broken.yaml"), "--controllers", "none"]
    code = main([*argv, "--out", str(tmp_path / "out"), "--workers", "1", "--duration", "0.1"])
    assert code == 1
    assert "run failed: broken / none" in capsys.readouterr().out


def test_a_negative_duration_is_a_clear_error(capsys):
    assert main(["simulate", "--scenario", "elbow_sphere", "--duration", "-1"]) == 2
    assert "duration must be a finite number" in capsys.readouterr().err


def test_sweep_refuses_unknown_arm_limit_rows(tmp_path, capsys):
    argv = ["sweep", "--trials", "1", "--controllers", "adaptive", "--faults", "none"]
    code = main([*argv, "--arm-limit-rows", "joint_limits", "wrist_pads", "--out", str(tmp_path)])
    assert code == 2
    assert "wrist_pads" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_an_empty_output_folder_is_refused(command, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [command, "--controllers", "none", "--duration", "0.05", "--out", ""]
    assert main(argv) == 2
    assert "--out must be a folder name" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written where it was run


def test_bench_refuses_one_file_for_the_markdown_and_the_json(tmp_path, capsys):
    path = str(tmp_path / "bench.out")
    assert main(["bench", "--quick", "--out", path, "--json", path]) == 2  # before measuring
    assert "same file" in capsys.readouterr().err
    assert not (tmp_path / "bench.out").exists()


def test_compare_refuses_arms_with_scenarios(capsys):
    argv = ["compare", "--arms", "panda", "--scenarios", "elbow_sphere", "--duration", "0.05"]
    assert main(argv) == 2
    assert "--arms or --scenarios, not both" in capsys.readouterr().err


def test_simulate_refuses_one_file_for_the_metrics_and_the_replay(tmp_path, capsys):
    path = str(tmp_path / "run.out")
    argv = ["simulate", "--scenario", "elbow_sphere", "--json", path, "--html", path]
    assert main(argv) == 2
    assert "same file" in capsys.readouterr().err
    assert not (tmp_path / "run.out").exists()


def test_an_output_file_under_a_file_names_the_file_in_the_way(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    path = str(tmp_path / "afile" / "x.json")
    assert main(["simulate", "--scenario", "elbow_sphere", "--json", path]) == 2
    assert "afile' is a file" in capsys.readouterr().err


def test_a_refused_sweep_leaves_no_output_folder(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["sweep", "--trials", "1001", "--out", str(out)]) == 2
    assert not out.exists()


def test_a_bad_scenario_makes_no_folder_for_the_metrics(tmp_path, capsys):
    path = tmp_path / "new" / "dir" / "x.json"
    assert main(["simulate", "--scenario", "nowhere", "--json", str(path)]) == 2
    assert not (tmp_path / "new").exists()


def test_output_piped_into_a_reader_that_stops_ends_without_a_traceback():
    """oac-drake scenarios | head -1."""
    import subprocess
    import sys

    command = [sys.executable, "-m", "oac_drake.cli", "scenarios"]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as process:
        assert process.stdout is not None and process.stderr is not None
        process.stdout.readline()
        process.stdout.close()  # the reader goes away after one line
        errors = process.stderr.read().decode()
        process.wait(timeout=120)
    assert "Traceback" not in errors


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--controller", "qp", "--policy", "abort"], "qp has no such cap"),
        (["--controller", "khatib", "--policy", "closest"], "khatib has no such cap"),
        (["--wait"], "give --meshcat too"),
    ],
)
def test_simulate_refuses_options_its_run_would_ignore(argv, said, capsys):
    assert main(["simulate", "--scenario", "elbow_sphere", "--duration", "0.05", *argv]) == 2
    assert said in capsys.readouterr().err


def test_a_scenario_file_with_a_comma_in_its_path_is_one_scenario(tmp_path, capsys):
    import yaml

    from oac_drake.scenarios.scenario import load_scenario

    folder = tmp_path / "runs, old"
    folder.mkdir()
    path = folder / "mine.yaml"
    path.write_text(yaml.safe_dump(load_scenario("elbow_sphere").replace(name="mine").to_dict()))
    argv = ["compare", "--scenarios", str(path), "--controllers", "none", "--duration", "0.05"]
    assert main([*argv, "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    assert "| mine | none |" in capsys.readouterr().out


def test_a_pipe_in_a_scenario_name_is_escaped_in_the_tables():
    from oac_drake.analysis.markdown import table_row
    from oac_drake.cli import summary_table

    assert table_row(["a|b", "c"]) == "| a\\|b | c |"
    line = summary_table([{"scenario": "left|right", "controller": "qp"}]).splitlines()[2]
    assert line.startswith("| left\\|right | qp |")
