"""The package's layers import only downward.

core < model < systems < diagrams < simulation/metrics < analysis < cli, with
``errors`` below everything. Every import counts: at module level, inside a
function, or under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "oac_drake"

#: Layer of each top-level module or subpackage of oac_drake (0 is lowest).
LAYERS = {
    "errors": 0,
    "core": 1,
    "model": 2,
    "scenarios": 2,
    "systems": 3,
    "diagrams": 4,
    "simulation": 5,
    "metrics": 5,
    "measured_clearance": 5,
    "torque_oscillation": 5,
    "analysis": 6,
    "replay": 6,
    "bench": 6,
    "cli": 7,
}


def _unit(module: str) -> str | None:
    """The layer unit of a dotted module name inside oac_drake (None outside)."""
    parts = module.split(".")
    if parts[0] != "oac_drake":
        return None
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every oac_drake import in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            if node.module == "oac_drake":
                found += [(node.lineno, f"oac_drake.{alias.name}") for alias in node.names]
    return found


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_module_has_a_layer():
    units = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in _modules()}
    assert units - {"__init__"} <= set(LAYERS), sorted(units - set(LAYERS))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_only_downward(path):
    own = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    if own == "__init__":  # the package root re-exports from any layer
        return
    level = LAYERS[own]
    upward = []
    for line, module in _imports(path):
        unit = _unit(module)
        if unit is None or unit == "":
            continue
        if LAYERS[unit] > level:
            upward.append(f"line {line}: {module} (layer {LAYERS[unit]} > {level})")
    assert not upward, f"{path.relative_to(PACKAGE)} imports a higher layer: {upward}"


def test_the_check_sees_an_upward_import(tmp_path):
    # A module of the systems layer that reaches up into diagrams must be found.
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from oac_drake.diagrams.scenario_diagram import ScenarioDiagram\n"
    )
    (module,) = [m for _, m in _imports(probe) if _unit(m)]
    assert LAYERS[_unit(module)] > LAYERS["systems"]


#: One concept per file: a module past this many lines holds more than one.
MAX_MODULE_LINES = 450


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_is_too_long(path):
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_MODULE_LINES, f"{path.relative_to(PACKAGE)} has {lines} lines"
