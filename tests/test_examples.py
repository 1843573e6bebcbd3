"""The examples run in their short mode."""

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_elbow_avoidance_short():
    rows = _load("elbow_avoidance").main(["--short"])
    assert [r["controller"] for r in rows] == ["none", "adaptive"]
    assert rows[1]["collisions"] == 0
