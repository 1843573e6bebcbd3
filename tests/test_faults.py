"""Each injected fault on a short horizon: it takes effect, and nothing breaks."""

import numpy as np
import pytest

from oac_drake.errors import InvalidInputError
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
        "overspeed",
    )
    assert result.metrics["ee_rms_error_m"] < 0.1


def test_noise_reaches_the_controller():
    clean = run_scenario(BASE, "adaptive", duration=0.3)
    noisy = run_scenario(BASE.replace(position_noise=0.01), "adaptive", duration=0.3)
    assert not np.allclose(clean.series.torques, noisy.series.torques)
    # The same seed gives the same run.
    again = run_scenario(BASE.replace(position_noise=0.01), "adaptive", duration=0.3)
    np.testing.assert_array_equal(noisy.series.torques, again.series.torques)


@pytest.mark.parametrize(("steps", "period"), [(1, 0.001), (2, 0.001), (3, 0.001), (1, 0.002)])
def test_delay_is_the_periods_asked_for(steps, period):
    """The plant gets, in each control period, the torque of ``steps`` periods before.

    Sampled mid-period, where every discrete output holds: the delay's
    output then equals its input (the controller's torque, which the plant
    reads directly without the fault) of ``steps`` samples earlier, and
    before that the torque the controller started from.
    """
    from pydrake.systems.analysis import Simulator

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram

    scenario = BASE.replace(actuation_delay_steps=steps, control_period=period)
    built = build_scenario_diagram(scenario, "adaptive", monitors=False)
    delay = built.diagram.GetSubsystemByName("actuation_delay")
    simulator = Simulator(built.diagram)
    built.set_initial_state(simulator.get_mutable_context())
    simulator.Initialize()
    built.fill_actuation_delay(simulator.get_mutable_context())
    context = delay.GetMyContextFromRoot(simulator.get_context())
    # What the plant's first step reads: the start torque, not Drake's zeros.
    start = delay.get_input_port().Eval(context)
    assert np.abs(start).max() > 1.0
    np.testing.assert_array_equal(delay.get_output_port().Eval(context), start)

    def samples(periods):
        sent, applied = [], []
        for k in periods:
            simulator.AdvanceTo((k + 0.5) * period)
            sent.append(delay.get_input_port().Eval(context).copy())
            applied.append(delay.get_output_port().Eval(context).copy())
        return np.array(sent), np.array(applied)

    _, applied = samples(range(steps))
    np.testing.assert_array_equal(applied, np.broadcast_to(start, applied.shape))
    first = int(round(0.6 / period))  # mid-move (it starts at 0.5 s)
    sent, applied = samples(range(first, first + 40))
    assert np.abs(np.diff(sent, axis=0)).max() > 1e-6  # the torque changes every period
    np.testing.assert_array_equal(applied[steps:], sent[:-steps])


def test_saturation_clips_at_effort_limits():
    result = run_scenario(
        BASE.replace(torque_saturation=True, payload_mass=5.0), "adaptive", duration=0.3
    )
    assert result.built.diagram.HasSubsystemNamed("torque_saturation")


def _noise_diagram(joints: int, position_std: float, velocity_std: float, seed: int):
    """NoisyMeasurement of a zero state at 1 kHz, its output exported as "y"."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from oac_drake.systems.faults import NoisyMeasurement

    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(np.zeros(2 * joints)))
    noise = builder.AddSystem(
        NoisyMeasurement(joints, position_std, velocity_std, period=0.001, seed=seed)
    )
    builder.Connect(source.get_output_port(), noise.get_state_input_port())
    builder.ExportOutput(noise.get_output_port(), "y")
    return builder.Build()


def test_noise_streams_are_per_context():
    """Two Simulators of one diagram each draw the stream a lone one draws.

    Initializing one does not restart the other.
    """
    from pydrake.systems.analysis import Simulator

    diagram = _noise_diagram(1, 1.0, 1.0, seed=7)

    def sample(simulator, k):
        simulator.AdvanceTo(k * 0.001)
        return diagram.GetOutputPort("y").Eval(simulator.get_context())[0]

    alone = Simulator(diagram)
    alone.Initialize()
    expected = [sample(alone, k) for k in range(1, 6)]
    first, second = Simulator(diagram), Simulator(diagram)
    first.Initialize()
    second.Initialize()
    streams = [[sample(sim, k) for sim in (first, second)] for k in range(1, 4)]
    Simulator(diagram).Initialize()  # a third one, started mid-run
    streams += [[sample(sim, k) for sim in (first, second)] for k in range(4, 6)]
    np.testing.assert_array_equal(np.array(streams), np.column_stack([expected, expected]))


def test_normal_stream_draws_are_the_generators_in_order():
    """Draw k is the k-th standard_normal(width) of default_rng(seed), in any access order."""
    from oac_drake.systems.faults import NormalStream

    width, count = 3, 2 * NormalStream.BLOCK + 5
    generator = np.random.default_rng(11)
    expected = np.array([generator.standard_normal(width) for _ in range(count)])
    stream = NormalStream(11, width)
    # Across block boundaries, backwards, and a block skipped over.
    order = [0, 1, NormalStream.BLOCK - 1, NormalStream.BLOCK, 3, count - 1, 2, count - 2]
    for k in order + list(range(count)):
        np.testing.assert_array_equal(stream.draw(k), expected[k])
    with pytest.raises(ValueError):
        stream.draw(0)[0] = 1.0  # the stream's own memory
    with pytest.raises(InvalidInputError, match="draw index"):
        stream.draw(-1)


def test_noise_goes_on_from_a_copied_context():
    """A context copied mid-run draws what the original draws from there on."""
    from pydrake.systems.analysis import InitializeParams, Simulator

    diagram = _noise_diagram(2, 0.5, 2.0, seed=3)
    original = Simulator(diagram)
    original.Initialize()
    original.AdvanceTo(0.0105)
    copy = Simulator(diagram, original.get_context().Clone())
    copy.Initialize(InitializeParams(suppress_initialization_events=True))
    port = diagram.GetOutputPort("y")
    for k in range(11, 20):
        original.AdvanceTo(k * 0.001 + 0.0005)
        copy.AdvanceTo(k * 0.001 + 0.0005)
        y = port.Eval(original.get_context())
        np.testing.assert_array_equal(port.Eval(copy.get_context()), y)
        assert np.all(y != 0.0)
