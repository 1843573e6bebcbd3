"""What a scenario asks that its build can do but not deliver: said in the log, not refused."""

from __future__ import annotations

import logging

import numpy as np

from oac_drake.model.arm import ArmKinematics
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.adaptive_start import gravity_holding_torque

_log = logging.getLogger(__name__)


def warn_if_position_only(scenario: Scenario, controller_name: str, config: object) -> None:
    """Logs a full-pose scenario given to a controller that tracks the position only.

    The controllers with a ``task_dimension`` (adaptive, qp) track the full
    pose; the others are fed the position part of the reference.
    """
    if scenario.task_dimension == 6 and not hasattr(config, "task_dimension"):
        _log.warning(
            "scenario %r asks for the tip's full pose; %s tracks its position only and "
            "leaves the orientation free (ee_rot_* metrics report it)",
            scenario.name,
            controller_name,
        )


def warn_if_gravity_exceeds_effort(scenario: Scenario, arm: ArmKinematics, q0: np.ndarray) -> None:
    """Logs the joint whose effort limit falls farthest below what gravity asks at ``q0``."""
    holding = np.abs(gravity_holding_torque(arm, q0))
    effort = arm.effort_limits()
    short = np.flatnonzero(holding > effort)
    if short.size:
        i = int(short[np.argmax(holding[short] / effort[short])])
        unit = "N" if arm.prismatic[i] else "N m"
        _log.warning(
            "scenario %r: joint %s needs %.3g %s to hold the start pose against gravity; its "
            "effort limit is %.3g %s: no controller can hold the arm there",
            scenario.name, arm.joints[i].name(), holding[i], unit, effort[i], unit,
        )  # fmt: skip
