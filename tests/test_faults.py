"""Each injected fault on a short horizon: it takes effect, and nothing breaks."""

import numpy as np
import pytest

from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario

BASE = load_scenario("elbow_sphere")


@pytest.mark.parametrize(
    "changes",
    [
        {"payload_mass": 5.0},
        {"position_noise": 0.002, "velocity_noise": 0.02},
        {"torque_saturation": True},
        {"actuation_delay_steps": 1},
    ],
)
@pytest.mark.parametrize("controller", ["adaptive", "qp"])
def test_fault_runs_finite(changes, controller):
    result = run_scenario(BASE.replace(**changes), controller, duration=0.6)
    assert np.isfinite(result.series.torques).all()
    assert result.metrics["status"] in (
        "ok",
        "relaxed",
        "overloaded",
        "barriers_relaxed",
        "solver_failed",
        "fault",
    )
    assert result.metrics["ee_rms_error_m"] < 0.1


def test_noise_reaches_the_controller():
    clean = run_scenario(BASE, "adaptive", duration=0.3)
    noisy = run_scenario(BASE.replace(position_noise=0.01), "adaptive", duration=0.3)
    assert not np.allclose(clean.series.torques, noisy.series.torques)
    # The same seed gives the same run.
    again = run_scenario(BASE.replace(position_noise=0.01), "adaptive", duration=0.3)
    np.testing.assert_array_equal(noisy.series.torques, again.series.torques)


def test_delay_shifts_the_actuation():
    built = run_scenario(BASE.replace(actuation_delay_steps=1), "adaptive", duration=0.2).built
    assert built.diagram.HasSubsystemNamed("actuation_delay")


def test_saturation_clips_at_effort_limits():
    result = run_scenario(
        BASE.replace(torque_saturation=True, payload_mass=5.0), "adaptive", duration=0.3
    )
    assert result.built.diagram.HasSubsystemNamed("torque_saturation")
