"""The OVERSPEED warning: what it says the controller does about joint speeds."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from oac_drake.systems.controller_status import ControllerStatus
from oac_drake.systems.speed_report import SpeedReport


@pytest.mark.parametrize(
    ("bound", "said"),
    [
        ("the speed governor", "the speed governor did not hold it below the limit"),
        (None, "the controller does not bound joint speeds"),
    ],
)
def test_the_warning_says_whether_a_bound_was_there_to_hold_the_speed(arm, caplog, bound, said):
    log = logging.getLogger("oac_drake.tests.speed_report")
    report = SpeedReport(arm, log, bound)
    n = arm.num_joints
    state = np.zeros(2 * n)
    state[n + 1] = 3.0 * report.limits[1]  # joint 2 at three times its limit
    x = np.zeros(2)
    with caplog.at_level("WARNING", logger=log.name):
        report.update(x, 0, 0.5, state, checked=False)
    assert x[0] == ControllerStatus.OVERSPEED
    (message,) = [r.getMessage() for r in caplog.records]
    assert said in message and "3.00 times its velocity limit" in message


@pytest.mark.parametrize(
    ("controller", "said"),
    [
        ("adaptive", "the speed governor did not hold it"),
        ("qp", "its joint velocity bounds (velocity_scale) did not hold it"),
        ("potential", "its joint velocity bounds (velocity_scale) did not hold it"),
        ("khatib", "the controller does not bound joint speeds"),
    ],
)
def test_each_controller_names_what_bounds_its_joint_speeds(arm, controller, said):
    """The QP and the potential field bound joint speeds too: their warning must not deny it."""
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import load_scenario

    built = build_scenario_diagram(load_scenario("elbow_sphere"), controller, monitors=False)
    system = built.diagram.GetSubsystemByName("controller")
    assert said in system._speed_report._why
