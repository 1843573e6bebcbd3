"""SceneGraphObstacles covers SceneGraph geometry and follows it as it moves."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.obstacle_config import ObstacleConfig
from oac_drake.systems.obstacle_geometry import ObstacleGeometry
from oac_drake.systems.obstacle_source import ObstacleSource
from oac_drake.systems.scene_graph_obstacles import SceneGraphObstacles

PERIOD = 0.01
BOX = ObstacleConfig(
    center=[0.4, 0.0, 0.6],
    kind="box",
    size=[0.2, 0.1, 0.05],
    rpy=[0.3, -0.2, 0.7],
    velocity=[0.0, -0.3, 0.1],
    soi_margin=0.08,
)
CAPSULE = ObstacleConfig(
    center=[0.0, 0.5, 0.4], kind="capsule", size=[0.04, 0.2], rpy=[1.0, 0.0, 0.0], soi_margin=0.1
)


def _diagram(obstacles=(BOX, CAPSULE)):
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    source = builder.AddSystem(ObstacleSource(list(obstacles)))
    geometry = builder.AddSystem(
        ObstacleGeometry(
            scene_graph, obstacles=list(obstacles), sphere_offsets=source.sphere_offsets
        )
    )
    builder.Connect(source.get_obstacles_output_port(), geometry.get_obstacles_input_port())
    builder.Connect(
        geometry.get_geometry_pose_output_port(),
        scene_graph.get_source_pose_port(geometry.source_id),
    )
    scene = builder.AddSystem(
        SceneGraphObstacles(scene_graph, geometry.geometry_ids, PERIOD, [0.08, 0.1])
    )
    builder.Connect(scene_graph.get_query_output_port(), scene.get_query_object_input_port())
    return builder.Build(), source, scene


def test_a_moving_box_is_followed_with_its_velocity():
    diagram, source, scene = _diagram()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(0.3)
    obstacles = scene.get_obstacles_output_port().Eval(scene.GetMyContextFromRoot(context))
    # The output is the last update's: at most one period behind.
    updated = round(context.get_time() / PERIOD) * PERIOD
    truth = source.obstacles_at(updated)
    assert obstacles.count == truth.count
    for t in (updated, updated - PERIOD):
        if np.allclose(obstacles.centers, source.obstacles_at(t).centers, atol=1e-9):
            break
    else:
        pytest.fail("the covering spheres are not at the box's and capsule's pose")
    np.testing.assert_allclose(obstacles.physical_radii, truth.physical_radii, atol=1e-12)
    np.testing.assert_allclose(obstacles.soi_radii, truth.soi_radii, atol=1e-12)
    box = obstacles.shape_ids == 0
    np.testing.assert_allclose(
        obstacles.velocities[box], np.tile(BOX.velocity, (box.sum(), 1)), atol=1e-9
    )
    np.testing.assert_allclose(obstacles.velocities[~box], 0.0, atol=1e-9)
    assert set(np.unique(obstacles.shape_ids).tolist()) == {0, 1}


def test_a_period_that_is_not_positive_is_refused():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(InvalidInputError, match="period"):
        SceneGraphObstacles(scene_graph, [], 0.0)


def _stopping_box(stop: float, speed: float):
    """A box on its own frame moving along x at ``speed`` until ``stop``, then standing still."""
    from pydrake.common.value import Value
    from pydrake.geometry import (
        Box,
        FramePoseVector,
        GeometryFrame,
        GeometryInstance,
        ProximityProperties,
    )
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import LeafSystem

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    source_id = scene_graph.RegisterSource("mover")
    frame_id = scene_graph.RegisterFrame(source_id, GeometryFrame("box"))
    geometry_id = scene_graph.RegisterGeometry(
        source_id, frame_id, GeometryInstance(RigidTransform(), Box(0.1, 0.1, 0.1), "box")
    )
    scene_graph.AssignRole(source_id, geometry_id, ProximityProperties())

    class Mover(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareAbstractOutputPort("poses", lambda: Value(FramePoseVector()), self._calc)

        def _calc(self, context, output):
            poses = output.get_mutable_value()
            poses.clear()
            x = speed * min(context.get_time(), stop)
            poses.set_value(frame_id, RigidTransform([x, 0.0, 0.5]))

    mover = builder.AddSystem(Mover())
    builder.Connect(mover.get_output_port(), scene_graph.get_source_pose_port(source_id))
    scene = builder.AddSystem(SceneGraphObstacles(scene_graph, [geometry_id], PERIOD))
    builder.Connect(scene_graph.get_query_output_port(), scene.get_query_object_input_port())
    return builder.Build(), scene


def test_a_box_that_stops_has_no_velocity_and_one_set_while_it_stands():
    diagram, scene = _stopping_box(stop=0.05, speed=0.4)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = scene.get_obstacles_output_port()

    def current():
        return port.Eval(scene.GetMyContextFromRoot(context))

    simulator.AdvanceTo(0.035)
    moving = current()
    np.testing.assert_allclose(moving.velocities, np.tile([0.4, 0.0, 0.0], (moving.count, 1)))
    simulator.AdvanceTo(0.075)  # the first update after the stop: the last step's motion
    simulator.AdvanceTo(0.085)
    standing = current()
    np.testing.assert_array_equal(standing.velocities, 0.0)
    assert standing.static
    np.testing.assert_allclose(standing.centers.mean(axis=0), [0.02, 0.0, 0.5], atol=1e-12)
    simulator.AdvanceTo(0.2)
    assert current() is standing  # nothing moved: the set held is not made again
    # Another context of the same diagram starts from its own initial set.
    other = Simulator(diagram)
    other.AdvanceTo(0.035)
    again = port.Eval(scene.GetMyContextFromRoot(other.get_context()))
    np.testing.assert_array_equal(again.centers, moving.centers)
    np.testing.assert_array_equal(again.velocities, moving.velocities)


def test_an_obstacle_that_appears_or_vanishes_does_not_read_as_moving():
    """Absent, ObstacleGeometry parks it 100 m away: the jump back is no velocity."""
    import dataclasses

    still = dataclasses.replace(BOX, velocity=[0.0, 0.0, 0.0], appear_time=0.1, vanish_time=0.2)
    diagram, _, scene = _diagram((still, CAPSULE))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    fastest = 0.0
    for k in range(1, 31):
        simulator.AdvanceTo(k * PERIOD)
        obstacles = scene.get_obstacles_output_port().Eval(scene.GetMyContextFromRoot(context))
        fastest = max(fastest, float(np.abs(obstacles.velocities).max(initial=0.0)))
    assert fastest == 0.0


def test_every_obstacle_is_drawn_with_its_soi_and_only_drawn():
    """A shape's SOI is drawn as the shape grown by its soi_margin, for illustration only."""
    scene_graph = SceneGraph()
    sphere = ObstacleConfig(center=[0.0, 0.0, 1.0], radius=0.05, soi_radius=0.12)
    geometry = ObstacleGeometry(scene_graph, obstacles=[BOX, CAPSULE, sphere])
    inspector = scene_graph.model_inspector()
    drawn = {
        inspector.GetName(g): g
        for g in inspector.GetAllGeometryIds()
        if inspector.GetName(g).endswith("_soi")
    }
    assert sorted(drawn) == ["obstacle_0_soi", "obstacle_1_soi", "obstacle_2_soi"]
    box = inspector.GetShape(drawn["obstacle_0_soi"])
    np.testing.assert_allclose([box.width(), box.depth(), box.height()], [0.36, 0.26, 0.21])
    capsule = inspector.GetShape(drawn["obstacle_1_soi"])
    assert np.isclose(capsule.radius(), 0.14) and np.isclose(capsule.length(), 0.2)
    assert np.isclose(inspector.GetShape(drawn["obstacle_2_soi"]).radius(), 0.12)
    for g in drawn.values():
        assert inspector.GetProximityProperties(g) is None
        assert inspector.GetPerceptionProperties(g) is None
    assert len(geometry.geometry_ids) == 3  # the bodies, not their SOIs


@pytest.mark.parametrize("arm_first", [True, False])
def test_geometry_registered_after_the_obstacles_is_refused_at_their_first_pose(arm_first):
    """Obstacles built before the arm are refused at their first pose, not at a contact.

    Filtered only against the geometry there was, the ball would push on the
    arm's links: the plant stopped mid-run, naming a GeometryId it did not know.
    """
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph

    from oac_drake.model import add_arm

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    if arm_first:
        add_arm(plant, finalize=False)
        plant.Finalize()
    ball = ObstacleConfig(center=[0.3, 0.0, 0.6], radius=0.05, soi_radius=0.12)
    source = builder.AddSystem(ObstacleSource([ball]))
    geometry = builder.AddSystem(
        ObstacleGeometry(scene_graph, obstacles=[ball], sphere_offsets=source.sphere_offsets)
    )
    if not arm_first:
        add_arm(plant, finalize=False)
        plant.Finalize()
    builder.Connect(source.get_obstacles_output_port(), geometry.get_obstacles_input_port())
    diagram = builder.Build()
    context = geometry.GetMyContextFromRoot(diagram.CreateDefaultContext())
    port = geometry.get_geometry_pose_output_port()
    if arm_first:
        port.Eval(context)
    else:
        # Refused again at a retry, and on a context of its own.
        for where in (context, context, geometry.CreateDefaultContext()):
            with pytest.raises(
                InvalidInputError, match=r"after plant.Finalize\(\) and every other"
            ):
                port.Eval(where)


def test_a_margin_per_geometry_of_the_wrong_length_or_an_unknown_id_is_a_clear_error():
    scene_graph = SceneGraph()
    geometry = ObstacleGeometry(scene_graph, obstacles=[BOX, CAPSULE])
    ids = geometry.geometry_ids
    with pytest.raises(
        InvalidInputError, match=r"soi_margin takes one value, or one per geometry \(2\)"
    ):
        SceneGraphObstacles(scene_graph, ids, PERIOD, [0.1, 0.2, 0.3])
    other = ObstacleGeometry(SceneGraph(), obstacles=[BOX]).geometry_ids[0]
    with pytest.raises(InvalidInputError, match="not a geometry of this SceneGraph"):
        SceneGraphObstacles(scene_graph, [*ids, other], PERIOD)
    with pytest.raises(InvalidInputError, match="not a geometry of this SceneGraph"):
        SceneGraphObstacles(scene_graph, [7], PERIOD)


def test_one_id_or_an_id_twice_is_a_clear_error():
    scene_graph = SceneGraph()
    ids = ObstacleGeometry(scene_graph, obstacles=[BOX, CAPSULE]).geometry_ids
    with pytest.raises(InvalidInputError, match="takes a sequence of GeometryId"):
        SceneGraphObstacles(scene_graph, ids[0], PERIOD)
    with pytest.raises(InvalidInputError, match="more than once"):
        SceneGraphObstacles(scene_graph, [ids[0], ids[1], ids[0]], PERIOD)


def test_no_geometry_is_said(caplog):
    import logging

    with caplog.at_level(logging.WARNING):
        scene = SceneGraphObstacles(SceneGraph(), [], PERIOD)
    assert scene.num_spheres == 0
    assert any("over no geometry" in r.getMessage() for r in caplog.records)


def _arm_with_a_gripper_and_a_table():
    """The shipped arm with a gripper of its own model instance welded to its tip, and a table."""
    from pydrake.geometry import Box
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
    from pydrake.multibody.tree import SpatialInertia

    from oac_drake.model import add_arm, arm_kinematics

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    gripper = plant.AddRigidBody(
        "gripper",
        plant.AddModelInstance("gripper"),
        SpatialInertia.SolidBoxWithMass(0.3, 0.08, 0.08, 0.06),
    )
    plant.WeldFrames(plant.GetFrameByName("ee", instance), gripper.body_frame())
    plant.RegisterCollisionGeometry(
        gripper, RigidTransform(), Box(0.08, 0.08, 0.06), "gripper_box", CoulombFriction()
    )
    table = plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform([0.6, 0.0, 0.2]), Box(0.4, 0.6, 0.05), "table",
        CoulombFriction(),
    )  # fmt: skip
    plant.Finalize()
    return arm_kinematics(plant, instance), scene_graph, table


def test_a_gripper_welded_to_the_arm_is_the_arms_and_never_an_obstacle():
    from oac_drake.model import arm_geometry_ids
    from oac_drake.systems.scene_graph_obstacles import proximity_geometry_except

    arm, scene_graph, table = _arm_with_a_gripper_and_a_table()
    inspector = scene_graph.model_inspector()
    own = arm_geometry_ids(arm)
    assert "gripper::gripper_box" in {inspector.GetName(g) for g in own}
    assert proximity_geometry_except(scene_graph, own) == [table]
    every = proximity_geometry_except(scene_graph, [])
    with pytest.raises(InvalidInputError, match=r"the arm's own geometry .*gripper_box"):
        SceneGraphObstacles(scene_graph, every, PERIOD, arm=arm)
    assert SceneGraphObstacles(scene_graph, [table], PERIOD, arm=arm).num_spheres > 0


def test_geometry_posed_at_nan_is_named():
    from pydrake.geometry import Box, GeometryInstance, ProximityProperties
    from pydrake.math import RigidTransform

    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("user_world")
    gid = scene_graph.RegisterAnchoredGeometry(
        source, GeometryInstance(RigidTransform([np.nan, 0.3, 0.5]), Box(0.1, 0.1, 0.1), "nanbox")
    )
    scene_graph.AssignRole(source, gid, ProximityProperties())
    with pytest.raises(InvalidInputError, match="geometry 'nanbox' is posed .* non-finite"):
        SceneGraphObstacles(scene_graph, [gid], PERIOD)
