"""Drake's DifferentialInverseKinematicsSystem with the "diffik" controller's recipe.

Four ingredients: a position-only ``LeastSquaresCost`` on the end-effector
velocity, a ``JointCenteringCost`` toward the nominal posture in its null
space, a ``JointVelocityLimitConstraint`` from the model's limits and a
``CollisionConstraint`` over the collision model's checker.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsSystem
from pydrake.multibody.math import SpatialVelocity
from pydrake.planning import DofMask, JointLimits

from oac_drake.diagrams.diffik_collision import CollisionModel
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.diffik_config import DiffIkConfig

#: Angular/translational selector for the end-effector task: translation only.
POSITION_ONLY_MASK = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])


def make_diffik_system(
    model: CollisionModel, scenario: Scenario, config: DiffIkConfig
) -> DifferentialInverseKinematicsSystem:
    """Drake's DiffIK with the "diffik" recipe, over ``model``'s checker.

    Args:
        model: the collision model (its plant is DiffIK's plant).
        scenario: the scenario; its control period is the time step when
            ``config.collision_horizon`` is None.
        config: the controller's settings.

    Returns:
        The DiffIK system, commanding the arm's velocities in active-dof order.
    """
    Dik = DifferentialInverseKinematicsSystem
    plant = model.plant
    key = model.arm.tip_frame.scoped_name().to_string()
    masks = {key: POSITION_ONLY_MASK}
    active = DofMask.MakeFromModel(plant, model.arm.model_instance)
    recipe = Dik.Recipe()
    recipe.AddIngredient(
        Dik.LeastSquaresCost(
            Dik.LeastSquaresCost.Config(
                cartesian_qp_weight=config.cartesian_qp_weight, cartesian_axis_masks=masks
            )
        )
    )
    recipe.AddIngredient(
        Dik.JointCenteringCost(
            Dik.JointCenteringCost.Config(
                posture_gain=config.posture_gain, cartesian_axis_masks=masks
            )
        )
    )
    recipe.AddIngredient(
        Dik.JointVelocityLimitConstraint(
            Dik.JointVelocityLimitConstraint.Config(
                min_margin=config.joint_limit_min_margin,
                influence_margin=config.joint_limit_influence_margin,
            ),
            JointLimits(plant, active),
        )
    )
    recipe.AddIngredient(
        Dik.CollisionConstraint(
            Dik.CollisionConstraint.Config(
                safety_distance=model.distances.safety,
                influence_distance=model.distances.influence,
            )
        )
    )
    limit = SpatialVelocity(np.full(3, 10.0), np.full(3, config.max_ee_speed))  # type: ignore[arg-type]  # pydrake stub
    return Dik(
        recipe=recipe,
        task_frame=plant.world_frame().scoped_name().to_string(),
        collision_checker=model.checker,
        active_dof=active,
        time_step=config.collision_horizon or scenario.control_period,
        K_VX=1.0,
        Vd_TG_limit=limit,
    )
