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

    original = sd._add_faults
    def with_dropout(builder, scenario, arm, state_port, actuation_port):
        state_port, actuation_port = original(builder, scenario, arm, state_port, actuation_port)
        drop = builder.AddNamedSystem("dropout", Dropout(arm.num_joints))
        builder.Connect(state_port, drop.get_input_port())
        return drop.get_output_port(), actuation_port
    sd._add_faults = with_dropout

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
