"""A controller's period against its plant's time step."""

from __future__ import annotations

import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.errors import InvalidInputError
from oac_drake.model import add_arm
from oac_drake.systems import (
    AdaptiveController,
    AdaptiveControllerConfig,
    KhatibController,
    KhatibControllerConfig,
    PotentialController,
    PotentialControllerConfig,
    QpController,
    QpControllerConfig,
)

CONTROLLERS = [
    (AdaptiveController, AdaptiveControllerConfig),
    (QpController, QpControllerConfig),
    (KhatibController, KhatibControllerConfig),
    (PotentialController, PotentialControllerConfig),
]


@pytest.mark.parametrize(("system", "config"), CONTROLLERS)
def test_a_period_under_the_plants_time_step_is_refused(system, config):
    """With a 4 ms plant a 1 ms adaptive controller drove the arm at 57 rad/s, status OVERSPEED."""
    _, arm = add_arm(MultibodyPlant(0.004))
    with pytest.raises(InvalidInputError, match="control period 0.001 s is under the plant's"):
        system(arm, config(period=0.001))


@pytest.mark.parametrize(("system", "config"), CONTROLLERS)
def test_a_period_of_the_time_step_or_longer_or_a_continuous_plant_is_taken(system, config):
    for time_step, period in [(0.004, 0.004), (0.001, 0.002), (0.0, 0.001)]:
        _, arm = add_arm(MultibodyPlant(time_step))
        system(arm, config(period=period))
