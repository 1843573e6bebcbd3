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


def test_joint_limit_rows_wired_by_hand_keep_the_joint_off_its_limit():
    """The setting acts through the constraint system's rows: without them the stop is hit."""
    assert _closest_to_a_limit(with_sources=False) <= 1e-6
    assert _closest_to_a_limit(with_sources=True) > 0.1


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
