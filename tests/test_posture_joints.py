"""Posture joints from the arm: the default unless it leaves the task a singular chain."""

from __future__ import annotations

import importlib.metadata
import itertools

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.model import add_arm
from oac_drake.simulation import run_scenario
from oac_drake.systems.adaptive_config import AdaptiveControllerConfig
from oac_drake.systems.arm_gains import sample_arm
from oac_drake.systems.posture_joints import (
    KEEP_DEFAULT_SHARE,
    arm_posture_joints,
    default_posture_joints,
)
from tests.serial_arm import side_move_scenario, write_serial_arm


def _serial(tmp_path, n):
    return add_arm(MultibodyPlant(0.001), write_serial_arm(tmp_path, n))[1]


def _median_share(arm, task_joints):
    """The smallest singular value of the task columns over the whole J_e's, median over samples."""
    shares = []
    for sample in sample_arm(arm):
        J = sample.task_jacobian
        whole = np.linalg.svd(J, compute_uv=False)
        if whole[-1] > 1e-6 * whole[0]:
            shares.append(np.linalg.svd(J[:, list(task_joints)], compute_uv=False)[-1] / whole[-1])
    return float(np.median(shares))


@pytest.mark.parametrize("n", [4, 6, 9])
def test_a_spherical_shoulder_left_to_the_task_is_replaced(tmp_path, n):
    """The z-y-z-(-y) chain: the distal default leaves joints 0-2 (axes through one point)."""
    arm = _serial(tmp_path, n)
    default = default_posture_joints(n, 3)
    chosen = arm_posture_joints(arm, 3)
    left = lambda posture: [j for j in range(n) if j not in posture]  # noqa: E731
    assert _median_share(arm, left(default)) < 1e-6  # the default's task columns: rank 2
    best = max(_median_share(arm, c) for c in itertools.combinations(range(n), 3))
    assert _median_share(arm, left(chosen)) >= KEEP_DEFAULT_SHARE * best
    assert len(set(chosen)) == n - 3 and list(chosen) == sorted(chosen, reverse=True)


@pytest.mark.parametrize("name", [None, "panda", "xarm7", "ur5", "z1"])
def test_arms_whose_default_serves_keep_it(name):
    if name is not None:
        try:
            importlib.metadata.distribution("example-robot-data")
        except importlib.metadata.PackageNotFoundError:
            pytest.skip("example-robot-data is not installed")
    arm = add_arm(MultibodyPlant(0.001), name)[1]
    for m in (3, 6):
        if arm.num_joints > m:
            assert arm_posture_joints(arm, m) == default_posture_joints(arm.num_joints, m)


def test_a_six_joint_serial_arm_tracks_a_free_move_within_its_limits(tmp_path):
    """With the distal default its joints reached 1.5 times their velocity limits."""
    scenario = side_move_scenario(tmp_path, 6, 2.0)
    metrics = run_scenario(scenario, "adaptive").metrics
    assert metrics["status"] == "ok" and metrics["max_joint_speed_ratio"] < 1.0
    assert metrics["ee_rms_error_m"] < 1e-3
    distal = AdaptiveControllerConfig(posture_joints=default_posture_joints(6, 3))
    assert run_scenario(scenario, distal).metrics["max_joint_speed_ratio"] > 1.0
