"""Drake's own differential IK as a scenario controller (controller name "diffik").

Drake's ``DifferentialInverseKinematicsSystem`` (recipe in
:mod:`~oac_drake.diagrams.diffik_recipe`, collision model in
:mod:`~oac_drake.diagrams.diffik_collision`) computes a joint-velocity
command from the measured state, the end-effector reference and the
obstacles; :class:`~oac_drake.systems.diffik_sampler.DiffIkSampler`
evaluates and holds it once per control period, and ``add_joint_tracking``
turns it into torques. If the QP fails, Drake returns zero velocity, the arm
is held where it is commanded and the step reports SOLVER_FAILED.
"""

from __future__ import annotations

import dataclasses
import logging

from pydrake.systems.primitives import ConstantVectorSource

from oac_drake.diagrams.controller_wiring import AddedController, ControllerWiring
from oac_drake.diagrams.diffik_collision import make_collision_model
from oac_drake.diagrams.diffik_recipe import make_diffik_system
from oac_drake.diagrams.joint_tracking import add_joint_tracking
from oac_drake.systems.default_gains import with_arm_gains
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.diffik_inputs import DiffIkInputs
from oac_drake.systems.diffik_sampler import DiffIkSampler
from oac_drake.systems.speed_report import SpeedReport
from oac_drake.systems.timed_pass_through import TimedPassThrough, combine_step_times_us


def add_diffik_controller(wiring: ControllerWiring, config: DiffIkConfig) -> AddedController:
    """Adds Drake's DiffIK, its sampler and joint tracking.

    Systems added (named): ``diffik_inputs``, ``diffik_nominal_posture``,
    ``diffik`` (Drake's DifferentialInverseKinematicsSystem), ``diffik_sampler``,
    the joint tracking (``diffik_integrator``, ``diffik_inverse_dynamics`` and
    the rest of :func:`~oac_drake.diagrams.joint_tracking.add_joint_tracking`) and
    ``diffik_actuation_timer``. The controller's ``step_times_us()`` gives,
    per control period, the DiffIK evaluation plus the tracking computation
    [us], its ``solve_times_us()`` the DiffIK evaluations alone; its
    ``systems`` hold the systems and the collision model. There is no
    obstacle constraint system.
    """
    b, scenario, arm = wiring.builder, wiring.scenario, wiring.arm
    config = with_arm_gains(config, arm)
    assert config.position_gain is not None  # with_arm_gains filled it
    n = arm.num_joints
    period = scenario.control_period
    horizon = config.collision_horizon or period
    model = make_collision_model(scenario, config.influence_margin)
    nominal = model.nominal_positions(scenario)
    tip = model.arm.tip_frame

    diffik = wiring.add("diffik", make_diffik_system(model, scenario, config))
    inputs = wiring.add(
        "diffik_inputs",
        DiffIkInputs(
            model.plant,
            tip,
            tip.scoped_name().to_string(),
            model.arm_position_indices,
            model.obstacle_position_indices,
            model.parked,
            nominal,
            config.position_gain,
            config.max_ee_speed,
            lookahead=horizon if config.predict_obstacles else 0.0,
        ),
    )
    posture = wiring.add("diffik_nominal_posture", ConstantVectorSource(nominal))  # type: ignore[arg-type]  # pydrake stub
    speed = SpeedReport(arm, logging.getLogger(DiffIkSampler.__module__))
    sampler = wiring.add("diffik_sampler", DiffIkSampler(n, period, model.command_order, speed))
    timer = wiring.add("diffik_actuation_timer", TimedPassThrough(wiring.actuation.size()))
    kp, kd = config.tracking_gains(n)
    integrator, _ = add_joint_tracking(
        dataclasses.replace(wiring, actuation=timer.get_input_port()), "diffik", kp, kd
    )

    b.Connect(wiring.state, inputs.get_state_input_port())
    b.Connect(wiring.ee_reference, inputs.get_ee_reference_input_port())
    b.Connect(wiring.obstacles, inputs.get_obstacles_input_port())
    b.Connect(inputs.get_position_output_port(), diffik.get_input_port_position())
    b.Connect(posture.get_output_port(), diffik.get_input_port_nominal_posture())
    b.Connect(
        inputs.get_desired_cartesian_velocities_output_port(),
        diffik.get_input_port_desired_cartesian_velocities(),
    )
    b.Connect(diffik.get_output_port_commanded_velocity(), sampler.get_diffik_velocity_input_port())
    b.Connect(wiring.state, sampler.get_state_input_port())
    b.Connect(wiring.ee_reference, sampler.get_ee_reference_input_port())
    b.Connect(
        sampler.get_commanded_velocity_output_port(),
        integrator.get_commanded_velocity_input_port(),
    )
    b.Connect(timer.get_output_port(), wiring.actuation)

    def step_times():
        return combine_step_times_us(
            period, sampler.sample_times(), sampler.step_ns(), timer.sample_times(), timer.step_ns()
        )

    return AddedController(
        actuation=timer.get_output_port(),
        status=sampler.get_status_output_port(),
        redundancy=n - 3,
        step_times_us=step_times,
        solve_times_us=lambda: sampler.step_ns() / 1000.0,
        systems={
            "diffik": diffik,
            "inputs": inputs,
            "sampler": sampler,
            "integrator": integrator,
            "timer": timer,
            "collision_model": model,
        },
    )
