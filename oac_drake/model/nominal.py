"""The arm alone, in a plant of its own: what a controller's defaults are derived from."""

from __future__ import annotations

from pathlib import Path

from pydrake.multibody.plant import MultibodyPlant

from oac_drake.model.arm import ArmKinematics, add_arm


def nominal_arm(model: str | Path | None, tip_frame: str, time_step: float) -> ArmKinematics:
    """The arm alone, in a plant of its own: a controller's nominal model.

    A scenario's payload, or anything else added to the simulated plant, is
    unknown to it.
    """
    plant = MultibodyPlant(time_step)
    _, arm = add_arm(plant, model, tip_frame=tip_frame)
    assert arm is not None
    return arm
