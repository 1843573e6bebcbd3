"""ObstacleSource: constant-velocity motion and appear/vanish time windows."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import ObstacleConfig
from oac_drake.systems.obstacle_geometry import PARKED
from oac_drake.systems.obstacle_source import ObstacleSource

SPECS = [
    ObstacleConfig(center=(0.5, 0.0, 0.5), radius=0.2, soi_radius=0.2),
    ObstacleConfig(center=(0.0, 0.4, 0.8), soi_radius=0.3, radius=0.1, velocity=(0.1, -0.2, 0.05)),
    ObstacleConfig(
        center=(-0.3, 0.2, 1.0),
        radius=0.15,
        soi_radius=0.15,
        velocity=(0.0, 0.0, -0.4),
        appear_time=1.0,
        vanish_time=3.0,
    ),
    ObstacleConfig(center=(0.2, -0.5, 0.3), radius=0.1, soi_radius=0.1, vanish_time=2.0),
]


def _port_value(source, time):
    context = source.CreateDefaultContext()
    context.SetTime(time)
    obstacles = source.get_obstacles_output_port().Eval(context)
    centers = np.asarray(source.get_centers_output_port().Eval(context))
    return obstacles, centers


@pytest.mark.parametrize("time", [0.0, 0.25, 1.0, 1.5, 2.0, 2.999, 3.0, 10.0])
def test_constant_velocity_and_time_windows(time):
    source = ObstacleSource(SPECS)
    assert source.num_obstacles == 4
    obstacles, centers = _port_value(source, time)
    assert isinstance(obstacles, ObstacleSet)

    expected_centers = np.array(
        [
            [0.5, 0.0, 0.5],
            np.array([0.0, 0.4, 0.8]) + np.array([0.1, -0.2, 0.05]) * time,
            np.array([-0.3, 0.2, 1.0]) + np.array([0.0, 0.0, -0.4]) * max(time - 1.0, 0.0),
            [0.2, -0.5, 0.3],
        ]
    )
    np.testing.assert_allclose(centers, expected_centers.ravel(), atol=1e-15)
    np.testing.assert_allclose(source.centers_at(time), expected_centers, atol=1e-15)

    present = [True, True, 1.0 <= time < 3.0, time < 2.0]
    np.testing.assert_array_equal(source.present_at(time), present)
    ids = [j for j in range(4) if present[j]]
    np.testing.assert_array_equal(obstacles.ids, ids)
    np.testing.assert_allclose(obstacles.centers, expected_centers[ids], atol=1e-15)
    all_velocities = np.array([s.velocity for s in SPECS], dtype=float)
    np.testing.assert_allclose(obstacles.velocities, all_velocities[ids])
    np.testing.assert_allclose(obstacles.soi_radii, [SPECS[j].soi_radius for j in ids])
    physical = [0.2, 0.1, 0.15, 0.1]
    np.testing.assert_allclose(obstacles.physical_radii, [physical[j] for j in ids])


def test_velocity_is_consistent_with_motion():
    source = ObstacleSource(SPECS)
    h = 1e-3
    for time in (0.3, 1.7, 2.5):
        obstacles = source.obstacles_at(time)
        rate = (source.centers_at(time + h) - source.centers_at(time - h)) / (2 * h)
        for row, j in enumerate(obstacles.ids):
            np.testing.assert_allclose(obstacles.velocities[row], rate[j], atol=1e-9)


def test_static_obstacles_are_constant():
    source = ObstacleSource([ObstacleConfig(center=(1, 2, 3), radius=0.5, soi_radius=0.5)])
    for time in (0.0, 5.0, 1e3):
        obstacles, centers = _port_value(source, time)
        np.testing.assert_array_equal(obstacles.centers, [[1, 2, 3]])
        np.testing.assert_array_equal(obstacles.velocities, np.zeros((1, 3)))
        np.testing.assert_array_equal(centers, [1, 2, 3])


def test_no_obstacles():
    source = ObstacleSource([])
    obstacles, centers = _port_value(source, 1.0)
    assert obstacles.count == 0
    assert centers.shape == (0,)


@pytest.mark.parametrize(("appear", "vanish"), [(1.0, 1.0), (2.0, 1.0), (0.0, 0.0), (0.0, -1.0)])
def test_vanish_not_after_appear_raises(appear, vanish):
    spec = ObstacleConfig(
        center=(0, 0, 1), radius=0.2, soi_radius=0.2, appear_time=appear, vanish_time=vanish
    )
    with pytest.raises(InvalidInputError, match="vanish_time"):
        ObstacleSource([SPECS[0], spec])


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        (ObstacleConfig(center=(0, 0, 1), radius=0.1, soi_radius=0.0), "soi_radius"),
        (ObstacleConfig(center=(0, 0, 1), radius=0.1, soi_radius=-0.2), "soi_radius"),
        (ObstacleConfig(center=(0, 0, 1), soi_radius=0.2, radius=-0.1), "radius"),
        (ObstacleConfig(center=(0, 0, 1), soi_radius=0.2, radius=0.3), "physical"),
        (ObstacleConfig(center=(0, np.nan, 1), radius=0.2, soi_radius=0.2), "center"),
        (ObstacleConfig(center=(0, 0), radius=0.2, soi_radius=0.2), "center"),
        (
            ObstacleConfig(center=(0, 0, 1), radius=0.2, soi_radius=0.2, velocity=(np.inf, 0, 0)),
            "velocity",
        ),
    ],
)
def test_invalid_specs_raise(spec, field):
    with pytest.raises(InvalidInputError, match=field):
        ObstacleSource([spec])


@pytest.mark.parametrize("velocity", [(0.0, 0.0, 0.0), (0.3, -0.2, 0.1)])
def test_drawn_poses_follow_the_obstacles(velocity):
    """SceneGraph sees every obstacle where the source puts it, static or moving.

    A new obstacle set on the port is drawn anew (the static-set memo).
    """
    from pydrake.geometry import SceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from oac_drake.systems.obstacle_geometry import ObstacleGeometry

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    specs = [
        ObstacleConfig(center=(0.5, 0.0, 0.5), radius=0.2, soi_radius=0.2, velocity=velocity),
        ObstacleConfig(center=(0.0, 0.4, 0.8), soi_radius=0.3, radius=0.1),
    ]
    source = builder.AddSystem(ObstacleSource(specs))
    geometry = builder.AddSystem(ObstacleGeometry(scene_graph, [0.2, 0.1], [0.2, 0.3]))
    builder.Connect(source.get_obstacles_output_port(), geometry.get_obstacles_input_port())
    builder.Connect(
        geometry.get_geometry_pose_output_port(),
        scene_graph.get_source_pose_port(geometry.source_id),
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    for t in (0.0, 0.5, 1.0):
        simulator.AdvanceTo(t)
        context = scene_graph.GetMyContextFromRoot(simulator.get_context())
        query = scene_graph.get_query_output_port().Eval(context)
        for frame, center in zip(geometry._frames, source.centers_at(t)):
            np.testing.assert_allclose(query.GetPoseInWorld(frame).translation(), center)
    # The same diagram fed a different set directly: drawn where that set says.
    context = geometry.CreateDefaultContext()
    port = geometry.get_obstacles_input_port()
    for shift in (0.0, 0.25):
        port.FixValue(context, ObstacleSet(np.array([[0.1, 0.2, 0.3 + shift]]), soi_radii=0.2))
        poses = geometry.get_geometry_pose_output_port().Eval(context)
        np.testing.assert_allclose(
            poses.value(geometry._frames[0]).translation(), [0.1, 0.2, 0.3 + shift]
        )
        # The obstacle the set leaves out is parked out of sight.
        np.testing.assert_array_equal(poses.value(geometry._frames[1]).translation(), PARKED)


def test_a_moving_source_places_every_covering_sphere_as_centers_at_does():
    """The always-present fast path gives centers_at's centres to the bit, a box's cover too."""
    specs = [
        ObstacleConfig(
            kind="box",
            center=(0.5, 0.1, 0.4),
            size=(0.2, 0.1, 0.3),
            soi_margin=0.05,
            velocity=(0.13, -0.07, 0.2),
        ),
        ObstacleConfig(center=(0.0, 0.4, 0.8), soi_radius=0.3, radius=0.1, velocity=(0, 0.1, 0)),
    ]
    source = ObstacleSource(specs)
    for t in (-1.0, 0.0, 0.37, 1.1, 2.9):
        expected = source.centers_at(t)[source._sphere_shape] + source.sphere_offsets
        np.testing.assert_array_equal(source.obstacles_at(t).centers, expected)


@pytest.mark.parametrize(
    ("spec", "per_step"),
    [
        (ObstacleConfig(center=(0.5, 0.0, 0.5), radius=0.2, soi_radius=0.2), False),
        (
            ObstacleConfig(
                center=(0.5, 0.0, 0.5), radius=0.2, soi_radius=0.2, velocity=(0.1, 0, 0)
            ),
            True,
        ),
        (
            ObstacleConfig(center=(0.5, 0.0, 0.5), radius=0.2, soi_radius=0.2, appear_time=0.05),
            True,
        ),
    ],
)
def test_unchanging_obstacles_are_computed_once_per_run(spec, per_step):
    """Obstacles that neither move nor come and go cost no callback per step.

    Any other set is computed anew at every step that asks for it.
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ZeroOrderHold

    class CountingSource(ObstacleSource):
        calls = 0

        def _calc_obstacles(self, context, output):
            CountingSource.calls += 1
            super()._calc_obstacles(context, output)

    builder = DiagramBuilder()
    source = builder.AddSystem(CountingSource([spec]))
    # A 1 ms sampler pulls the obstacles each step, as a controller would.
    sampler = builder.AddSystem(ZeroOrderHold(0.001, Value[object](source._initial)))
    builder.Connect(source.get_obstacles_output_port(), sampler.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.1)
    if per_step:
        assert CountingSource.calls >= 100
    else:
        assert CountingSource.calls == 1
    held = sampler.get_output_port().Eval(sampler.GetMyContextFromRoot(simulator.get_context()))
    # The hold shows the sample of the last step begun, at t = 0.099.
    np.testing.assert_allclose(held.centers, source.obstacles_at(0.099).centers, atol=1e-12)


_FIELDS = ("centers", "velocities", "soi_radii", "physical_radii", "ids", "shape_ids")


@pytest.mark.parametrize(
    "specs",
    [
        SPECS[:1],  # fixed, present all run
        SPECS[:2],  # one of them moving, present all run
        SPECS,  # some come and go
        [
            ObstacleConfig(
                kind="box",
                center=(0.3, 0.1, 0.6),
                size=[0.2, 0.1, 0.3],
                soi_margin=0.1,
                velocity=(0.2, 0.0, -0.1),
            )
        ],
    ],
    ids=["fixed", "moving", "windows", "moving-box"],
)
def test_obstacles_over_gives_each_time_what_obstacles_at_gives(specs):
    source = ObstacleSource(specs)
    times = np.concatenate(([0.0], np.arange(1, 3500) * 1e-3, [3.0, 4.5]))
    over = source.obstacles_over(times)
    assert len(over) == times.size
    for t, got in zip(times, over):
        expected = source.obstacles_at(float(t))
        for name in _FIELDS:
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name))
        assert got.grouped == expected.grouped and got.static == expected.static
        assert not got.centers.flags.writeable
    if len(specs) == 1 and not any(specs[0].velocity):
        assert all(s is source.obstacles_at(0.0) for s in over)  # one set, not one a sample


def test_moved_along_refuses_a_stack_of_the_wrong_shape_or_not_finite():
    obstacles = ObstacleSet([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]], soi_radii=0.1)
    with pytest.raises(InvalidInputError, match=r"shape \(T, 2, 3\)"):
        obstacles.moved_along(np.zeros((4, 3, 3)))
    stack = np.zeros((4, 2, 3))
    stack[2, 1, 0] = np.nan
    with pytest.raises(InvalidInputError, match="finite"):
        obstacles.moved_along(stack)
