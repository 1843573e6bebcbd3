"""Shared fixtures: the shipped 7-DOF arm in a plain MultibodyPlant."""

from __future__ import annotations

import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.diagrams.arm import add_arm


@pytest.fixture(scope="session")
def shipped_arm():
    """(plant, instance, ArmKinematics) of the shipped arm, plant finalized."""
    plant = MultibodyPlant(0.001)
    instance, arm = add_arm(plant)
    return plant, instance, arm


@pytest.fixture()
def arm_context(shipped_arm):
    """A fresh context of the shipped arm's plant."""
    plant, _, _ = shipped_arm
    return plant.CreateDefaultContext()
