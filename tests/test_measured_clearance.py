"""The clearances measured after a run equal the monitors' logged every step."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from oac_drake.core.clearance_bounds import _pair_gaps, _sphere_gaps
from oac_drake.core.compiled.clearance_kernels import capsule_pair_gaps, capsule_sphere_gaps
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError
from oac_drake.measured_clearance import bounded_series
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario

#: Metrics that time the run rather than describe it.
TIMED = ("wall_time_s", "real_time_factor", "steps_over_period")


def _described(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in TIMED and "_us" not in k}


@pytest.mark.parametrize(
    "name, controller",
    [
        ("elbow_sphere", "none"),  # collides with a sphere
        ("table_and_bin", "none"),  # with boxes, measured pairwise
        ("self_collision", "none"),  # folds onto itself
        ("moving_sphere", "adaptive"),  # a moving obstacle, no collision
    ],
)
def test_measured_after_the_run_equals_logged_every_step(name, controller):
    scenario = load_scenario(name)
    live = run_scenario(scenario, controller, duration=2.6, log_clearance=True)
    after = run_scenario(scenario, controller, duration=2.6, measure_every=10)
    assert _described(after.metrics) == _described(live.metrics)
    for kind in ("physical", "self"):
        exact = getattr(live.series, f"{kind}_clearance")
        values = getattr(after.series, f"{kind}_clearance")
        measured = getattr(after.series, f"{kind}_measured")
        assert live.series.physical_measured is None
        np.testing.assert_array_equal(values[measured], exact[measured])
        # Left out only where the bound proves the sample is neither a
        # collision nor the minimum; the bound lies below the value.
        assert np.all(values[~measured] <= exact[~measured])
        assert np.all(values[~measured] >= max(exact.min(), 0.0))
    # Every plotted sample is measured, and far fewer than every sample.
    assert after.series.physical_measured[::10].all()
    assert after.series.physical_measured.sum() < 0.5 * after.series.times.size


def test_every_sample_can_be_logged_for_a_whole_exact_series():
    scenario = load_scenario("elbow_sphere")
    live = run_scenario(scenario, "none", duration=0.3, log_clearance=True)
    assert live.series.physical_measured is None and live.series.self_measured is None
    assert np.isfinite(live.series.physical_clearance).all()


@pytest.mark.parametrize("every", [0, -3, 2.5, True, "10"])
def test_bad_measure_every_is_refused(every):
    with pytest.raises(InvalidInputError, match="measure_every"):
        run_scenario(load_scenario("elbow_sphere"), "none", duration=0.01, measure_every=every)


def test_a_diagram_without_monitors_is_refused():
    from pydrake.systems.analysis import Simulator

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.measured_clearance import measure_run_clearance

    built = build_scenario_diagram(load_scenario("elbow_sphere"), "none", monitors=False)
    context = Simulator(built.diagram).get_mutable_context()
    with pytest.raises(InvalidInputError, match="monitors=True"):
        measure_run_clearance(built, context, np.zeros(1), np.zeros((1, 14)))


@settings(max_examples=200, deadline=None)
@given(
    exact=arrays(
        float, st.tuples(st.integers(1, 40), st.integers(0, 4)), elements=st.floats(-0.2, 1.0)
    ),
    slack=st.floats(0.0, 0.3),
    seed=st.integers(0, 2**31),
)
def test_a_bounded_series_keeps_the_minimum_and_every_negative_sample(exact, slack, seed):
    rng = np.random.default_rng(seed)
    lower = exact - rng.uniform(0.0, slack, exact.shape)
    calls = []

    def measure(i, j):
        calls.append((i, j))
        return float(exact[i, j])

    values, measured = bounded_series(lower, measure)
    row_min = exact.min(axis=1, initial=np.inf)
    assert values.min(initial=np.inf) == row_min.min(initial=np.inf)
    np.testing.assert_array_equal(values < 0.0, row_min < 0.0)
    np.testing.assert_array_equal(values[measured], row_min[measured])
    assert len(set(calls)) == len(calls)  # no term measured twice


def test_a_bounded_series_measures_the_samples_asked_for():
    exact = np.array([[0.5], [0.1], [0.9], [0.7]])
    values, measured = bounded_series(exact - 0.01, lambda i, j: exact[i, j], also=np.array([2]))
    np.testing.assert_array_equal(measured, [False, True, True, False])
    assert values[2] == 0.9 and values[1] == 0.1


def _random_capsules(rng, samples, capsules):
    starts = rng.uniform(-1, 1, (samples, capsules, 3))
    ends = starts + rng.uniform(-0.5, 0.5, (samples, capsules, 3))
    ends[:, 0] = starts[:, 0]  # a sphere: a segment of length 0
    radius = rng.uniform(0.0, 0.2, capsules)
    # Per placement a random box (orthonormal axes) and ten random slab
    # axes; random extents about the start.
    box = np.linalg.qr(rng.normal(size=(samples, capsules, 3, 3)))[0]
    diagonals = rng.normal(size=(samples, capsules, 10, 3))
    diagonals /= np.linalg.norm(diagonals, axis=3, keepdims=True)
    axes = np.concatenate([box, diagonals], axis=2)
    low = rng.uniform(-0.4, 0.0, (capsules, 13))
    extent = np.stack([low, low + rng.uniform(0.0, 0.8, (capsules, 13))], axis=2)
    return starts, ends, radius, axes, extent


@pytest.mark.parametrize("seed", range(5))
def test_the_capsule_sphere_kernel_equals_the_numpy_bound(seed):
    rng = np.random.default_rng(seed)
    starts, ends, radius, axes, extent = _random_capsules(rng, 30, 6)
    obstacles = ObstacleSet(rng.uniform(-1.5, 1.5, (9, 3)), soi_radii=rng.uniform(0.05, 0.3, 9))
    gaps = np.empty(30)
    capsule_sphere_gaps(
        starts, ends, radius, axes, extent, obstacles.centers, obstacles.physical_radii, gaps
    )
    reference = _sphere_gaps(starts, ends, radius, axes, extent, obstacles).min(axis=(1, 2))
    np.testing.assert_allclose(gaps, reference, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_the_capsule_pair_kernel_equals_the_numpy_bound(seed):
    rng = np.random.default_rng(seed)
    starts, ends, radius, axes, extent = _random_capsules(rng, 30, 6)
    ends[:, 2] = starts[:, 2] + (ends[:, 3] - starts[:, 3])  # parallel to capsule 3
    pairs = np.array([(a, b) for a in range(6) for b in range(a + 1, 6)], dtype=np.intp)
    gaps = np.empty((30, len(pairs)))
    capsule_pair_gaps(starts, ends, radius, axes, extent, pairs, gaps)
    reference = _pair_gaps(starts, ends, radius, axes, extent, pairs)
    np.testing.assert_allclose(gaps, reference, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_the_capsule_placement_kernel_equals_the_numpy_placement(seed):
    """World capsules and slab axes from link frames, fixed capsules among them."""
    from oac_drake.core.compiled.clearance_kernels import place_capsules
    from oac_drake.measured_clearance import ArmCapsules, placed_capsules

    rng = np.random.default_rng(seed)
    samples, links, bodies = 20, 5, 7
    frames = np.zeros((samples, links + 1, 4, 4))
    frames[..., :3, :3] = np.linalg.qr(rng.normal(size=(samples, links + 1, 3, 3)))[0]
    frames[..., :3, 3] = rng.uniform(-1, 1, (samples, links + 1, 3))
    frames[..., 3, 3] = 1.0
    link = rng.integers(-1, links + 1, bodies)
    link[0] = -1  # fixed in the world
    _, ends, radius, axes, extent = _random_capsules(rng, 1, bodies)
    capsules = ArmCapsules(
        link, rng.uniform(-0.3, 0.3, (bodies, 3)), ends[0], radius, axes[0], extent, {}
    )
    starts_k, ends_k = np.empty((samples, bodies, 3)), np.empty((samples, bodies, 3))
    axes_k = np.empty((samples, bodies, 13, 3))
    place_capsules(
        frames, link, capsules.start, capsules.end, capsules.axes, starts_k, ends_k, axes_k
    )
    for kernel, reference in zip((starts_k, ends_k, axes_k), placed_capsules(capsules, frames)):
        np.testing.assert_allclose(kernel, reference, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(starts_k[:, 0], np.broadcast_to(capsules.start[0], (samples, 3)))


def _bounds_and_distances(scenario, samples=40, seed=3):
    """Every self pair's and obstacle's bound and SceneGraph distance at random configurations."""
    from pydrake.systems.analysis import Simulator

    from oac_drake.core.clearance_bounds import obstacle_bounds, pair_bounds
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.measured_clearance import fit_arm_capsules, world_capsules

    built = build_scenario_diagram(load_scenario(scenario), "none")
    root = Simulator(built.diagram).get_mutable_context()
    plant, arm = built.plant, built.arm
    plant_context = plant.GetMyMutableContextFromRoot(root)
    monitor = built.self_clearance_monitor
    pairs = monitor.measured_pairs(monitor.GetMyContextFromRoot(root))
    inspector = built.scene_graph.model_inspector()
    capsules = fit_arm_capsules(arm, inspector, built.clearance_monitor.arm_geometry_ids)
    rows = np.array([(capsules.of_geometry[a], capsules.of_geometry[b]) for a, b in pairs])
    rng = np.random.default_rng(seed)
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    states = np.zeros((samples, 2 * arm.num_joints))
    states[:, arm.position_indices] = rng.uniform(lower, upper, (samples, arm.num_joints))
    starts, ends, axes = world_capsules(capsules, arm, states)
    bounds = pair_bounds(starts, ends, capsules.radius, axes, capsules.extent, rows)
    # A sphere beside the arm at each configuration: the bound of its clearance.
    reach = np.linalg.norm(starts.reshape(-1, 3), axis=1).max()
    centers = rng.uniform(-reach, reach, (samples, 3))
    spheres = [ObstacleSet(c[None], soi_radii=[0.1], physical_radii=[0.05]) for c in centers]
    sphere_bounds = obstacle_bounds(starts, ends, capsules.radius, axes, capsules.extent, spheres)
    scene_context = built.scene_graph.GetMyContextFromRoot(root)
    distances = np.empty_like(bounds)
    sphere_distances = np.empty(samples)
    for i, state in enumerate(states):
        plant.SetPositions(plant_context, arm.model_instance, state[: arm.num_joints])
        query = built.scene_graph.get_query_output_port().Eval(scene_context)
        for j, (a, b) in enumerate(pairs):
            distances[i, j] = query.ComputeSignedDistancePairClosestPoints(a, b).distance
        nearest = [
            r.distance
            for r in query.ComputeSignedDistanceToPoint(centers[i], 10.0)
            if r.id_G in capsules.of_geometry
        ]
        sphere_distances[i] = min(nearest) - 0.05
    base_link_1 = (capsules.link[rows[:, 0]] == -1) & (capsules.link[rows[:, 1]] == 1)
    return bounds, distances, sphere_bounds, sphere_distances, base_link_1


def _have_robot_data() -> bool:
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def test_the_body_bounds_lie_below_scene_graph_and_close_to_it_past_a_cylinder_end():
    """The shipped arm's bounds at random configurations, against SceneGraph's distances.

    Its base is a cylinder: the capsule reaches a radius past each end, and
    the box brings the bound of link 1, which stands on it, to within
    millimetres of the distance.
    """
    bounds, distances, sphere_bounds, sphere_distances, base = _bounds_and_distances("elbow_sphere")
    assert np.all(bounds <= distances) and np.all(sphere_bounds <= sphere_distances)
    gaps = (distances - bounds)[:, base]
    # The capsule alone stays 0.1 m (the base's radius) below: the box is
    # exact where link 1 stands upright, within 3 cm where it tilts over the rim.
    assert gaps.size and np.median(gaps) < 1e-4 and gaps.max() < 0.03


@pytest.mark.skipif(
    not _have_robot_data(),
    reason="example-robot-data is not installed (pip install 'oac-drake[robots]')",
)
def test_the_body_bounds_of_a_mesh_arm_lie_below_scene_graph():
    """The Panda's links are meshes: capsules and boxes fitted to their hulls."""
    bounds, distances, sphere_bounds, sphere_distances, _ = _bounds_and_distances(
        "panda_elbow", samples=25
    )
    assert np.all(bounds <= distances) and np.all(sphere_bounds <= sphere_distances)
    # One capsule and one box per link leave a few centimetres on these
    # rounded, jointed shapes (docs/design.md, "Measuring a run").
    assert np.median(distances - bounds) < 0.05


def _system_names(built) -> set[str]:
    return {system.get_name() for system in built.diagram.GetSystems()}


def test_obstacles_enter_scene_graph_only_where_something_reads_them():
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram

    spheres = build_scenario_diagram(load_scenario("moving_sphere"), "none")
    assert "obstacle_geometry" not in _system_names(spheres)
    boxes = build_scenario_diagram(load_scenario("table_and_bin"), "none")  # scene source, boxes
    assert "obstacle_geometry" in _system_names(boxes)
    forced = build_scenario_diagram(load_scenario("moving_sphere"), "none", obstacle_geometry=True)
    assert "obstacle_geometry" in _system_names(forced)
    with pytest.raises(InvalidInputError, match="obstacle_geometry=False"):
        build_scenario_diagram(load_scenario("table_and_bin"), "none", obstacle_geometry=False)


def test_a_run_measures_the_same_with_the_spheres_in_scene_graph_or_not():
    scenario = load_scenario("moving_sphere")
    without = run_scenario(scenario, "adaptive", duration=1.5)
    with_shapes = run_scenario(scenario, "adaptive", duration=1.5, obstacle_geometry=True)
    assert _described(without.metrics) == _described(with_shapes.metrics)
