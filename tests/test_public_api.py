"""The packages export what the README's module table names.

Users compose our systems into their own diagrams, so every public
LeafSystem, config and wiring function must be importable from its package,
not only from the module that defines it.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest
from pydrake.systems.framework import LeafSystem

PACKAGES = ("oac_drake.core", "oac_drake.model", "oac_drake.systems", "oac_drake.diagrams")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_listed_name_exists(package):
    module = importlib.import_module(package)
    missing = [name for name in getattr(module, "__all__", ()) if not hasattr(module, name)]
    assert not missing, f"{package}.__all__ names what it does not define: {missing}"


def test_every_public_leaf_system_is_exported():
    import oac_drake.systems as systems

    # Pieces that their builders wire (fault injection, DiffIK's command
    # path, the camera's thinning, the monitors' pass-through), not systems a
    # user adds on their own.
    internal_modules = (
        "faults",
        "diffik_",
        "joint_command",
        "timed_pass_through",
        "voxel_thinning",
    )
    defined = set()
    for info in pkgutil.iter_modules(systems.__path__):
        if info.name.startswith(internal_modules):
            continue
        module = importlib.import_module(f"oac_drake.systems.{info.name}")
        for name, value in vars(module).items():
            if (
                inspect.isclass(value)
                and issubclass(value, LeafSystem)
                and value.__module__ == module.__name__
                and not name.startswith("_")
            ):
                defined.add(name)
    assert defined - set(systems.__all__) == set()


def test_every_controller_has_its_wiring_function_exported():
    import oac_drake.diagrams as diagrams

    for name in diagrams.controller_names():
        if name == "none":  # the adaptive controller, blind
            continue
        assert callable(getattr(diagrams, f"add_{name}_controller", None)), name
