"""Bad controller settings are refused up front, naming the field and the value."""

import numpy as np
import pytest

from oac_drake.core.adaptive_law import AdaptiveGains
from oac_drake.errors import InvalidInputError
from oac_drake.systems.adaptive_controller import AdaptiveController, AdaptiveControllerConfig
from oac_drake.systems.adaptive_hold import MAX_BRAKING_STEPS
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.khatib_config import KhatibControllerConfig
from oac_drake.systems.khatib_controller import KhatibController
from oac_drake.systems.potential_controller import PotentialController, PotentialControllerConfig
from oac_drake.systems.qp_config import osqp_settings
from oac_drake.systems.qp_controller import QpController, QpControllerConfig

NAN, INF = float("nan"), float("inf")

# ---------------------------------------------------------------------------
# PotentialControllerConfig: checked when it is made (the wiring reads the
# tracking gains before any controller exists).


@pytest.mark.parametrize(
    "field, value",
    [
        ("obstacle_damping", NAN),
        ("task_damping", NAN),
        ("task_damping", -1.0),
        ("task_epsilon", -1.0),
        ("obstacle_epsilon", NAN),
        ("full_gain_distance", -1.0),
        ("full_gain_distance", 0.08),
        ("max_clamped", -1),
        ("max_clamped", NAN),
        ("max_clamped", INF),
        ("max_clamped", 1e300),
        ("max_clamped", 2.5),
        ("task_gain", (1.0, 2.0)),
        ("task_gain", "x"),
        ("centering_gain", "x"),
        ("centering_gain", -1.0),
        ("tracking_kp", -1),
        ("tracking_kp", (900.0, NAN)),
        ("tracking_kd", -1.0),
        ("limit_gain", "x"),
        ("position_margin", None),
        ("velocity_scale", 1.5),
        ("repulsion_speed", NAN),
        ("repulsion_exponent", 0.0),
        ("max_repulsion_speed", -0.1),
        ("influence_distance", (0.08,)),
        ("obstacle_feedforward", None),
        ("joint_limit_repulsion", "yes"),
        ("posture_reference", "x"),
        ("posture_reference", (INF,) * 7),
    ],
)
def test_potential_settings_are_checked(field, value):
    with pytest.raises(InvalidInputError, match=field):
        PotentialControllerConfig(**{field: value})


def test_potential_negative_tracking_kp_names_itself_not_kd():
    with pytest.raises(InvalidInputError, match="tracking_kp") as raised:
        PotentialControllerConfig(tracking_kp=-1)
    assert "tracking_kd" not in str(raised.value)


def test_potential_posture_reference_length_is_checked_against_the_arm(arm):
    with pytest.raises(InvalidInputError, match="posture_reference must have 7"):
        PotentialController(arm, PotentialControllerConfig(posture_reference=(0.0,) * 3))


def test_potential_more_clamps_than_joints_are_all_joints(arm):
    controller = PotentialController(arm, PotentialControllerConfig(max_clamped=10**30))
    assert controller._max_clamped == arm.num_joints


# ---------------------------------------------------------------------------
# QpControllerConfig: checked when the controller is built.


@pytest.mark.parametrize(
    "field, value",
    [
        ("stop_kd", -50.0),
        ("stop_kd", (1.0,) * 6),
        ("max_iter", 0),
        ("max_iter", 4000.5),
        ("max_iter", 4000.0),
        ("max_iter", "x"),
        ("max_iter", None),
        ("max_iter", 2**40),
        ("rho", -1.0),
        ("rho", "x"),
        ("eps_abs", -1.0),
        ("eps_rel", NAN),
        ("scaling", -3),
        ("scaling", 10**6),
        ("check_termination", -1),
        ("check_termination", 2.5),
        ("adaptive_rho_interval", None),
        ("position_horizon", 1e-300),
        ("velocity_horizon", 1e300),
        ("max_obstacle_rows", NAN),
        ("max_obstacle_rows", INF),
        ("max_obstacle_rows", 1e6),
        ("max_obstacle_rows", 1e300),
        ("max_obstacle_rows", 10**6),
        ("max_obstacle_rows", 16.0),
        ("slack_weight", "x"),
        ("barrier_k0", (1.0,)),
        ("task_kp", "x"),
        ("relaxed_tolerance", -1.0),
        ("model_joint_damping", None),
        ("self_collision", 0.1),
        ("task_dimension", 3.0),
        ("posture_kp", "x"),
    ],
)
def test_qp_settings_are_checked(arm, field, value):
    with pytest.raises(InvalidInputError, match=field):
        QpController(arm, QpControllerConfig(**{field: value}))


def test_qp_tolerances_must_not_both_be_zero(arm):
    with pytest.raises(InvalidInputError, match="eps_abs and eps_rel"):
        QpController(arm, QpControllerConfig(eps_abs=0.0, eps_rel=0.0))


def test_qp_osqp_ints_reach_osqp_as_ints():
    settings = osqp_settings(QpControllerConfig(max_iter=np.int64(100)), relaxation=True)
    assert settings["max_iter"] == 400 and type(settings["max_iter"]) is int


# ---------------------------------------------------------------------------
# KhatibControllerConfig: checked when the controller is built.


@pytest.mark.parametrize(
    "field, value",
    [
        ("min_distance", 1e-300),
        ("limit_influence_distance", 1e-300),
        ("limit_gain", 1e-300),
        ("repulsion_gain", 0.0),  # its derived min_distance is 0
        ("repulsion_gain", "x"),
        ("inertia_conditioning", "x"),
        ("stop_kd", None),
        ("approach_damping", (1.0,)),
        ("task_kd", "x"),
        ("influence_distance", None),
        ("max_row_inertia", "x"),
        ("max_obstacle_rows", 1e300),
        ("max_obstacle_rows", NAN),
        ("max_obstacle_rows", 10**6),
        ("project_repulsion", None),
        ("posture_kp", "x"),
    ],
)
def test_khatib_settings_are_checked(arm, field, value):
    with pytest.raises(InvalidInputError, match=field):
        KhatibController(arm, KhatibControllerConfig(**{field: value}))


# ---------------------------------------------------------------------------
# DiffIkConfig: checked when it is made (Drake's own checks exit).


@pytest.mark.parametrize(
    "field, value",
    [
        ("kd", -1.0),
        ("kd", (NAN,) * 7),
        ("kp", -1.0),
        ("kp", 0.0),
        ("kp", "x"),
        ("position_gain", -1.0),
        ("max_ee_speed", NAN),
        ("max_ee_speed", -1.0),
        ("cartesian_qp_weight", NAN),
        ("cartesian_qp_weight", -1.0),
        ("posture_gain", NAN),
        ("posture_gain", -1.0),
        ("collision_horizon", NAN),
        ("collision_horizon", -0.05),
        ("joint_limit_min_margin", -1.0),
        ("joint_limit_min_margin", NAN),
        ("joint_limit_influence_margin", NAN),
        ("joint_limit_influence_margin", 0.001),  # not above the min margin
        ("influence_margin", 0.0),
        ("predict_obstacles", None),
    ],
)
def test_diffik_settings_are_checked(field, value):
    with pytest.raises(InvalidInputError, match=field):
        DiffIkConfig(**{field: value})


def test_diffik_gain_lengths_are_checked_against_the_arm():
    with pytest.raises(InvalidInputError, match="kp"):
        DiffIkConfig(kp=(900.0, 900.0)).tracking_gains(7)
    with pytest.raises(InvalidInputError, match="kd"):
        DiffIkConfig(kp=900.0, kd=(60.0,) * 6).tracking_gains(7)


# ---------------------------------------------------------------------------
# AdaptiveControllerConfig: checked when it is made, and against the arm
# when the controller is built.


@pytest.mark.parametrize(
    "field, value",
    [
        ("task", 5),
        ("posture", "x"),
        ("constraint", AdaptiveGains),  # the class, not gains
        ("posture_joints", 5),
        ("posture_joints", "6452"),
        ("posture_joints", (6.0, 4, 5, 2)),
        ("posture_reference", "x"),
        ("posture_reference", (1.0,) * 3),
        ("posture_reference", ((0.0, 0.0), (0.0, 0.0))),
        ("resume_posture_in_place", None),
        ("saturate", "yes"),
        ("self_collision", 0.1),
        ("task_dimension", 3.0),
        ("hold_kp", 1e308),
        ("hold_kd", INF),
        ("hold_ki", "x"),
    ],
)
def test_adaptive_settings_are_checked(arm, field, value):
    with pytest.raises(InvalidInputError, match=field):
        AdaptiveController(arm, AdaptiveControllerConfig(**{field: value}))


def test_adaptive_posture_reference_beyond_the_limits_names_the_joint(arm):
    with pytest.raises(InvalidInputError, match=r"posture_reference.*joint 6.*limits") as raised:
        AdaptiveController(arm, AdaptiveControllerConfig(posture_reference=(1e6,) * 4))
    assert "1e+06" in str(raised.value)


@pytest.mark.parametrize("kp", [1e-20, (1e-300,) * 7])
def test_adaptive_soft_hold_gains_cap_the_braking_steps(arm, kp):
    gains = AdaptiveController(arm, AdaptiveControllerConfig(hold_kp=kp))._hold_law.gains
    assert isinstance(gains.braking_steps, int)
    assert 0 <= gains.braking_steps <= MAX_BRAKING_STEPS
    if kp == 1e-20:
        assert gains.braking_steps == MAX_BRAKING_STEPS


def test_numpy_zero_d_gains_and_a_range_of_posture_joints_are_accepted(arm):
    QpController(arm, QpControllerConfig(task_kp=np.array(900.0)))
    config = AdaptiveControllerConfig(posture_joints=range(3, 7))
    assert AdaptiveController(arm, config) is not None


@pytest.mark.parametrize("controller", ["adaptive", "qp"])
def test_a_task_dimension_other_than_the_scenarios_is_refused_and_none_takes_the_scenarios(
    controller,
):
    """The scenario's reference decides the task: a config that asks for another is an error."""
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.systems.qp_config import QpControllerConfig

    config_class = AdaptiveControllerConfig if controller == "adaptive" else QpControllerConfig
    for name, scenario_m, other in (("pose_elbow", 6, 3), ("elbow_sphere", 3, 6)):
        scenario = load_scenario(name)
        with pytest.raises(InvalidInputError, match=f"task_dimension = {other} differs"):
            build_scenario_diagram(scenario, config_class(task_dimension=other), monitors=False)
        with pytest.raises(InvalidInputError, match="task_dimension must be 3 or 6"):
            build_scenario_diagram(scenario, config_class(task_dimension=4), monitors=False)
        for config in (config_class(), config_class(task_dimension=scenario_m)):
            built = build_scenario_diagram(scenario, config, monitors=False)
            assert built.diagram.GetSubsystemByName("controller")._m == scenario_m


def test_a_controller_built_alone_takes_the_position_task_by_default(arm):
    assert AdaptiveController(arm, AdaptiveControllerConfig())._m == 3


@pytest.mark.parametrize(
    "gains",
    [{"kp0": -5000.0}, {"kv0": (10.0, -1.0)}, {"wp": -1.0}, {"wv": -0.5}],
)
def test_adaptive_gains_that_push_the_error_away_are_refused(gains):
    """A negative stiffness, damping or error weight diverges (23.8x the speed limit)."""
    (name,) = gains
    with pytest.raises(InvalidInputError, match=f"gain {name} must be >= 0"):
        AdaptiveGains(**gains)
