"""Every LeafSystem of the package documents its ports in a ``.. pydrake_system::`` block.

The block lists the ports the system declares, in order.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import LeafSystem

import oac_drake
from oac_drake.scenarios.scenario import ObstacleConfig
from oac_drake.systems.adaptive_controller import AdaptiveController
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.diffik_inputs import DiffIkInputs
from oac_drake.systems.diffik_sampler import DiffIkSampler
from oac_drake.systems.faults import NoisyMeasurement
from oac_drake.systems.joint_command import FiniteStateFilter, VelocityCommandIntegrator
from oac_drake.systems.khatib_controller import KhatibController
from oac_drake.systems.meshcat_overlay import ConstraintOverlay
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles
from oac_drake.systems.potential_controller import PotentialController
from oac_drake.systems.qp_controller import QpController
from oac_drake.systems.scene_graph_obstacles import SceneGraphObstacles
from oac_drake.systems.self_clearance_monitor import SelfClearanceMonitor
from oac_drake.systems.timed_pass_through import TimedPassThrough
from oac_drake.systems.trajectory_source import MinimumJerkTrajectorySource

DIRECTIVE = ".. pydrake_system::"


def _leaf_systems() -> list[type]:
    """Every LeafSystem subclass defined in a module of oac_drake, by module and name."""
    found = {}
    for info in pkgutil.walk_packages(oac_drake.__path__, "oac_drake."):
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if (
                inspect.isclass(obj)
                and issubclass(obj, LeafSystem)
                and obj.__module__ == module.__name__
            ):
                found[_key(obj)] = obj
    return [found[key] for key in sorted(found)]


def _key(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def parse_port_block(doc: str | None) -> dict | None:
    """name, input_ports and output_ports of the docstring's port block, or None.

    Entries lose their annotations: "chain_kinematics (optional)" is
    "chain_kinematics". A missing port list is an empty one.
    """
    lines = inspect.cleandoc(doc or "").splitlines()
    start = next((i for i, line in enumerate(lines) if line.strip() == DIRECTIVE), None)
    if start is None:
        return None
    directive_indent = len(lines[start]) - len(lines[start].lstrip())
    block = {"name": None, "input_ports": [], "output_ports": []}
    current = None
    for line in lines[start + 1 :]:
        if not line.strip():
            continue
        if len(line) - len(line.lstrip()) <= directive_indent:
            break  # the block ends where the text returns to the directive's indent
        text = line.strip()
        if text.startswith("- "):
            if current is None:
                raise ValueError(f"port entry outside a port list: {text!r}")
            block[current].append(re.sub(r"\s*\(.*\)\s*$", "", text[2:]).strip())
            continue
        key, _, value = text.partition(":")
        if key == "name":
            block["name"], current = value.strip(), None
        elif key in ("input_ports", "output_ports"):
            current = key
        else:
            raise ValueError(f"unknown key in the port block: {text!r}")
    return block


def _declared_ports(system) -> tuple[list[str], list[str]]:
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    return inputs, outputs


class _FakeMeshcat:
    """Accepts every Meshcat call and does nothing (no server in the tests)."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def _arm_controller(arm):
    # The base declares its ports when a subclass calls _declare_inputs and
    # _declare_status_output; a subclass's own outputs come between.
    system = ArmController()
    system._arm = arm  # as a subclass sets it
    system._declare_inputs(arm.num_joints, 3)
    system._declare_packed_state({})
    system._declare_status_output()
    return system


def _diffik_inputs(plant, arm):
    n, none = arm.num_joints, np.zeros((0, 3))
    return DiffIkInputs(plant, arm.tip_frame, "ee", np.arange(n), none, none, np.zeros(n), 1, 1)


#: How to build each LeafSystem of the package from the shipped arm's plant
#: and ArmKinematics.
CONSTRUCTORS = {
    AdaptiveController: lambda plant, arm: AdaptiveController(arm),
    ArmController: lambda plant, arm: _arm_controller(arm),
    ClearanceMonitor: lambda plant, arm: ClearanceMonitor([], 2),
    ConstraintOverlay: lambda plant, arm: ConstraintOverlay(_FakeMeshcat()),
    DiffIkInputs: _diffik_inputs,
    DiffIkSampler: lambda plant, arm: DiffIkSampler(arm.num_joints, 0.001),
    FiniteStateFilter: lambda plant, arm: FiniteStateFilter(arm.num_joints),
    KhatibController: lambda plant, arm: KhatibController(arm),
    MinimumJerkTrajectorySource: lambda plant, arm: MinimumJerkTrajectorySource(
        [[0.5, 0.0, 0.5], [0.5, 0.1, 0.5]], [1.0]
    ),
    NoisyMeasurement: lambda plant, arm: NoisyMeasurement(arm.num_joints, 0.002, 0.02, 0.001),
    ObstacleConstraintSystem: lambda plant, arm: ObstacleConstraintSystem(arm),
    ObstacleGeometry: lambda plant, arm: ObstacleGeometry(SceneGraph(), [0.05], [0.15]),
    ObstacleSource: lambda plant, arm: ObstacleSource([ObstacleConfig([0.5, 0.0, 0.5], 0.1, 0.1)]),
    PointCloudObstacles: lambda plant, arm: PointCloudObstacles(arm, []),
    PotentialController: lambda plant, arm: PotentialController(arm),
    QpController: lambda plant, arm: QpController(arm),
    SceneGraphObstacles: lambda plant, arm: SceneGraphObstacles(SceneGraph(), [], 0.001),
    SelfClearanceMonitor: lambda plant, arm: SelfClearanceMonitor([]),
    TimedPassThrough: lambda plant, arm: TimedPassThrough(arm.num_joints),
    VelocityCommandIntegrator: lambda plant, arm: VelocityCommandIntegrator(arm.num_joints, 0.001),
}

LEAF_SYSTEMS = [pytest.param(cls, id=_key(cls)) for cls in _leaf_systems()]


@pytest.mark.parametrize("cls", LEAF_SYSTEMS)
def test_leaf_system_has_port_block(cls):
    block = parse_port_block(cls.__doc__)
    assert block is not None, f"{_key(cls)}: its docstring has no '{DIRECTIVE}' block"
    assert block["name"] == cls.__name__, f"{_key(cls)}: the block is named {block['name']!r}"


@pytest.mark.parametrize("cls", LEAF_SYSTEMS)
def test_port_block_matches_declared_ports(cls, shipped_arm):
    key = _key(cls)
    make = CONSTRUCTORS.get(cls)
    if make is None:
        pytest.fail(f"{key}: the test cannot build it; add it to CONSTRUCTORS in {__file__}")
    plant, _, arm = shipped_arm
    system = make(plant, arm)
    assert type(system) is cls
    block = parse_port_block(cls.__doc__)
    assert block is not None, f"{key}: its docstring has no '{DIRECTIVE}' block"
    inputs, outputs = _declared_ports(system)
    assert block["input_ports"] == inputs, f"{key}: input ports"
    assert block["output_ports"] == outputs, f"{key}: output ports"


def test_parse_port_block():
    doc = """Summary.

    .. pydrake_system::

        name: Thing
        input_ports:
        - state
        - chain_kinematics (optional)
        output_ports:
        - actuation

    More text: - not a port.
    """
    assert parse_port_block(doc) == {
        "name": "Thing",
        "input_ports": ["state", "chain_kinematics"],
        "output_ports": ["actuation"],
    }
    assert parse_port_block("No block.") is None
    only_outputs = "S.\n\n.. pydrake_system::\n\n    name: S\n    output_ports:\n    - y"
    assert parse_port_block(only_outputs) == {"name": "S", "input_ports": [], "output_ports": ["y"]}
