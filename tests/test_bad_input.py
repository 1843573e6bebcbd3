"""Bad scenarios are refused before simulating, naming the field and the value."""

import numpy as np
import pytest

from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.errors import InvalidModelError, ScenarioError
from oac_drake.scenarios.scenario import ObstacleConfig, load_scenario, scenario_from_dict

BASE = load_scenario("elbow_sphere")


def test_waypoint_out_of_reach():
    with pytest.raises(ScenarioError, match=r"waypoints\[0\].*reaches 0\.946"):
        build_scenario_diagram(BASE.replace(waypoints=[[1.4, 0.0, 0.6]]), "adaptive")


def test_obstacle_overlapping_the_base():
    obstacle = ObstacleConfig(center=[0.12, 0.0, 0.08], radius=0.05, soi_radius=0.1)
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.center.*base"):
        build_scenario_diagram(BASE.replace(obstacles=[obstacle]), "adaptive")


def test_missing_model_file_names_its_path(tmp_path):
    missing = tmp_path / "nowhere.urdf"
    with pytest.raises(InvalidModelError, match="nowhere.urdf"):
        build_scenario_diagram(BASE.replace(arm_model=str(missing)), "adaptive")


def test_model_that_is_not_a_chain_names_its_path(tmp_path):
    path = tmp_path / "branch.urdf"
    link = '<link name="{0}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'  # noqa: E501
    joint = '<joint name="{0}" type="revolute"><parent link="base"/><child link="{1}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'  # noqa: E501
    path.write_text(
        '<robot name="branch">'
        + link.format("base")
        + link.format("a")
        + link.format("ee")
        + joint.format("j1", "a")
        + joint.format("j2", "ee")
        + "</robot>"
    )
    with pytest.raises(InvalidModelError, match="branch.urdf"):
        build_scenario_diagram(BASE.replace(arm_model=str(path), initial_positions=[0, 0]), "none")


@pytest.mark.parametrize(
    "field, value, allowed",
    [
        ("position_noise", -1.0, ">= 0"),
        ("actuation_delay_steps", 1.5, "integer"),
        ("torque_saturation", "yes", "true or false"),
        ("payload_mass", -2.0, ">= 0"),
        ("start_delay", "soon", "number"),
    ],
)
def test_fault_fields_are_checked(field, value, allowed):
    data = dict(BASE.to_dict(), **{field: value})
    with pytest.raises(ScenarioError, match=field) as raised:
        scenario_from_dict(data)
    assert allowed in str(raised.value)
    assert repr(value) in str(raised.value) or str(value) in str(raised.value)


# ---------------------------------------------------------------------------
# Silent wrong answers


def test_metrics_do_not_depend_on_the_control_period():
    from oac_drake.simulation import run_scenario

    result = run_scenario(BASE.replace(control_period=0.02, duration=0.3), "adaptive")
    assert result.series.times.size == 301  # sampled at the plant's 1 ms step
    # while the torque changes only at the controller's 20 ms updates
    changes = np.count_nonzero(np.any(np.diff(result.series.torques, axis=0) != 0.0, axis=1))
    assert 10 <= changes <= 16


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"control_period": 1.0, "duration": 0.3}, "control_period"),
        ({"control_period": 0.2}, "control_period"),
        ({"control_period": 0.05, "duration": 0.03}, "control_period"),
        ({"time_step": 1e300}, "time_step"),
        ({"control_period": 1e-9}, "steps"),
        ({"control_period": 0.0005}, r"'control_period' \(0.0005 s\) is shorter than 'time_step'"),
        ({"time_step": 0.002}, r"'control_period' \(0.001 s\) is shorter than 'time_step'"),
    ],
)
def test_periods_that_do_not_fit_the_run_are_refused(changes, field):
    with pytest.raises(ScenarioError, match=field):
        BASE.replace(**changes)


def test_a_duration_override_shorter_than_the_control_period_is_refused():
    from oac_drake.simulation import run_scenario

    with pytest.raises(ScenarioError, match="control_period"):
        run_scenario(BASE.replace(control_period=0.1), "none", duration=0.05)


def test_obstacles_far_from_the_arm_are_checked_and_measured():
    from oac_drake.simulation import run_scenario

    swallowing = ObstacleConfig(center=[12.0, 0.0, 0.5], radius=12.3, soi_radius=12.3)
    with pytest.raises(ScenarioError, match="base"):
        build_scenario_diagram(BASE.replace(obstacles=[swallowing]), "none")
    far = ObstacleConfig(center=[12.0, 0.0, 0.5], radius=11.0, soi_radius=11.0)
    metrics = run_scenario(BASE.replace(obstacles=[far]), "none", duration=0.02).metrics
    assert metrics["min_clearance_m"] == pytest.approx(0.32, abs=0.05)


# ---------------------------------------------------------------------------
# Scenario files


def _write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


BILLION_LAUGHS = "\n".join(
    ["a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    + [
        f"{chr(98 + i)}: &{chr(98 + i)} " + str([f"*{chr(97 + i)}"] * 9).replace("'", "")
        for i in range(8)
    ]
    + ["name: *i"]
)


@pytest.mark.parametrize(
    "text, message",
    [
        (BILLION_LAUGHS, "expands"),
        ("a: " + "[" * 5000 + "]" * 5000, "nested"),
        (b"name: \xff\xfe\n", "UTF-8"),
        ("name: x\nname: y\n", "duplicate key 'name'"),
        ("- 1\n- 2\n", "mapping"),
        ("{1: 2, [a]: b}", "YAML"),
    ],
)
def test_malformed_files_are_one_bounded_error(tmp_path, text, message):
    with pytest.raises(ScenarioError, match=message) as raised:
        load_scenario(_write(tmp_path, text))
    assert len(str(raised.value)) < 400


def test_error_messages_quote_a_bounded_excerpt():
    data = dict(BASE.to_dict(), duration="x" * 100_000)
    with pytest.raises(ScenarioError, match="duration") as raised:
        scenario_from_dict(data)
    assert len(str(raised.value)) < 200


def test_a_long_name_is_refused():
    with pytest.raises(ScenarioError, match="name"):
        BASE.replace(name="n" * 5000)


def test_a_file_name_too_long_is_not_found():
    with pytest.raises(ScenarioError, match="no scenario file"):
        load_scenario("x" * 5000 + ".yaml")


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"control_period": True}, "control_period"),
        ({"duration": "4"}, "duration"),
        (
            {"obstacles": [{"center": [0.3, 0.2, 0.75], "radius": "big", "soi_radius": 0.2}]},
            "radius",
        ),
        ({"obstacles": [42]}, "obstacles"),
        ({"obstacles": "none"}, "obstacles"),
        ({"payload_mass": 1e300}, "payload_mass"),
        ({"noise_seed": 2**70}, "noise_seed"),
        ({"durations": [1e300]}, "durations"),
        ({"initial_positions": [float("nan")] * 7}, "initial_positions"),
    ],
)
def test_replace_checks_types_and_ranges(changes, field):
    with pytest.raises(ScenarioError, match=field):
        BASE.replace(**changes)


def test_replace_accepts_an_obstacle_mapping():
    scenario = BASE.replace(
        obstacles=[{"center": [0.3, 0.2, 0.75], "radius": 0.05, "soi_radius": 0.1}]
    )
    assert isinstance(scenario.obstacles[0], ObstacleConfig)


def test_too_many_obstacles_are_refused():
    from oac_drake.scenarios.scenario import MAX_OBSTACLES

    many = [ObstacleConfig(center=[2.0, 0.0, 0.5], radius=0.01, soi_radius=0.02)] * (
        MAX_OBSTACLES + 1
    )
    with pytest.raises(ScenarioError, match="obstacles"):
        BASE.replace(obstacles=many)


# ---------------------------------------------------------------------------
# Drake's errors


def test_a_massless_model_is_an_invalid_model_error(tmp_path):
    import re

    from oac_drake.errors import InvalidModelError
    from oac_drake.model.arm import default_arm_path
    from oac_drake.simulation import run_scenario

    text = default_arm_path().read_text()
    text = re.sub(r'<mass value="[^"]*"/>', '<mass value="0"/>', text)
    text = re.sub(r'(i[xyz]{2})="[^"]*"', r'\1="0"', text)
    path = tmp_path / "massless.urdf"
    path.write_text(text)
    with pytest.raises(InvalidModelError, match="positive-definite"):
        run_scenario(BASE.replace(arm_model=str(path)), "none", duration=0.01)


def test_log_period_is_checked():
    from oac_drake.errors import InvalidInputError
    from oac_drake.simulation import run_scenario

    for bad in (-1, 0.0, float("nan"), True, 10.0):
        with pytest.raises(InvalidInputError, match="log_period"):
            run_scenario(BASE, "none", duration=0.01, log_period=bad)


# ---------------------------------------------------------------------------
# The command line: one line on stderr, exit 2, before any work


def _cli_error(argv, capsys, *words):
    from oac_drake.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("oac-drake: error:")
    assert len(err) < 400
    for word in words:
        assert word in err
    return err


SIM = ["simulate", "--scenario", "elbow_sphere", "--duration", "0.01"]


@pytest.mark.parametrize(
    "argv, words",
    [
        ([*SIM, "--json", "/proc/x.json"], ["--json", "/proc/x.json"]),
        ([*SIM, "--json", "{dir}"], ["--json", "folder"]),
        ([*SIM, "--json", "{file}/m.json"], ["--json"]),
        ([*SIM, "--html", "/proc/x.html"], ["--html"]),
        (["compare", "--out", "{file}", "--scenarios", "elbow_sphere"], ["--out", "file"]),
        (["sweep", "--out", "{file}", "--trials", "1"], ["--out"]),
        (["bench", "--out", "{dir}"], ["--out", "folder"]),
        (["compare", "--scenarios", "", "--out", "{dir}"], ["--scenarios", "nothing"]),
        (["compare", "--controllers", "", "--out", "{dir}"], ["--controllers", "nothing"]),
        (["compare", "--controllers", "adaptive", "adaptive"], ["--controllers", "adaptive"]),
        (["compare", "--scenarios", "x" * 5000 + ".yaml"], ["no scenario file", "..."]),
        (["sweep", "--seed", "-1", "--out", "{dir}"], ["seed", "-1", ">= 0"]),
        (["sweep", "--trials", "1000000", "--out", "{dir}"], ["trials", "1000000"]),
        ([*SIM, "--payload", "1e300"], ["payload_mass", "1e+300"]),
        ([*SIM, "--duration", "nan"], ["duration", "nan"]),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, capsys, argv, words):
    (tmp_path / "file").write_text("")
    argv = [a.format(dir=tmp_path, file=tmp_path / "file") for a in argv]
    _cli_error(argv, capsys, *words)
    assert not (tmp_path / "file").is_dir()


def test_compare_refuses_names_that_collide_as_file_names(tmp_path):
    import yaml

    from oac_drake.analysis.compare import compare
    from oac_drake.errors import InvalidInputError

    paths = []
    for name in ("arm α", "arm β"):
        path = tmp_path / f"{len(paths)}.yaml"
        path.write_text(yaml.safe_dump(dict(BASE.to_dict(), name=name)))
        paths.append(str(path))
    with pytest.raises(InvalidInputError, match="same file names"):
        compare(paths, ["none"], tmp_path / "out", workers=1, duration=0.01, progress=False)


def test_a_bug_of_ours_keeps_its_traceback(monkeypatch):
    from oac_drake import cli

    def broken(args):
        raise KeyError("ours")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser._subparsers._group_actions[0].choices["scenarios"].set_defaults(run=broken)
    with pytest.raises(KeyError):
        cli.main(["scenarios"])


def test_a_drake_assertion_is_exit_1_with_a_traceback(monkeypatch, capsys):
    from oac_drake import cli

    def asserting(args):
        raise SystemExit("Failure at drake/x.cc:1 in F(): condition 'y' failed.")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser._subparsers._group_actions[0].choices["scenarios"].set_defaults(run=asserting)
    assert cli.main(["scenarios"]) == 1
    assert "Traceback" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# Python API


def _obstacles():
    from oac_drake.core.obstacles import ObstacleSet

    return ObstacleSet(np.zeros((3, 3)), soi_radii=0.1)


def test_moved_takes_a_list_of_centres():
    moved = _obstacles().moved([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    assert moved.centers[2, 0] == 3.0


@pytest.mark.parametrize(
    "keep, rows",
    [(np.array([0, 3]), 2), (np.array([-1]), 1), (np.array([True, False]), 1), ([0.5], 1)],
)
def test_moved_checks_keep(keep, rows):
    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="keep"):
        _obstacles().moved(np.zeros((rows, 3)), keep)


@pytest.mark.parametrize(
    "g, alpha, lengths, max_rows, message",
    [
        (np.zeros((2, 1)), np.zeros((2, 1)), np.ones(2), 2.7, "max_rows"),
        (np.zeros((2, 1)), np.zeros((2, 1)), np.ones(2), True, "max_rows"),
        ([[-1.0]], np.zeros((1, 1)), np.ones(1), 2, "g must be"),
        (np.array([-1.0, -1.0]), np.zeros((1, 2)), np.ones(1), 2, "g must be"),
        (np.zeros((2, 1)), np.zeros((1, 1)), np.ones(2), 2, "alpha"),
        (np.zeros((2, 1)), np.zeros((2, 1)), np.ones(3), 2, "lengths"),
    ],
)
def test_select_active_checks_its_arguments(g, alpha, lengths, max_rows, message):
    from oac_drake.core.active_set import select_active
    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=message):
        select_active(g, alpha, lengths, max_rows)


def test_a_nan_distance_is_active_not_clear():
    from oac_drake.core.active_set import select_active

    chosen = select_active(np.array([[np.nan], [1.0]]), np.zeros((2, 1)), np.ones(2), 4)
    assert chosen.count == 1 and chosen.links.tolist() == [0]


def test_point_jacobians_checks_the_link():
    from oac_drake.core.jacobians import point_jacobians
    from oac_drake.errors import InvalidInputError

    axes = np.tile([0.0, 0.0, 1.0], (3, 1))
    with pytest.raises(InvalidInputError, match="links"):
        point_jacobians(np.zeros((1, 3)), np.array([3]), np.zeros((3, 3)), axes)


def test_constraint_system_max_rows_must_be_an_integer():
    from oac_drake.errors import InvalidInputError
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

    arm = build_scenario_diagram(BASE, "none", monitors=False).arm
    with pytest.raises(InvalidInputError, match="max_rows"):
        ObstacleConstraintSystem(arm, max_rows=2.7)


def test_constraint_system_refuses_a_foreign_obstacles_value():
    from pydrake.common.value import Value

    from oac_drake.errors import InvalidInputError
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

    arm = build_scenario_diagram(BASE, "none", monitors=False).arm
    system = ObstacleConstraintSystem(arm)
    context = system.CreateDefaultContext()
    system.get_state_input_port().FixValue(context, np.zeros(14))
    system.get_obstacles_input_port().FixValue(context, Value[object]([1, 2]))
    with pytest.raises(InvalidInputError, match="ObstacleSet"):
        system.get_constraint_values_output_port().Eval(context)


@pytest.mark.parametrize("durations, t", [([1e300], 1.0), ([1.0], float("nan")), ([1e9, 1e9], 1.0)])
def test_minimum_jerk_path_refuses_huge_and_nan_times(durations, t):
    from oac_drake.core.min_jerk import MinimumJerkPath
    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError):
        path = MinimumJerkPath(np.zeros((len(durations) + 1, 3)), durations)
        path.evaluate(t)
    with pytest.raises(InvalidInputError):
        MinimumJerkPath(np.zeros((len(durations) + 1, 3)), durations).stacked(t)
