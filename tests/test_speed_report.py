"""The OVERSPEED warning: what it says the controller does about joint speeds."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.speed_report import SpeedReport


@pytest.mark.parametrize(
    ("governed", "said"),
    [
        (True, "the speed governor did not hold it below the limit"),
        (False, "the controller does not bound joint speeds"),
    ],
)
def test_the_warning_says_whether_a_governor_was_there_to_hold_the_speed(
    arm, caplog, governed, said
):
    log = logging.getLogger("oac_drake.tests.speed_report")
    report = SpeedReport(arm, log, governed)
    n = arm.num_joints
    state = np.zeros(2 * n)
    state[n + 1] = 3.0 * report.limits[1]  # joint 2 at three times its limit
    x = np.zeros(2)
    with caplog.at_level("WARNING", logger=log.name):
        report.update(x, 0, 0.5, state, checked=False)
    assert x[0] == ControllerStatus.OVERSPEED
    (message,) = [r.getMessage() for r in caplog.records]
    assert said in message and "3.00 times its velocity limit" in message
