"""Adds the null-space repulsion baseline (controller name "potential")."""

from __future__ import annotations

import dataclasses

import numpy as np

from oac_drake.core.joint_limit_rows import JointLimitRows
from oac_drake.core.validation import per_joint
from oac_drake.diagrams.constraint_wiring import add_constraint_system, connect_controller_inputs
from oac_drake.diagrams.controller_wiring import (
    AddedController,
    ControllerWiring,
    with_scenario_period,
)
from oac_drake.diagrams.joint_tracking import add_joint_tracking
from oac_drake.systems.default_gains import tracking_kp
from oac_drake.systems.potential_controller import (
    PotentialController,
    PotentialControllerConfig,
)
from oac_drake.systems.timed_pass_through import TimedPassThrough, combine_step_times_us

#: Rows of the constraint system: every pair within the influence distance.
MAX_ROWS = 16


def add_potential_controller(
    wiring: ControllerWiring, config: PotentialControllerConfig
) -> AddedController:
    """Adds "obstacle_constraints", the potential-field "controller" and joint tracking.

    The joint tracking (``potential_*`` systems, see
    :func:`~oac_drake.diagrams.joint_tracking.add_joint_tracking`) uses
    ``config.tracking_kp`` (default
    :func:`~oac_drake.systems.default_gains.tracking_kp`: the shipped arm's
    table, lower towards the wrist, or gains bounded by another arm's
    inertia and effort limits) and ``config.tracking_kd`` (default 2 sqrt(kp),
    critical damping; kd dt stays far below 2 at 1 ms). They are
    acceleration gains [1/s^2]: the tracker's inverse dynamics multiplies
    them by the nominal mass matrix.

    Args:
        wiring: where the controller plugs in.
        config: its settings; a period of None is the scenario's.

    The tracking's torques reach the plant through
    ``potential_actuation_timer`` (a :class:`TimedPassThrough`): the
    returned ``step_times_us()`` gives, per control period, the
    controller's update plus the tracking computation [us], as diffik's does.

    Returns:
        The pipeline's ports and handles; ``systems["controller"]`` is the
        PotentialController, ``systems["integrator"]`` its command integrator,
        ``systems["timer"]`` the timer.

    Raises:
        InvalidInputError: the config's period is not the scenario's, or a
            setting is invalid for the arm.
    """
    b, arm = wiring.builder, wiring.arm
    n = arm.num_joints
    config = with_scenario_period(config, wiring.scenario)
    kp = per_joint(config.tracking_kp, tracking_kp(arm), n, "tracking_kp")
    # Critical damping for the given kp unless kd is given.
    kd = per_joint(config.tracking_kd, 2.0 * np.sqrt(kp), n, "tracking_kd")
    ctrl = wiring.add("controller", PotentialController(arm, config))
    connect_controller_inputs(wiring, ctrl)
    joint_limits = (
        JointLimitRows(
            arm.lower_position_limits(), arm.upper_position_limits(), config.position_margin
        )
        if config.joint_limit_repulsion
        else None
    )
    constraints = add_constraint_system(
        wiring,
        ctrl,
        max_rows=MAX_ROWS,
        influence_distance=config.influence_distance,
        extra_rows=() if joint_limits is None else (joint_limits,),
    )
    # The tracking's torques pass through a timer on their way to the plant,
    # so that a step's time is the command's and its tracking's, as diffik's.
    timer = wiring.add("potential_actuation_timer", TimedPassThrough(wiring.actuation.size()))
    integrator, _ = add_joint_tracking(
        dataclasses.replace(wiring, actuation=timer.get_input_port()), "potential", kp, kd
    )
    b.Connect(timer.get_output_port(), wiring.actuation)
    b.Connect(
        ctrl.get_commanded_velocity_output_port(),
        integrator.get_commanded_velocity_input_port(),
    )
    period = wiring.scenario.control_period

    def step_times():
        return combine_step_times_us(
            period,
            ctrl.step_sample_times(),
            ctrl.step_times_us() * 1e3,
            timer.sample_times(),
            timer.step_ns(),
        )

    return AddedController(
        actuation=timer.get_output_port(),
        status=ctrl.get_status_output_port(),
        redundancy=ctrl.redundancy,
        step_times_us=step_times,
        constraints=constraints,
        systems={
            "controller": ctrl,
            "obstacle_constraints": constraints,
            "integrator": integrator,
            "timer": timer,
        },
    )
