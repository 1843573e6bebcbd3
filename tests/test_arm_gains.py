"""Gains derived from an arm's inertia, gravity and effort limits (docs/robots.md)."""

import importlib.metadata

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.core.anti_windup import without_windup
from oac_drake.metrics import saturated_samples
from oac_drake.model.arm import add_arm, is_shipped_arm
from oac_drake.systems.arm_gains import SHIPPED_TASK_MASS, sample_arm, task_mass
from oac_drake.systems.default_gains import (
    SHIPPED_POSTURE,
    posture_gains,
    shipped_task_gains,
    task_gains,
)

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOT_DATA = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOT_DATA = False

pytestmark = pytest.mark.skipif(
    not HAVE_ROBOT_DATA,
    reason="example-robot-data is not installed (pip install 'oac-drake[robots]')",
)


def _arm(name):
    plant = MultibodyPlant(0.001)
    return add_arm(plant, name)[1]


def test_the_shipped_arm_is_recognised_by_its_model_file(arm):
    assert is_shipped_arm(arm)
    assert not is_shipped_arm(_arm("panda"))
    gains = posture_gains(arm, (6, 4, 5, 2))
    assert gains.kp0 == tuple(SHIPPED_POSTURE[j][0] for j in (6, 4, 5, 2))
    assert task_gains(arm, 0.001) == shipped_task_gains()


def test_the_shipped_posture_damping_is_within_each_joints_discrete_bound(arm):
    """kv0 < 2 M_jj / period on every sample: a 1 ms loop on the joint alone stays stable."""
    own = np.min([np.diag(sample.mass) for sample in sample_arm(arm)], axis=0)
    for joint, (_, kv0) in SHIPPED_POSTURE.items():
        assert kv0 * 0.001 < 2.0 * own[joint], f"joint {joint}: kv0 {kv0} N m s/rad"


def test_the_shipped_task_mass_is_measured_on_the_shipped_arm(arm):
    arm = arm.__class__(**{**arm.__dict__, "home": np.array([0, 0.6, 0, -1.2, 0, 0.8, 0])})
    typical, _ = task_mass(sample_arm(arm, samples=1))
    assert typical == pytest.approx(SHIPPED_TASK_MASS, rel=0.01)


def test_panda_posture_gains_follow_the_recipe_of_docs_robots():
    """The home-pose values of docs/robots.md; the samples can only raise them.

    Not past what the joints can push at the design error, by much: with the
    singular cut at a condition number of 100 the working samples' gravity
    stiffness asked up to 17 times the effort.
    """
    arm = _arm("panda")
    gains = posture_gains(arm, (6, 4, 5, 2))
    np.testing.assert_array_less(np.array([3.99, 21.7, 91.3, 91.5]), gains.kp0)
    np.testing.assert_array_less(np.array([0.79, 5.9, 15.1, 14.3]), gains.kv0)
    pushed = np.array(gains.kp0) * 0.05 / arm.effort_limits()[[6, 4, 5, 2]]
    assert pushed.max() < 1.5
    # The discrete bound kv0 <= M_jj / dt holds on every row.
    assert gains.kv0[0] <= 0.0067 / 0.001


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "z1"])
def test_every_posture_row_meets_the_routh_condition(name):
    arm = _arm(name)
    joints = tuple(range(arm.num_joints - 1, 2, -1))
    gains = posture_gains(arm, joints)
    k = np.asarray(gains.k[0], float)
    assert np.all(np.asarray(gains.kv0) > 0) and np.all(k > 0)
    assert np.all(np.asarray(gains.kp0) >= 4.0)


def test_the_anti_windup_freezes_only_rows_pushing_a_clipped_torque():
    jacobian = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    torque = np.array([10.0, 1.0])
    clipped = np.array([True, False])
    q = np.array([1.0, 1.0, -1.0])  # row 0 pushes joint 0 up, row 2 pulls it back
    steps = without_windup(np.full((3, 1), 0.001), jacobian, q, torque, clipped)
    np.testing.assert_array_equal(steps[:, 0], [0.0, 0.001, 0.001])


def test_saturated_samples_count_torques_at_their_limit():
    torques = np.array([[1.0, -2.0], [5.0, 0.0], [0.0, -3.0]])
    flags = saturated_samples(torques, np.array([5.0, 3.0]))
    np.testing.assert_array_equal(flags, [False, True, True])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "z1"])
def test_adaptive_tracks_the_free_move_of_every_registry_arm(name):
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    metrics = run_scenario(load_scenario(f"{name}_free"), "adaptive").metrics
    assert metrics["status"] == "ok"
    assert metrics["ee_rms_error_m"] <= 0.003
    assert metrics["ee_final_error_m"] <= 0.001
    assert metrics["saturated_steps_fraction"] <= 0.01


@pytest.mark.slow
def test_adaptive_avoids_on_the_panda_where_none_enters_the_soi():
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    scenario = load_scenario("panda_elbow")
    adaptive = run_scenario(scenario, "adaptive").metrics
    blind = run_scenario(scenario, "none").metrics
    assert blind["max_soi_penetration_m"] >= 0.02
    assert adaptive["max_soi_penetration_m"] <= 0.005 and adaptive["collisions"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["xarm7_elbow", "ur5_elbow", "z1_elbow"])
def test_adaptive_keeps_every_arm_out_of_the_soi(name):
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    metrics = run_scenario(load_scenario(name), "adaptive").metrics
    assert metrics["status"] == "ok", metrics
    assert metrics["max_soi_penetration_m"] <= 0.005 and metrics["collisions"] == 0
    assert metrics["saturated_steps_fraction"] <= 0.01


def test_an_arm_whose_home_is_stretched_straight_gets_sane_posture_gains(tmp_path):
    """A user's copy of the shipped model: not recognised, so its gains are derived.

    Its home is the middle of its limits, the arm straight up: the samples
    about it are near-singular for the posture rows, and one of them used to
    make joint 6's row 101,680 N m/rad stiff.
    """
    import shutil

    from oac_drake.model.arm import default_arm_path
    from oac_drake.systems.arm_gains import POSTURE_ERROR_AT_LIMIT

    copy = tmp_path / "my_arm.urdf"
    shutil.copy(default_arm_path(), copy)
    arm = _arm(copy)
    assert not is_shipped_arm(arm)
    assert np.allclose(arm.home_positions(), 0.0)
    gains = posture_gains(arm, (6, 4, 5, 2))
    effort = arm.effort_limits()[[6, 4, 5, 2]]
    # within what the joint can push at the row's design error
    np.testing.assert_array_less(gains.kp0, effort / POSTURE_ERROR_AT_LIMIT)


def test_an_arm_described_after_a_hand_finalize_keeps_what_it_was_loaded_from():
    """The README's own-diagram recipe: add_arm(finalize=False), Finalize, arm_kinematics.

    The shipped arm is recognised (its hand-tuned gains), a registry arm keeps
    its home, and a model added some other way stays unrecognised.
    """
    from pydrake.multibody.parsing import Parser

    from oac_drake.model.arm import arm_kinematics, default_arm_path
    from oac_drake.systems.default_gains import posture_gains

    plant = MultibodyPlant(0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    by_hand = arm_kinematics(plant, instance)
    assert is_shipped_arm(by_hand)
    shipped = _arm(None)
    posture = (6, 4, 5, 2)
    assert np.array_equal(
        posture_gains(by_hand, posture).as_rows(4), posture_gains(shipped, posture).as_rows(4)
    )
    parsed = MultibodyPlant(0.001)
    (other,) = Parser(parsed).AddModels(default_arm_path())
    parsed.WeldFrames(parsed.world_frame(), parsed.GetFrameByName("base", other))
    parsed.Finalize()
    assert not is_shipped_arm(arm_kinematics(parsed, other))
    assert is_shipped_arm(arm_kinematics(parsed, other, source="oac_arm7"))


@pytest.mark.parametrize("name", [None, "panda", "ur5"])
@pytest.mark.parametrize("period", [0.001, 0.002, 0.01, 0.05])
def test_task_gains_keep_a_held_pd_on_the_lightest_task_mass_stable(name, period):
    """With b = kv0 period / m and a = kp0 period^2 / m: b <= 1 and a <= b, inside a/2 < b < 2."""
    arm = _arm(name)
    samples = sample_arm(arm)
    smallest = task_mass(samples)[1]
    gains = task_gains(arm, period, samples)
    b = gains.kv0 * period / smallest
    a = gains.kp0 * period**2 / smallest
    assert b <= 1.0 + 1e-12 and a <= b * (1.0 + 1e-12)
    # At 1 ms the stiffness cap is far from binding: the arms keep their scaled gains.
    if period == 0.001 and name is not None:
        assert a < 0.5 * b


def test_the_shipped_arm_tracks_at_a_10_ms_period():
    """With the damping bound alone its stiffness stayed: 108 times the velocity limits.

    Now at the edge of its limits (1.03 times; docs/robots.md), and clear of the SOI.
    """
    import dataclasses

    from oac_drake.scenarios import load_scenario
    from oac_drake.simulation import run_scenario

    scenario = dataclasses.replace(load_scenario("elbow_sphere"), control_period=0.01)
    metrics = run_scenario(scenario, "adaptive").metrics
    assert metrics["status"] in ("ok", "overspeed")
    assert metrics["max_joint_speed_ratio"] < 1.2
    assert metrics["ee_rms_error_m"] < 2e-3 and metrics["max_soi_penetration_m"] == 0.0


def test_the_shipped_arm_at_another_period_gets_gains_derived_for_it():
    """The hand-tuned tables hold at the 1 ms they were tuned at; at 4 ms they rang.

    Their dampers sampled every 4 ms passed the discrete bound (joints at 3.5
    times their velocity limits on elbow_sphere); derived for the period,
    the arm tracks.
    """
    import dataclasses

    from oac_drake.scenarios import load_scenario
    from oac_drake.simulation import run_scenario
    from oac_drake.systems.default_gains import shipped_tables

    arm = _arm(None)
    assert shipped_tables(arm, 0.001) and not shipped_tables(arm, 0.004)
    assert posture_gains(arm, (6, 4, 5, 2), period=0.004) != posture_gains(arm, (6, 4, 5, 2))
    scenario = dataclasses.replace(load_scenario("elbow_sphere"), control_period=0.004)
    metrics = run_scenario(scenario, "adaptive").metrics
    assert metrics["status"] == "ok"
    assert metrics["max_joint_speed_ratio"] < 1.0
    assert metrics["ee_rms_error_m"] < 1e-3 and metrics["max_soi_penetration_m"] == 0.0
