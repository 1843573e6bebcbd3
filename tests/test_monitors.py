"""What measures a run: the monitors' bounded queries and the SOI replay, against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, QueryObject
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.model.arm import add_arm, arm_kinematics
from oac_drake.model.self_pairs import self_collision_geometry_pairs
from oac_drake.systems.clearance_monitor import ClearanceMonitor
from oac_drake.systems.self_clearance_monitor import SelfClearanceMonitor


def _scene(self_pairs=None, filtered: int = 0):
    """Plant, SceneGraph and both monitors; the first ``filtered`` pairs hidden by a filter."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    arm = arm_kinematics(plant, instance)
    pairs = self_collision_geometry_pairs(arm) if self_pairs is None else self_pairs(arm)
    for a, b in pairs[:filtered]:
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeBetween(GeometrySet(a), GeometrySet(b))
        )
    self_monitor = builder.AddSystem(SelfClearanceMonitor(pairs))
    arm_ids = [gid for body in arm.bodies for gid in plant.GetCollisionGeometriesForBody(body)]
    monitor = builder.AddSystem(ClearanceMonitor(arm_ids, 2))
    for system in (self_monitor, monitor):
        builder.Connect(scene_graph.get_query_output_port(), system.get_query_object_input_port())
    return builder.Build(), plant, arm, self_monitor, monitor, pairs, arm_ids


@pytest.fixture(scope="module")
def scene():
    return _scene()


def _configurations(arm, count: int, seed: int = 0) -> np.ndarray:
    """Random steps and jumps: most a few mm apart, every fifth anywhere in range."""
    rng = np.random.default_rng(seed)
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    q = 0.5 * (lower + upper)
    out = []
    for i in range(count):
        if i % 5 == 4:
            q = rng.uniform(lower, upper)
        else:
            q = np.clip(q + rng.normal(scale=0.01, size=q.size), lower, upper)
        out.append(q)
    return np.array(out)


def _far_pairs(arm):
    """Pairs of the wrist's links with the base and shoulder: metres apart or touching."""
    pairs = self_collision_geometry_pairs(arm)
    plant = arm.plant
    near = {gid for body in arm.bodies[:2] for gid in plant.GetCollisionGeometriesForBody(body)}
    far = {gid for body in arm.bodies[4:] for gid in plant.GetCollisionGeometriesForBody(body)}
    return [(a, b) for a, b in pairs if (a in near and b in far) or (b in near and a in far)]


def test_the_self_monitor_gives_the_smallest_pair_distance_at_every_step():
    # Pairs whose distance changes by decimetres, one of them hidden from the
    # pairwise query by a collision filter (measured one by one).
    diagram, plant, arm, self_monitor, _, pairs, _ = _scene(_far_pairs, filtered=1)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    diagram.ExecuteInitializationEvents(context)
    monitor_context = self_monitor.GetMyContextFromRoot(context)
    measured = monitor_context.get_discrete_state(0).value() > 0.0
    assert measured[self_monitor._filtered].all()  # the filtered pair is measured
    fallbacks = 0
    for q in _configurations(arm, 60):
        plant.SetPositions(plant_context, arm.model_instance, q)
        query: QueryObject = self_monitor.get_query_object_input_port().Eval(monitor_context)
        every = [
            query.ComputeSignedDistancePairClosestPoints(a, b).distance
            for (a, b), flag in zip(pairs, measured)
            if flag
        ]
        bound = self_monitor._search
        got = self_monitor.get_self_clearance_output_port().Eval(monitor_context)[0]
        assert got == min(every)  # exactly: the same distances, the same minimum
        fallbacks += min(every) > bound
    assert fallbacks > 0  # some jumps left the bound behind: the repeated query ran


def test_the_clearance_monitor_gives_the_exact_distance_as_the_sphere_jumps(scene):
    diagram, plant, arm, _, monitor, _, arm_ids = scene
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    monitor_context = monitor.GetMyContextFromRoot(context)
    rng = np.random.default_rng(1)
    centers = np.array([[0.5, 0.0, 0.6], [-0.3, 0.4, 0.3]])
    fallbacks = 0
    for q in _configurations(arm, 40, seed=2):
        plant.SetPositions(plant_context, arm.model_instance, q)
        centers = centers + rng.normal(scale=0.005, size=centers.shape)
        if rng.random() < 0.2:
            centers[0] = rng.uniform(-0.8, 0.8, size=3)
        obstacles = ObstacleSet(centers, soi_radii=0.1, physical_radii=[0.05, 0.05])
        monitor.get_obstacles_input_port().FixValue(monitor_context, Value[object](obstacles))
        query: QueryObject = monitor.get_query_object_input_port().Eval(monitor_context)
        expected = [
            min(
                r.distance
                for r in query.ComputeSignedDistanceToPoint(center, np.inf)
                if r.id_G in set(arm_ids)
            )
            - 0.05
            for center in centers
        ]
        bound = monitor._reach.copy()
        got = monitor.get_clearance_output_port().Eval(monitor_context)
        np.testing.assert_array_equal(got, expected)
        fallbacks += int(np.sum(np.asarray(expected) + 0.05 > bound))
    assert fallbacks > 0


def _replay_arm(tmp_path, volumes: bool):
    """The shipped arm (chain segments), or a 7-joint serial arm with link capsules."""
    from pydrake.multibody.plant import MultibodyPlant
    from serial_arm import write_serial_arm

    plant = MultibodyPlant(0.001)
    if volumes:
        return add_arm(plant, write_serial_arm(tmp_path, 7), link_volumes="capsules")[1]
    return add_arm(plant)[1]


@pytest.mark.parametrize("volumes", [False, True])
def test_the_compiled_soi_replay_matches_the_numpy_one(tmp_path, volumes):
    from oac_drake.metrics import compiled_soi_replay, soi_replay

    arm = _replay_arm(tmp_path, volumes)
    n = arm.num_joints
    rng = np.random.default_rng(4)
    times = np.arange(200) * 1e-3
    states = np.zeros((times.size, 2 * n))
    states[:, arm.position_indices] = np.linspace(0.0, 1.0, times.size)[:, None] * rng.normal(
        scale=0.8, size=n
    )
    points, _ = arm.forward.chain_points(states[100, arm.position_indices])
    near = points[2:5] + 0.02  # inside the SOI of several links, some of the time

    def obstacles_at(t):  # moving, one of them absent for the first half
        centers = near + t * np.array([0.3, -0.2, 0.1])
        return ObstacleSet(centers if t >= 0.1 else centers[:2], soi_radii=0.12)

    expected = soi_replay(arm, times, states, obstacles_at, 3)
    got = compiled_soi_replay(arm, times, states, obstacles_at, 3)
    assert expected[1].max() >= 2  # pairs inside their SOI to count
    np.testing.assert_allclose(got[0], expected[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[1], expected[1])


@pytest.mark.parametrize("volumes", [False, True])
@pytest.mark.parametrize("fixed", [True, False])
def test_the_replay_kernel_gives_each_sample_what_the_per_step_evaluator_gives(
    tmp_path, volumes, fixed
):
    """One kernel call for all samples, against one evaluator call a sample, to the bit."""
    from oac_drake.core.compiled.chain_kernels import CompiledChain
    from oac_drake.core.compiled.evaluation import CompiledEvaluator
    from oac_drake.core.compiled.replay_sets import PackedObstacleSets
    from oac_drake.core.compiled.segment_evaluation import CompiledSegmentEvaluator
    from oac_drake.core.evaluation import MIN_OBSTACLES_TO_PRUNE

    arm = _replay_arm(tmp_path, volumes)
    n = arm.num_joints
    rng = np.random.default_rng(11)
    q_all = np.linspace(0.0, 1.0, 300)[:, None] * rng.normal(scale=0.9, size=n)
    v_all = rng.normal(scale=0.5, size=q_all.shape)
    points, _ = arm.forward.chain_points(q_all[150])
    # Enough spheres for the broadphase to prune, a few near the links.
    k = MIN_OBSTACLES_TO_PRUNE + 40
    centers = rng.uniform(-1.2, 1.2, size=(k, 3))
    centers[:5] = points[1:6] + 0.03
    base = ObstacleSet(centers, soi_radii=rng.uniform(0.05, 0.15, size=k))
    if fixed:
        per_sample = [base] * q_all.shape[0]
    else:  # moving, the set empty for a stretch
        path = centers[None] + np.linspace(0.0, 0.2, q_all.shape[0])[:, None, None]
        per_sample = base.moved_along(path)
        per_sample[40:60] = [ObstacleSet.empty()] * 20

    def make():
        prismatic = arm.prismatic if arm.prismatic.any() else None
        if volumes:
            return CompiledSegmentEvaluator(arm.link_segments, n, 3, "closest", prismatic)
        return CompiledEvaluator(n, 3, "closest", prismatic)

    chain = CompiledChain(arm.forward)
    smallest, count = make().replay(chain.terms, q_all, v_all, PackedObstacleSets.of(per_sample))
    one = make()
    expected_smallest, expected_count = np.full(q_all.shape[0], np.inf), np.zeros(q_all.shape[0])
    for i, obstacles in enumerate(per_sample):
        if not obstacles.count:
            continue
        q, v = np.ascontiguousarray(q_all[i]), np.ascontiguousarray(v_all[i])
        if volumes:
            evaluation = one.evaluate(chain.poses(q), v, obstacles)
        else:
            evaluation = one.evaluate(*chain.chain_points(q), v, obstacles)
        expected_smallest[i], expected_count[i] = evaluation.min_clearance, evaluation.active.count
    assert expected_count.max() >= 2 and np.isfinite(expected_smallest).sum() >= 250
    np.testing.assert_array_equal(smallest, expected_smallest)
    np.testing.assert_array_equal(count, expected_count)


def _scene_with_a_grown_shoulder(filter_all: bool):
    """The shipped arm with a 0.6 m collision sphere on its shoulder, over the links beyond."""
    from pydrake.geometry import Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import CoulombFriction
    from pydrake.systems.analysis import Simulator

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    shoulder = plant.GetBodyByName("link1", instance)
    plant.RegisterCollisionGeometry(
        shoulder, RigidTransform(), Sphere(0.6), "grown", CoulombFriction(0.5, 0.5)
    )
    plant.Finalize()
    arm = arm_kinematics(plant, instance)
    pairs = self_collision_geometry_pairs(arm)
    if filter_all:
        ids = GeometrySet([gid for pair in pairs for gid in pair])
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(ids)
        )
    monitor = builder.AddSystem(SelfClearanceMonitor(pairs))
    builder.Connect(scene_graph.get_query_output_port(), monitor.get_query_object_input_port())
    return Simulator(builder.Build())


@pytest.mark.parametrize("filter_all", [False, True])
def test_links_that_overlap_at_the_start_unfiltered_are_warned_of(caplog, filter_all):
    """The plant's contact would push them apart from the first step: the user must know."""
    simulator = _scene_with_a_grown_shoulder(filter_all)
    with caplog.at_level("WARNING", logger="oac_drake.systems.self_clearance_monitor"):
        simulator.Initialize()
    said = [r.getMessage() for r in caplog.records if "overlap" in r.getMessage()]
    if filter_all:  # no contact between them: a structural overlap, harmless
        assert not said
    else:
        assert len(said) == 1 and "link1" in said[0] and "not filtered" in said[0]
