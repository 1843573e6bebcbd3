"""The examples run in their short mode."""

import importlib.util
import re
from pathlib import Path

import pytest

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


def test_camera_avoidance_short():
    result = _load("camera_avoidance").main(["--short"])
    # The ball's path crosses the forearm (see camera_ball's "none" row);
    # seen through the camera, it is avoided.
    assert result["min_clearance_m"] > 0.01


def test_camera_avoidance_notebook_is_the_script():
    nbformat = pytest.importorskip("nbformat")
    notebook = nbformat.read(EXAMPLES / "camera_avoidance.ipynb", as_version=4)
    script = (EXAMPLES / "camera_avoidance.py").read_text()
    code = [cell.source for cell in notebook.cells if cell.cell_type == "code"]
    for source in code[:-1]:  # the last cell runs main()
        for block in source.split("\n\n"):
            assert block.replace("\n", "") in script.replace("\n", ""), block[:80]


def test_camera_avoidance_notebook_runs_headless():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    notebook = nbformat.read(EXAMPLES / "camera_avoidance.ipynb", as_version=4)
    client = nbclient.NotebookClient(
        notebook,
        timeout=120,
        kernel_name="python3",
        resources={"metadata": {"path": str(EXAMPLES)}},
    )
    client.execute()
    last = notebook.cells[-1]
    text = "".join(o.get("text", "") for o in last.outputs if o.output_type == "stream")
    match = re.search(
        r"Least clearance between the ball and the arm over 2.4 s: (-?\d+\.\d) mm", text
    )
    assert match, text
    assert float(match.group(1)) > 10.0
