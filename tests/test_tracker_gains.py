"""Task and posture gains of the qp, khatib, potential and diffik trackers, from the arm."""

from __future__ import annotations

import dataclasses
import importlib.metadata

import numpy as np
import pytest

from oac_drake.model import nominal_arm
from oac_drake.systems.arm_gains import (
    POSTURE_ERROR_AT_LIMIT,
    TASK_ERROR_AT_LIMIT,
    derived_tracker_gains,
    sample_arm,
)
from oac_drake.systems.default_gains import tracker_gains, tracking_kp, with_arm_gains
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.khatib_config import KhatibControllerConfig
from oac_drake.systems.potential_controller import PotentialControllerConfig
from oac_drake.systems.qp_config import QpControllerConfig

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOT_DATA = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOT_DATA = False

needs_robot_data = pytest.mark.skipif(
    not HAVE_ROBOT_DATA,
    reason="example-robot-data is not installed (pip install 'oac-drake[robots]')",
)


@pytest.fixture(scope="module")
def shipped():
    return nominal_arm(None, "ee", 0.001)


def test_the_shipped_arm_keeps_its_tuned_values(shipped):
    qp = with_arm_gains(QpControllerConfig(), shipped)
    assert (qp.task_kp, qp.task_kd) == (900.0, 60.0)
    assert qp.posture_kp == (25.0,) * 7 and qp.posture_kd == (10.0,) * 7
    khatib = with_arm_gains(KhatibControllerConfig(), shipped)
    assert (khatib.task_kp, khatib.task_kd) == (900.0, 60.0)
    potential = with_arm_gains(PotentialControllerConfig(), shipped)
    assert (potential.task_gain, potential.centering_gain) == (20.0, 1.0)
    diffik = with_arm_gains(DiffIkConfig(), shipped)
    assert (diffik.position_gain, diffik.posture_gain, diffik.kp) == (20.0, 1.0, 900.0)


def test_given_gains_are_kept(shipped):
    config = with_arm_gains(QpControllerConfig(task_kp=100.0, posture_kd=3.0), shipped)
    assert config.task_kp == 100.0 and config.posture_kd == 3.0
    assert config.task_kd == 60.0
    diffik = with_arm_gains(DiffIkConfig(kp=50.0), shipped)
    assert diffik.kp == 50.0


def test_an_unresolved_diffik_kp_is_refused():
    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="with_arm_gains"):
        DiffIkConfig().tracking_gains(7)


class _WeakArm:
    """An arm whose actuators are ``factor`` times as strong as ``arm``'s."""

    def __init__(self, arm, factor):
        self._arm, self._factor = arm, factor

    def effort_limits(self):
        return self._arm.effort_limits() * self._factor


@needs_robot_data
@pytest.mark.parametrize("name", ["panda", "ur5"])
@pytest.mark.parametrize("factor", [1.0, 0.1])
def test_derived_gains_stay_within_the_effort_gravity_leaves(name, factor):
    arm = nominal_arm(name, "ee", 0.001)
    samples = sample_arm(arm)
    aimed = tracker_gains(nominal_arm(None, "ee", 0.001))._replace(
        posture_kp=(25.0,) * arm.num_joints, posture_kd=(10.0,) * arm.num_joints
    )
    weak = _WeakArm(arm, factor)
    gains = derived_tracker_gains(weak, aimed, samples)  # type: ignore[arg-type]
    effort = weak.effort_limits()
    spare = effort - np.max([np.abs(s.gravity) for s in samples], axis=0)
    lever = np.max([np.linalg.norm(s.task_jacobian, axis=0) for s in samples], axis=0)
    task_mass = max(
        1.0 / np.linalg.eigvalsh(s.task_jacobian @ np.linalg.solve(s.mass, s.task_jacobian.T)).min()
        for s in samples
    )
    task_torque = lever * task_mass * gains.task_kp * TASK_ERROR_AT_LIMIT
    assert np.all(task_torque <= np.maximum(spare, 0.0) * (1 + 1e-9))
    inertia = np.max([np.diag(s.mass) for s in samples], axis=0)
    posture_torque = 2.0 * inertia * np.array(gains.posture_kp) * POSTURE_ERROR_AT_LIMIT
    assert np.all(posture_torque <= np.maximum(spare, 0.0) * (1 + 1e-9))
    assert gains.task_kd == pytest.approx(2.0 * np.sqrt(gains.task_kp))
    np.testing.assert_allclose(gains.posture_kd, 2.0 * np.sqrt(gains.posture_kp))
    assert gains.task_kp <= 900.0 and max(gains.posture_kp) <= 25.0
    assert gains.task_velocity_gain == pytest.approx(min(20.0, 2.0 / 3.0 * np.sqrt(gains.task_kp)))
    if factor == 1.0:  # these arms' actuators deliver the shipped bandwidths
        assert gains.task_kp == 900.0
    else:  # at 10 % of their effort they do not: a joint's bound binds
        assert gains.task_kp < 900.0
        assert np.isclose(task_torque, np.maximum(spare, 0.0), rtol=1e-9).any()


@needs_robot_data
def test_a_registry_arm_gets_derived_diffik_tracking():
    arm = nominal_arm("panda", "ee", 0.001)
    config = with_arm_gains(DiffIkConfig(), arm)
    np.testing.assert_array_equal(config.kp, tracking_kp(arm))
    replaced = dataclasses.replace(config, kd=None)
    kp, kd = replaced.tracking_gains(arm.num_joints)
    np.testing.assert_allclose(kd, 2.0 * np.sqrt(kp))
