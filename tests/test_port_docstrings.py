"""Each system's ``.. pydrake_system::`` block lists its declared ports, in order."""

from __future__ import annotations

import re

import pytest

from oac_drake.core.obstacle_description import ObstacleConfig
from oac_drake.systems.adaptive_controller import AdaptiveConfigurationController
from oac_drake.systems.joint_command import FiniteStateFilter, VelocityCommandIntegrator
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.potential_controller import PotentialFieldController
from oac_drake.systems.qp_controller import QpObstacleController


def _documented(cls, kind: str) -> list[str]:
    block = cls.__doc__.split(".. pydrake_system::", 1)[1]
    match = re.search(rf"{kind}:\n((?:\s+- .*\n?)+)", block)
    if match is None:
        return []
    return [line.split("- ", 1)[1].split(" (")[0].strip() for line in match[1].splitlines()]


SYSTEMS = {
    "adaptive": lambda arm: AdaptiveConfigurationController(arm),
    "potential": lambda arm: PotentialFieldController(arm),
    "qp": lambda arm: QpObstacleController(arm),
    "constraints": lambda arm: ObstacleConstraintSystem(arm),
    "integrator": lambda arm: VelocityCommandIntegrator(arm.num_joints, 0.001),
    "finite_state": lambda arm: FiniteStateFilter(arm.num_joints),
    "obstacles": lambda arm: ObstacleSource([ObstacleConfig([0, 0, 1], 0.1, 0.2)]),
}


@pytest.mark.parametrize("name", SYSTEMS)
def test_the_port_block_matches_the_declared_ports(arm, name):
    system = SYSTEMS[name](arm)
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert _documented(type(system), "input_ports") == inputs
    assert _documented(type(system), "output_ports") == outputs
