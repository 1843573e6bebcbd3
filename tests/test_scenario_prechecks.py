"""Scenarios checked before they run: fields set after construction, obstacles on the arm."""

import pytest

from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.errors import InvalidInputError, ScenarioError
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("duration", float("nan")),  # the simulator never ended
        ("initial_positions", [float("nan")] * 7),  # Drake stopped the process
        ("time_step", -0.001),
    ],
)
def test_a_field_set_after_construction_is_refused_before_the_run(name, value):
    scenario = load_scenario("elbow_sphere")
    setattr(scenario, name, value)
    with pytest.raises(ScenarioError, match=name):
        run_scenario(scenario, "adaptive", duration=0.01)
    with pytest.raises(ScenarioError, match=name):
        build_scenario_diagram(scenario, "adaptive")


def test_the_builder_refuses_what_is_not_a_scenario():
    with pytest.raises(InvalidInputError, match="must be a Scenario"):
        build_scenario_diagram({"name": "elbow_sphere"}, "adaptive")


@pytest.mark.parametrize(("center", "warned"), [((0.0, 0.0, 0.5), True), ((0.3, 0.2, 0.75), False)])
def test_an_obstacle_on_a_link_at_the_start_is_warned_of(caplog, center, warned):
    """Measured to the link's collision geometry: the shipped arm's rows are on its centre lines."""
    from oac_drake.scenarios.scenario import ObstacleConfig

    obstacle = ObstacleConfig(center=center, radius=0.05, soi_radius=0.17)
    scenario = load_scenario("elbow_sphere").replace(obstacles=[obstacle])
    with caplog.at_level("WARNING", logger="oac_drake.diagrams.scenario_warnings"):
        build_scenario_diagram(scenario, "none")
    said = [r.getMessage() for r in caplog.records if "at the start" in r.getMessage()]
    assert bool(said) is warned
    if warned:  # the upper arm, 41 mm deep (the link's 0.07 m capsule, not its centre line)
        assert "link2" in said[0] and "41.0 mm" in said[0]


@pytest.mark.parametrize("trial", [71, 127])
def test_a_start_inside_soi_trial_starts_clear_of_every_link(caplog, trial):
    """Its obstacle is drawn beside one link; across a bent joint it overlapped the next (48 mm)."""
    from oac_drake.analysis.sweep import FAULTS, random_scenario

    assert FAULTS[trial % len(FAULTS)] == "start_inside_soi"
    with caplog.at_level("WARNING", logger="oac_drake.diagrams.scenario_warnings"):
        build_scenario_diagram(random_scenario(trial, 1, "start_inside_soi"), "none")
    assert not [r for r in caplog.records if "at the start" in r.getMessage()]


@pytest.mark.parametrize(("offset", "depth"), [(0.04, "20.8 mm"), (0.08, None)])
def test_a_box_on_a_link_at_the_start_is_measured_as_the_box(caplog, offset, depth):
    """Its own geometry, not its covering spheres (which stand out by the cover margin)."""
    from pydrake.multibody.plant import MultibodyPlant

    from oac_drake.model.arm import add_arm
    from oac_drake.scenarios.scenario import ObstacleConfig

    scenario = load_scenario("elbow_sphere")
    _, arm = add_arm(MultibodyPlant(0.001))
    wrist = arm.chain_points_at(scenario.initial_positions)[0][6]
    box = ObstacleConfig(
        center=(wrist + [offset + 0.02, 0.0, 0.0]).tolist(),
        kind="box",
        size=[0.04, 0.3, 0.3],
        soi_margin=0.05,
    )
    with caplog.at_level("WARNING", logger="oac_drake.diagrams.scenario_warnings"):
        build_scenario_diagram(scenario.replace(obstacles=[box]), "none")
    said = [r.getMessage() for r in caplog.records if "at the start" in r.getMessage()]
    if depth is None:
        assert not said
    else:
        assert len(said) == 1 and "link7" in said[0] and depth in said[0]


def test_a_mutated_obstacle_is_checked_again():
    scenario = load_scenario("elbow_sphere")
    scenario.obstacles[0].kind = "pyramid"
    with pytest.raises(ScenarioError, match="pyramid"):
        run_scenario(scenario, "adaptive", duration=0.01)
