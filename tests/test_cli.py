"""The command line: simulate writes the metrics, bad input exits cleanly."""

import json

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
