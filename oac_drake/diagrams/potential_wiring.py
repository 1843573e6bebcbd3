"""Factory that adds the null-space repulsion baseline (controller name "potential")."""

from __future__ import annotations

import numpy as np

from oac_drake.diagrams.constraint_wiring import add_constraint_system, connect_controller_inputs
from oac_drake.diagrams.joint_tracking import PipelineController, add_joint_tracking
from oac_drake.systems.potential_controller import (
    PotentialControllerConfig,
    PotentialFieldController,
)

#: Rows of the constraint system: every pair within the influence distance.
MAX_ROWS = 16
#: Joint tracking gains of the inverse-dynamics controller (chain order) of a
#: 7-joint arm, lower towards the wrist; another arm gets 900 on every joint,
#: as the "diffik" baseline uses. They are acceleration gains [1/s^2] (Drake's
#: InverseDynamicsController multiplies them by the nominal mass matrix, so
#: the light wrist is not over-driven); kd = 2 sqrt(kp) [1/s] is critical
#: damping, and kd * dt <= 0.06 << 2 keeps the 1 ms loop stable.
TRACKING_KP = np.array([900.0, 900.0, 400.0, 400.0, 100.0, 100.0, 30.0])
TRACKING_KD = 2.0 * np.sqrt(TRACKING_KP)


def add_potential_controller(wiring):
    """Adds "obstacle_constraints", the potential-field "controller" and joint tracking.

    Options (``wiring.options``): ``config``, a
    :class:`~oac_drake.systems.potential_controller.PotentialControllerConfig`
    (default: the defaults with the scenario's control period); ``tracking_kp``
    and ``tracking_kd``, per-joint gains of the joint tracking (default
    :data:`TRACKING_KP`, and 2 sqrt(kp)).

    Returns:
        (PipelineController, constraint system).
    """
    b, arm, scenario = wiring.builder, wiring.arm, wiring.scenario
    config = wiring.options.get("config") or PotentialControllerConfig(
        period=scenario.control_period
    )
    default_kp = (
        TRACKING_KP if arm.num_joints == TRACKING_KP.size else np.full(arm.num_joints, 900.0)
    )
    kp = np.asarray(wiring.options.get("tracking_kp", default_kp), float)
    # Critical damping for the given kp unless kd is given.
    kd = np.asarray(wiring.options.get("tracking_kd", 2.0 * np.sqrt(kp)), float)
    ctrl = b.AddNamedSystem("controller", PotentialFieldController(arm, config))
    connect_controller_inputs(wiring, ctrl)
    constraints = add_constraint_system(
        wiring, ctrl, max_rows=MAX_ROWS, influence_distance=config.influence_distance
    )
    integrator, actuation_port = add_joint_tracking(wiring, "potential", kp, kd)
    b.Connect(
        ctrl.get_commanded_velocity_output_port(),
        integrator.get_commanded_velocity_input_port(),
    )
    pipeline = PipelineController(
        actuation_port,
        ctrl.get_status_output_port(),
        ctrl.redundancy or arm.num_joints - 3,
        ctrl.step_times_us,
    )
    return pipeline, constraints
