"""Posture-row gains derived over the arm's working region, not only about its home."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.model import add_arm
from oac_drake.simulation import run_scenario
from oac_drake.systems.arm_gains import sample_arm
from oac_drake.systems.default_gains import POSTURE_K_BIAS, POSTURE_WV, posture_gains
from oac_drake.systems.posture_derivation import (
    MAX_CONDITION,
    derived_posture_gains,
    working_samples,
)
from oac_drake.systems.posture_joints import arm_posture_joints
from tests.serial_arm import side_move_scenario, write_serial_arm


def _serial(tmp_path, n):
    path = write_serial_arm(tmp_path, n)
    return path, add_arm(MultibodyPlant(0.001), path)[1]


def _row_motion(arm, joints, sample):
    """(I, G) of each posture row's self-motion at ``sample``, None where J_y is near singular."""
    n, m = arm.num_joints, 3
    jacobian = np.zeros((n, n))
    jacobian[:3] = sample.task_jacobian
    jacobian[m + np.arange(len(joints)), joints] = 1.0
    if np.linalg.cond(jacobian) > MAX_CONDITION:
        return None
    motions = np.linalg.inv(jacobian)[:, m:]
    inertia = np.einsum("ir,ij,jr->r", motions, sample.mass, motions)
    return inertia, np.einsum("ir,ij,jr->r", motions, sample.gravity_stiffness, motions)


@pytest.mark.parametrize("n", [6, 7])
def test_every_posture_row_is_stable_wherever_the_arm_works(tmp_path, n):
    """Routh-Hurwitz at each regular home and working sample, and the discrete bounds."""
    _, arm = _serial(tmp_path, n)
    samples = sample_arm(arm)
    joints = np.array(arm_posture_joints(arm, 3, samples))
    gains = posture_gains(arm, tuple(joints), 3, 0.001, samples)
    kp0, kv0, k = np.array(gains.kp0), np.array(gains.kv0), np.array(gains.k[0])
    assert np.all(k >= 0.0) and np.all(kv0 > 0.0)
    assert np.all(kp0 <= kv0 / 0.001 + 1e-9)
    regular = 0
    for sample in [*samples, *working_samples(arm)]:
        assert np.all(kv0 * 0.001 <= np.diag(sample.mass)[joints] + 1e-12)
        motion = _row_motion(arm, joints, sample)
        if motion is None:
            continue
        regular += 1
        inertia, stiffness = motion
        # kv0 (P - G) > k I, P = kp0 + k wv
        assert np.all(kv0 * (kp0 + k * POSTURE_WV - stiffness) > k * inertia)
    assert regular >= 10


def test_the_working_samples_raise_the_rows_where_home_is_near_singular(tmp_path):
    """A straight-up home makes the self-motions light; the working region's are heavier."""
    _, arm = _serial(tmp_path, 6)
    samples = sample_arm(arm)
    joints = arm_posture_joints(arm, 3, samples)
    about_home = derived_posture_gains(
        arm, joints, 3, 0.001, POSTURE_K_BIAS, POSTURE_WV, samples, []
    )
    working = derived_posture_gains(arm, joints, 3, 0.001, POSTURE_K_BIAS, POSTURE_WV, samples)
    assert np.all(np.array(working.kp0) >= np.array(about_home.kp0))
    assert max(np.array(working.kp0) / np.array(about_home.kp0)) > 5.0


@pytest.mark.parametrize("n", [6, 7])
def test_a_serial_arm_stays_still_after_its_move(tmp_path, n):
    """The self-motion of these arms grew after the move: up to 4.96 times the velocity limits.

    Their posture rows were derived about home only, straight up, where the
    rows' self-motion inertia is a fifth of what it is at the end of the move.
    """
    scenario = side_move_scenario(tmp_path, n, 6.0)
    metrics = run_scenario(scenario, "adaptive").metrics
    assert metrics["status"] == "ok", metrics["status"]
    assert metrics["max_joint_speed_ratio"] < 0.5
    assert metrics["ee_rms_error_m"] < 5e-4 and metrics["ee_final_error_m"] < 5e-4


def test_at_a_long_period_the_rows_stay_within_what_their_damping_reaches():
    """The shipped arm takes derived gains at 5 ms, and two_spheres stays quiet.

    Designed on the heaviest self-motion instead, its torque rang for 0.48 s
    at 2.95 times the velocity limits.
    """
    import dataclasses

    from oac_drake.scenarios.scenario import load_scenario

    scenario = dataclasses.replace(load_scenario("two_spheres"), control_period=0.005)
    metrics = run_scenario(scenario, "adaptive").metrics
    assert metrics["torque_oscillation_s"] == 0.0
    assert metrics["max_joint_speed_ratio"] < 2.0
    assert metrics["max_soi_penetration_m"] < 0.002
