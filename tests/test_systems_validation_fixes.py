"""Bad arguments to the systems and their configs are refused with InvalidInputError."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError
from oac_drake.model import add_arm
from oac_drake.systems.adaptive_config import AdaptiveControllerConfig
from oac_drake.systems.adaptive_controller import AdaptiveController
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.khatib_config import KhatibControllerConfig
from oac_drake.systems.khatib_controller import KhatibController
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.point_cloud_obstacles import PointCloudObstacles, PointCloudSettings
from oac_drake.systems.potential_config import PotentialControllerConfig
from oac_drake.systems.potential_controller import PotentialController
from oac_drake.systems.qp_config import QpControllerConfig
from oac_drake.systems.qp_controller import QpController
from oac_drake.systems.trajectory_source import MinimumJerkTrajectorySource


@pytest.fixture(scope="module")
def arm():
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant)
    return arm


# ---------------------------------------------------------------------------
# ObstacleGeometry


def test_obstacle_geometry_takes_numpy_radii():
    geometry = ObstacleGeometry(SceneGraph(), np.array([0.05, 0.04]), np.array([0.15, 0.2]))
    assert len(geometry.geometry_ids) == 2


def test_obstacle_geometry_refuses_radii_of_different_lengths():
    with pytest.raises(InvalidInputError, match="2 physical and 1 SOI radii"):
        ObstacleGeometry(SceneGraph(), [0.05, 0.06], [0.15])


def test_obstacle_geometry_refuses_a_negative_radius():
    # Drake's Sphere would abort the process.
    with pytest.raises(InvalidInputError, match="physical_radii must be > 0"):
        ObstacleGeometry(SceneGraph(), [-0.05], [0.15])


def test_two_obstacle_groups_share_one_scene_graph():
    scene_graph = SceneGraph()
    first = ObstacleGeometry(scene_graph, [0.05], [0.15])
    second = ObstacleGeometry(scene_graph, [0.05], [0.15])
    named = ObstacleGeometry(scene_graph, [0.05], [0.15], source_name="shelf")
    inspector = scene_graph.model_inspector()
    names = [inspector.GetName(g.source_id) for g in (first, second, named)]
    assert names == ["obstacles", "obstacles_2", "shelf"]


def test_a_source_name_already_registered_is_refused():
    scene_graph = SceneGraph()
    ObstacleGeometry(scene_graph, [0.05], [0.15])
    with pytest.raises(InvalidInputError, match="source_name must be a name not yet registered"):
        ObstacleGeometry(scene_graph, [0.05], [0.15], source_name="obstacles")


# ---------------------------------------------------------------------------
# MinimumJerkTrajectorySource


@pytest.mark.parametrize(
    ("arguments", "match"),
    [
        (([[0, 0], [0, 2]], [1]), r"positions must be \(w, 3\) waypoints"),
        (([[0, 0, 0], [0, 2, np.nan]], [1]), "waypoints must be finite"),
        (([[0, 0, 0], [0, 2, 0]], [1, 2]), "segment durations must have shape 1"),
        (([[0, 0, 0], [0, 2, 0]], [0.0]), "segment durations must be > 0"),
    ],
)
def test_the_trajectory_source_checks_positions_and_durations(arguments, match):
    with pytest.raises(InvalidInputError, match=match):
        MinimumJerkTrajectorySource(*arguments)


def test_the_trajectory_source_checks_orientations():
    positions = [[0, 0, 0], [0, 0.2, 0]]
    with pytest.raises(InvalidInputError, match="orientations .* must have shape 2x3"):
        MinimumJerkTrajectorySource(positions, [1], orientations=[[0, 0, 0]])
    with pytest.raises(InvalidInputError, match="orientations .* must be finite"):
        MinimumJerkTrajectorySource(positions, [1], orientations=[[0, 0, 0], [0, 0, np.inf]])


# ---------------------------------------------------------------------------
# ClearanceMonitor


@pytest.mark.parametrize("count", [-1, 2.5, True])
def test_the_clearance_monitor_refuses_a_bad_obstacle_count(count):
    with pytest.raises(InvalidInputError, match="num_obstacles must be an integer >= 0"):
        ClearanceMonitor([], count)


def test_the_clearance_monitor_refuses_geometry_ids_of_another_count():
    with pytest.raises(InvalidInputError, match="one entry per obstacle"):
        ClearanceMonitor([], 2, obstacle_geometry_ids=[None])


def test_the_clearance_monitor_refuses_a_shape_id_beyond_its_count():
    monitor = ClearanceMonitor([], 2)
    context = monitor.CreateDefaultContext()
    scene_graph = SceneGraph()
    query = scene_graph.get_query_output_port().Eval(scene_graph.CreateDefaultContext())
    monitor.get_query_object_input_port().FixValue(context, query)
    obstacles = ObstacleSet(np.zeros((2, 3)), soi_radii=0.1, shape_ids=[0, 7])
    monitor.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
    with pytest.raises(InvalidInputError, match=r"shape id 7.*num_obstacles = 2"):
        monitor.get_clearance_output_port().Eval(context)


# ---------------------------------------------------------------------------
# Controller configs


@pytest.mark.parametrize(
    "config", [AdaptiveControllerConfig, KhatibControllerConfig, PotentialControllerConfig]
)
def test_a_bool_is_not_a_period(config):
    with pytest.raises(InvalidInputError, match="period must be None .* got True"):
        config(period=True)


@pytest.mark.parametrize("period", [float("nan"), -1, 0.0, "0.001", True])
def test_the_qp_config_checks_its_period_when_made(period):
    with pytest.raises(InvalidInputError, match="period must be None"):
        QpControllerConfig(period=period)


def test_the_qp_config_still_takes_no_period():
    assert QpControllerConfig(period=None).period is None


@pytest.mark.parametrize(
    ("field", "value"),
    [("hold_kp", "1"), ("hold_kd", True), ("hold_ki", -1.0), ("hold_kp", (1.0, "2"))],
)
def test_hold_gains_must_be_numbers(field, value):
    with pytest.raises(InvalidInputError, match=f"{field} must be a finite number >= 0"):
        AdaptiveControllerConfig(**{field: value})


def test_hold_gains_may_be_per_joint():
    assert AdaptiveControllerConfig(hold_kp=(1.0,) * 7, hold_kd=np.ones(7), hold_ki=0).hold_ki == 0


@pytest.mark.parametrize(
    ("controller", "expected"),
    [
        (AdaptiveController, "AdaptiveControllerConfig"),
        (QpController, "QpControllerConfig"),
        (KhatibController, "KhatibControllerConfig"),
        (PotentialController, "PotentialControllerConfig"),
    ],
)
def test_a_controller_refuses_a_dict_for_its_config(arm, controller, expected):
    with pytest.raises(InvalidInputError, match=f"instance of {expected}; got dict"):
        controller(arm, {"period": 0.001})


def test_a_controller_refuses_another_controllers_config(arm):
    with pytest.raises(
        InvalidInputError, match="instance of AdaptiveControllerConfig; got QpControllerConfig"
    ):
        AdaptiveController(arm, QpControllerConfig())


# ---------------------------------------------------------------------------
# PointCloudSettings


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"workspace_min": (0, 0)}, "workspace_min must have shape 3"),
        ({"workspace_max": (1, 1, float("nan"))}, "workspace_max must be finite"),
        ({"max_points": 2.5}, r"max_points must be an integer in \[1, 8191\]"),
        ({"cluster_velocity": "yes"}, "cluster_velocity must be True or False"),
        ({"predict": 1}, "predict must be True or False"),
        ({"rate": "30"}, r"rate must be in \[0.1, 1000\]"),
        ({"voxel_size": True}, "voxel_size must be in"),
    ],
)
def test_point_cloud_settings_of_the_wrong_type_are_refused(arm, settings, match):
    with pytest.raises(InvalidInputError, match=match):
        PointCloudObstacles(arm, [], PointCloudSettings(**settings))
