"""With the arm's own rows on, the adaptive step's kernel is loaded before the first step."""

from __future__ import annotations

import pytest
from pydrake.systems.analysis import Simulator

from oac_drake.core.compiled import adaptive_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.scenarios import load_scenario


@pytest.mark.skipif(not use_numba(), reason="the numpy reference has no kernels to load")
@pytest.mark.parametrize("name", ["elbow_sphere", "pose_elbow"])
def test_no_kernel_signature_is_added_in_a_step(name):
    """Position and full-pose tasks alike."""
    scenario = load_scenario(name).replace(arm_limit_rows=["joint_limits", "self_collision"])
    built = build_scenario_diagram(scenario, "adaptive")
    step = adaptive_kernels.controller_step  # the step's entry, which calls adaptive_step
    before = set(step.signatures)
    simulator = Simulator(built.diagram)
    built.set_initial_state(simulator.get_mutable_context())
    simulator.Initialize()
    simulator.AdvanceTo(0.05)  # the first steps: nothing active yet
    assert set(step.signatures) == before
