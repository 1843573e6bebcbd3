"""The loop's timing: a control update reads the state the plant's step just produced."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator

from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.scenarios import load_scenario


def test_the_controller_steps_on_the_state_the_plant_just_produced():
    """The adaptive step's hold target, the q it stepped on, is the plant's current q.

    With a period of delay it would be the q of the instant before, and the
    posture dampers' discrete bound (docs/method.md) would be 1, not 2.
    """
    built = build_scenario_diagram(load_scenario("elbow_sphere"), "adaptive", monitors=False)
    simulator = Simulator(built.diagram)
    built.set_initial_state(simulator.get_mutable_context())
    simulator.Initialize()
    controller = built.diagram.GetSubsystemByName("controller")
    plant = built.plant
    arm = built.arm
    previous = None
    for t in (1.000, 1.001, 1.002):  # mid-move
        simulator.AdvanceTo(t)
        context = simulator.get_context()
        own = controller.GetMyContextFromRoot(context)
        packed = own.get_discrete_state(controller._state_index).value()
        stepped_on = packed[controller._slices["hold_q"]]
        plant_context = plant.GetMyContextFromRoot(context)
        q = plant.GetPositions(plant_context, arm.model_instance)[arm.position_indices]
        np.testing.assert_array_equal(stepped_on, q)
        if previous is not None:  # the arm moves: equal to this step's q, not the last one's
            assert np.abs(q - previous).max() > 1e-9
        previous = q
