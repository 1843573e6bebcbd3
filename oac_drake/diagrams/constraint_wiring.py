"""Wiring shared by the controller factories: inputs and the constraint system."""

from __future__ import annotations

from oac_drake.diagrams.controller_wiring import ControllerWiring
from oac_drake.systems.controller_base import ArmController
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

#: Broadphase margin of the constraint systems the builder adds [m].
PRUNE_MARGIN = 0.1


def connect_controller_inputs(wiring: ControllerWiring, controller: ArmController) -> None:
    """Feeds the controller the measured arm state and the end-effector reference."""
    wiring.builder.Connect(wiring.state, controller.get_state_input_port())
    wiring.builder.Connect(wiring.ee_reference, controller.get_ee_reference_input_port())


def add_constraint_system(
    wiring: ControllerWiring,
    controller: ArmController,
    *,
    max_rows: int,
    overload_policy: str = "closest",
    influence_distance: float = 0.0,
    task_dimension: int = 3,
    connect_rows: bool = True,
    share_kinematics: bool = True,
) -> ObstacleConstraintSystem:
    """Adds "obstacle_constraints" on the scenario's arm and obstacles.

    Its ``active_constraints`` feed the controller (unless ``connect_rows`` is
    False: the "none" baseline), and its ``chain_kinematics`` too when
    ``share_kinematics``, so that one kinematics pass per step serves both.
    """
    b = wiring.builder
    constraints = wiring.add(
        "obstacle_constraints",
        ObstacleConstraintSystem(
            wiring.arm,
            max_rows=max_rows,
            overload_policy=overload_policy,
            task_dimension=task_dimension,
            influence_distance=influence_distance,
            prune_margin=PRUNE_MARGIN,
        ),
    )
    b.Connect(wiring.state, constraints.get_state_input_port())
    b.Connect(wiring.obstacles, constraints.get_obstacles_input_port())
    if share_kinematics:
        b.Connect(
            constraints.get_chain_kinematics_output_port(),
            controller.get_chain_kinematics_input_port(),
        )
    if connect_rows:
        b.Connect(
            constraints.get_active_constraints_output_port(),
            controller.get_active_constraints_input_port(),
        )
    return constraints
