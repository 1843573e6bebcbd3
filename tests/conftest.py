"""Shared fixtures: the shipped 7-DOF arm in a plain MultibodyPlant; seeded property tests."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.model.arm import add_arm

# Every run draws the same examples (a seed per test, no example database):
# a property test that passes in one run passes in CI.
settings.register_profile("seeded", derandomize=True, database=None)
settings.load_profile("seeded")


@pytest.fixture(scope="session")
def shipped_arm():
    """(plant, instance, ArmKinematics) of the shipped arm, plant finalized."""
    plant = MultibodyPlant(0.001)
    instance, arm = add_arm(plant)
    return plant, instance, arm


@pytest.fixture(scope="session")
def arm(shipped_arm):
    """The shipped arm's ArmKinematics; its state order is the chain order."""
    kinematics = shipped_arm[2]
    assert np.array_equal(kinematics.position_indices, np.arange(7))
    assert np.array_equal(kinematics.velocity_indices, np.arange(7))
    return kinematics


@pytest.fixture()
def arm_context(shipped_arm):
    """A fresh context of the shipped arm's plant."""
    plant, _, _ = shipped_arm
    return plant.CreateDefaultContext()
