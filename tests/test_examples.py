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
    # The short run already compares something: the unguarded elbow is deep
    # in the SOI, the guarded one at its edge.
    assert rows[0]["max_soi_penetration_m"] >= 0.02
    assert rows[1]["max_soi_penetration_m"] <= 0.002 and rows[1]["collisions"] == 0
