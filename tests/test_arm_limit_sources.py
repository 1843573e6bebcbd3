"""The arm's own rows in a diagram of one's own: what build_scenario_diagram wires, by hand."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, LogVectorOutput

from oac_drake.core import ObstacleSet
from oac_drake.core.self_collision_rows import SelfCollisionSettings
from oac_drake.errors import InvalidInputError
from oac_drake.model import add_arm, arm_kinematics
from oac_drake.systems import (
    AdaptiveController,
    AdaptiveControllerConfig,
    MinimumJerkTrajectorySource,
    ObstacleConstraintSystem,
)
from oac_drake.systems.arm_limit_sources import adaptive_arm_limit_sources

#: The joint_limit scenario's start: its reference drives joint 1 into its upper limit.
START = np.array([2.3, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
WAYPOINTS = [[-0.5705, 0.2697, 0.4178], [-0.6298, 0.0388, 0.4178]]


def _closest_to_a_limit(with_sources: bool) -> float:
    """The README's own-diagram wiring with joint-limit rows on: the smallest joint margin [rad]."""
    config = AdaptiveControllerConfig(joint_limit_constraints=True)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance)
    controller = builder.AddSystem(AdaptiveController(arm, config))
    rows = adaptive_arm_limit_sources(config, arm, scene_graph) if with_sources else ()
    constraints = builder.AddSystem(
        ObstacleConstraintSystem(
            arm,
            max_rows=controller.redundancy,
            influence_distance=controller.activation_zone,
            extra_rows=rows,
        )
    )
    none = builder.AddSystem(ConstantValueSource(Value[object](ObstacleSet.empty())))
    start = arm.chain_points_at(START)[0][-1]
    reference = builder.AddSystem(
        MinimumJerkTrajectorySource([start, *WAYPOINTS], [1.5, 1.5], start_time=0.5)
    )
    state = plant.get_state_output_port(instance)
    wires = {
        constraints.get_obstacles_input_port(): none.get_output_port(),
        constraints.get_state_input_port(): state,
        controller.get_state_input_port(): state,
        controller.get_active_constraints_input_port(): (
            constraints.get_active_constraints_output_port()
        ),
        plant.get_actuation_input_port(instance): controller.get_actuation_output_port(),
        controller.get_ee_reference_input_port(): reference.get_ee_reference_output_port(),
    }
    for into, out_of in wires.items():
        builder.Connect(out_of, into)
    log = LogVectorOutput(state, builder, 0.001)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), instance, START)
    simulator.AdvanceTo(4.0)
    q = log.FindLog(context).data()[: arm.num_joints].T
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    return float(np.min(np.minimum(q - lower, upper - q)))


def test_joint_limit_rows_wired_by_hand_keep_the_joint_off_its_limit(caplog):
    """The setting acts through the constraint system's rows: without them the stop is hit.

    A controller whose settings ask for rows its input does not offer says so, once.
    """
    import logging

    def asked_for(records) -> list[str]:
        return [r.getMessage() for r in records if "offers none" in r.getMessage()]

    with caplog.at_level(logging.WARNING):
        assert _closest_to_a_limit(with_sources=False) <= 1e-6
    (message,) = asked_for(caplog.records)
    assert "ask for joint-limit rows" in message and "adaptive_arm_limit_sources" in message
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert _closest_to_a_limit(with_sources=True) > 0.1
    assert asked_for(caplog.records) == []


def test_self_collision_rows_need_the_scene_graph():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance)
    config = AdaptiveControllerConfig(self_collision=SelfCollisionSettings())
    with pytest.raises(InvalidInputError, match="SceneGraph"):
        adaptive_arm_limit_sources(config, arm)
    (rows,) = adaptive_arm_limit_sources(config, arm, scene_graph)
    assert rows.source.num_pairs > 0  # kept to the zone: the default zones widen by speed
    assert adaptive_arm_limit_sources(AdaptiveControllerConfig(), arm, scene_graph) == []


def test_a_joint_limit_margin_the_arm_cannot_take_is_refused_when_the_controller_is_built():
    from pydrake.multibody.plant import MultibodyPlant

    _, arm = add_arm(MultibodyPlant(0.001))
    for margin in (-1.0, 10.0):
        config = AdaptiveControllerConfig(joint_limit_constraints=True, joint_limit_margin=margin)
        with pytest.raises(InvalidInputError, match="margin"):
            AdaptiveController(arm, config)
    AdaptiveController(arm, AdaptiveControllerConfig(joint_limit_margin=-1.0))  # rows off: unread


def _arm_in_a_diagram(name: str | None = None):
    """An arm added to a plant and SceneGraph of a diagram of its own: (arm, scene_graph)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, name, finalize=False) if name else add_arm(plant, finalize=False)
    plant.Finalize()
    return arm_kinematics(plant, instance), scene_graph


def test_rows_of_an_arm_with_other_joints_are_refused_wrapped_or_not():
    # The UR5's six joints against the shipped arm's seven: the compiled limit
    # kernel would read and write past the rows' arrays.
    arm, _ = _arm_in_a_diagram()
    ur5, _ = _arm_in_a_diagram("ur5")
    config = AdaptiveControllerConfig(joint_limit_constraints=True)
    for zone_lead in (0.0, None):  # plain rows, and rows kept to the zone (the default)
        settings = (
            config
            if zone_lead is None
            else AdaptiveControllerConfig(joint_limit_constraints=True, zone_lead=zone_lead)
        )
        rows = adaptive_arm_limit_sources(settings, ur5)
        with pytest.raises(InvalidInputError, match="JointLimitRows for 6 joints; the arm has 7"):
            ObstacleConstraintSystem(arm, max_rows=4, influence_distance=0.09, extra_rows=rows)


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_joint_limit_rows_refuse_a_state_of_another_size(kernels, monkeypatch):
    from oac_drake.core.extra_rows import ChainState

    monkeypatch.setenv("OAC_DRAKE_KERNELS", kernels)
    arm, _ = _arm_in_a_diagram()
    config = AdaptiveControllerConfig(joint_limit_constraints=True)
    (rows,) = adaptive_arm_limit_sources(config, arm)
    six = np.zeros(6)
    state = ChainState(six, six, np.tile(np.eye(4), (7, 1, 1)), np.zeros((7, 3)), np.zeros((6, 3)))
    with pytest.raises(InvalidInputError, match="for 7 joints given a state of 6"):
        rows.values(state)


def test_rows_built_for_another_arm_of_as_many_joints_are_refused():
    """The Panda's limits on the shipped arm would report a violated row that is not there."""
    arm, scene_graph = _arm_in_a_diagram()
    panda, panda_scene = _arm_in_a_diagram("panda")
    both = AdaptiveControllerConfig(
        joint_limit_constraints=True, self_collision=SelfCollisionSettings()
    )
    for source in adaptive_arm_limit_sources(both, panda, panda_scene):
        with pytest.raises(InvalidInputError, match="built for another arm .*panda_joint1"):
            ObstacleConstraintSystem(arm, max_rows=4, influence_distance=0.09, extra_rows=[source])
    # Its own arm's rows, and rows built by hand (which say no arm), are taken.
    own = adaptive_arm_limit_sources(both, arm, scene_graph)
    assert len(own) == 2
    ObstacleConstraintSystem(arm, max_rows=4, influence_distance=0.09, extra_rows=own)
    from oac_drake.core.joint_limit_rows import JointLimitRows

    by_hand = JointLimitRows(arm.lower_position_limits() + 0.1, arm.upper_position_limits() - 0.1)
    ObstacleConstraintSystem(arm, max_rows=4, influence_distance=0.09, extra_rows=[by_hand])


def test_self_collision_rows_refuse_a_scene_graph_that_is_not_the_arms():
    from pydrake.geometry import SceneGraph

    arm, _ = _arm_in_a_diagram()
    _, other_scene = _arm_in_a_diagram()
    config = AdaptiveControllerConfig(self_collision=SelfCollisionSettings())
    for wrong in (SceneGraph(), other_scene):
        with pytest.raises(InvalidInputError, match="this SceneGraph does not hold it"):
            adaptive_arm_limit_sources(config, arm, wrong)
    with pytest.raises(InvalidInputError, match="got a MultibodyPlant"):
        adaptive_arm_limit_sources(config, arm, arm.plant)


def test_an_abort_by_the_constraint_systems_cap_says_so(caplog):
    """Rows capped below r abort on the constraint system's verdict, and the log names the cap."""
    import logging

    from oac_drake.core.evaluation import ActiveConstraints
    from oac_drake.systems.controller_status import ControllerStatus

    arm, _ = _arm_in_a_diagram()
    controller = AdaptiveController(arm)
    assert controller.redundancy == 4 and controller.activation_zone > 0.0
    kept = 2  # a constraint system of max_rows 2, with 3 pairs inside their SOIs, 5 in the zone
    rows = ActiveConstraints(
        error=np.full(kept, 0.01), error_rate=np.zeros(kept), jacobian=np.ones((kept, 7)) * 0.1,
        g=np.full(kept, -0.01), links=np.array([3, 4]), obstacle_ids=np.array([0, 1]),
        points=np.zeros((kept, 3)), normals=np.tile([1.0, 0.0, 0.0], (kept, 1)),
        count=5, overloaded=True, aborted=True, violated=3,
    )  # fmt: skip
    context = controller.CreateDefaultContext()
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    controller.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
    tip = arm.chain_points_at(q)[0][-1]
    controller.get_ee_reference_input_port().FixValue(context, np.concatenate([tip, np.zeros(6)]))
    controller.get_active_constraints_input_port().FixValue(context, Value[object](rows))
    simulator = Simulator(controller, context)
    with caplog.at_level(logging.WARNING):
        simulator.AdvanceTo(0.002)
    status = controller.get_status_output_port().Eval(simulator.get_context())
    assert int(status[0]) == ControllerStatus.ABORTED
    (message,) = [r.getMessage() for r in caplog.records if "aborted" in r.getMessage()]
    assert message.startswith("3 constraints inside their SOI or margin (5 within the activation")
    assert (
        "the constraint system's cap of 2 rows (its max_rows; the controller has r = 4)" in message
    )


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_a_constraint_system_with_rows_of_the_arms_own_always_gives_kinds(kernels, monkeypatch):
    """Obstacle rows only (no extra one near): kinds zeros, not None; without extras: None."""
    monkeypatch.setenv("OAC_DRAKE_KERNELS", kernels)
    arm, _ = _arm_in_a_diagram()
    config = AdaptiveControllerConfig(joint_limit_constraints=True)
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])  # every joint far from its limits
    elbow = arm.chain_points_at(q)[0][3]
    near = ObstacleSet(elbow[None] + [[0.0, 0.12, 0.0]], soi_radii=[0.1])
    for extra, given in ((adaptive_arm_limit_sources(config, arm), True), ((), False)):
        system = ObstacleConstraintSystem(
            arm, max_rows=4, influence_distance=0.03, extra_rows=extra
        )
        context = system.CreateDefaultContext()
        system.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
        system.get_obstacles_input_port().FixValue(context, Value[object](near))
        rows = system.get_active_constraints_output_port().Eval(context)
        assert rows.g.shape[0] >= 1  # the obstacle's rows, on the links about the elbow
        if given:
            assert rows.kinds.tolist() == [0] * rows.g.shape[0]
        else:
            assert rows.kinds is None


def test_the_none_baseline_takes_no_rows_of_the_arms_own(caplog):
    """It is blind to every row: a scenario's arm_limit_rows leave it as it is, and unwarned."""
    import logging

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import load_scenario

    with caplog.at_level(logging.WARNING):
        built = build_scenario_diagram(load_scenario("joint_limit"), "none", monitors=False)
        simulator = Simulator(built.diagram)
        built.set_initial_state(simulator.get_mutable_context())
        simulator.Initialize()
    controller = built.controller.systems["controller"]
    assert controller.arm_rows_asked == ""
    assert not [r for r in caplog.records if "offers none" in r.getMessage()]
