"""The velocity-level pipelines survive a measurement dropout (no hang, no NaN)."""

import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import LeafSystem
    import oac_drake.diagrams.scenario_diagram as sd
    from oac_drake.scenarios.scenario import load_scenario

    class Dropout(LeafSystem):  # joint 1 unmeasured (NaN) for 50 ms
        def __init__(self, n):
            super().__init__()
            self._u = self.DeclareVectorInputPort("u", 2 * n)
            self.DeclareVectorOutputPort("y", 2 * n, self._calc)
        def _calc(self, context, output):
            y = np.array(self._u.Eval(context))
            if 0.2 <= context.get_time() < 0.25:
                y[1] = np.nan
            output.SetFromVector(y)

    original = sd.add_faults
    def with_dropout(builder, scenario, arm, state_port, actuation_port):
        state_port, actuation_port = original(builder, scenario, arm, state_port, actuation_port)
        drop = builder.AddNamedSystem("dropout", Dropout(arm.num_joints))
        builder.Connect(state_port, drop.get_input_port())
        return drop.get_output_port(), actuation_port
    sd.add_faults = with_dropout

    built = sd.build_scenario_diagram(load_scenario("elbow_sphere"), "{controller}", monitors=False)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_state(context)
    simulator.Initialize()
    simulator.AdvanceTo(0.22)  # in the dropout
    status = built.diagram.GetOutputPort("controller_status").Eval(context)
    simulator.AdvanceTo(0.3)  # after it
    state = built.diagram.GetOutputPort("state").Eval(context)
    print("finite" if np.isfinite(state).all() else "NaN", int(status[0]))
    """
)


@pytest.mark.parametrize("controller", ["potential", "diffik"])
def test_a_measurement_dropout_ends_in_a_fault_not_a_hang(controller):
    # A separate process, so that a hang fails the test instead of stalling it.
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT.replace("{controller}", controller)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    finite, status = run.stdout.split()[-2:]
    assert finite == "finite"
    assert int(status) == 3  # ControllerStatus.FAULT, reported during the dropout


@pytest.mark.parametrize("controller", ["potential", "diffik"])
def test_the_tracker_is_the_inverse_dynamics_controller_without_continuous_state(controller):
    # Its torque equals InverseDynamicsController's with no integral gain, to
    # the bit, and the loop has no continuous state for an integrator to step.
    import numpy as np
    from pydrake.systems.controllers import InverseDynamicsController

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.model.nominal import nominal_arm
    from oac_drake.scenarios.scenario import load_scenario

    scenario = load_scenario("elbow_sphere")
    built = build_scenario_diagram(scenario, controller, monitors=False)
    diagram = built.diagram
    assert diagram.num_continuous_states() == 0
    tracker = diagram.GetSubsystemByName(f"{controller}_inverse_dynamics")
    integrator = diagram.GetSubsystemByName(f"{controller}_integrator")
    gains = diagram.GetSubsystemByName(f"{controller}_pd").D()
    n = gains.shape[0]
    kp, kd = np.diag(gains[:, :n]), np.diag(gains[:, n:])
    model = nominal_arm(scenario.arm_model, scenario.tip_frame, scenario.time_step)
    reference = InverseDynamicsController(model.plant, kp, np.zeros(n), kd, False)
    reference_context = reference.CreateDefaultContext()

    context = diagram.CreateDefaultContext()
    built.set_initial_state(context)
    plant = built.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    integrator_context = integrator.GetMyMutableContextFromRoot(context)
    rng = np.random.default_rng(3)
    q0 = plant.GetPositions(plant_context)
    for _ in range(20):
        measured = np.concatenate([q0 + rng.normal(scale=0.3, size=n), rng.normal(size=n)])
        desired = measured + rng.normal(scale=0.05, size=2 * n)
        plant.SetPositionsAndVelocities(plant_context, measured)
        integrator_context.SetDiscreteState(desired)
        torque = tracker.get_output_port_generalized_force().Eval(
            tracker.GetMyContextFromRoot(context)
        )
        reference.get_input_port_estimated_state().FixValue(reference_context, measured)
        reference.get_input_port_desired_state().FixValue(reference_context, desired)
        expected = reference.get_output_port_control().Eval(reference_context)
        np.testing.assert_array_equal(torque, expected)


@pytest.mark.parametrize("controller", ["potential", "diffik"])
def test_the_missing_measurement_filter_only_where_the_state_can_miss_one(controller):
    # The plant's state (or it with Gaussian noise) is finite: no filter and
    # its Python call per step. A state from elsewhere keeps it (the dropout
    # test above fails without it).
    import oac_drake.diagrams.scenario_diagram as sd
    from oac_drake.scenarios.scenario import load_scenario

    def names(scenario):
        built = sd.build_scenario_diagram(scenario, controller, monitors=False)
        return {system.get_name() for system in built.diagram.GetSystems()}

    scenario = load_scenario("elbow_sphere")
    assert f"{controller}_finite_state" not in names(scenario)
    noisy = scenario.replace(position_noise=1e-3, velocity_noise=1e-2)
    assert "measurement_noise" in names(noisy)
    assert f"{controller}_finite_state" not in names(noisy)
