"""The camera frame's numba kernels agree with their references (Drake, numpy, scipy)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.perception import PointCloud
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from oac_drake.core.compiled.cloud_kernels import (
    capsule_clearance,
    capsule_frames,
    cluster_centroids,
    cluster_frame,
    cluster_labels,
    match_clusters,
    nearest_outside,
)
from oac_drake.core.compiled.track_kernels import track_clusters
from oac_drake.systems.voxel_thinning import VoxelThinning

# Box corners a float32 represents exactly: Drake crops in float, the kernel in double.
LOW, HIGH = np.array([-0.75, -0.5, 0.0625]), np.array([0.5, 0.75, 1.25])


def _reference_clearance(points: np.ndarray, segments: np.ndarray, radii: np.ndarray):
    """Each point's least distance to a capsule's surface in numpy, every pair evaluated."""
    start, axis = segments[:, 0], segments[:, 1] - segments[:, 0]
    inverse = 1.0 / np.maximum((axis**2).sum(axis=1), 1e-18)
    offset = points[:, None, :] - start[None]
    along = offset[..., 0] * axis[:, 0] + offset[..., 1] * axis[:, 1] + offset[..., 2] * axis[:, 2]
    t = np.clip(along * inverse, 0.0, 1.0)
    gap = offset - t[..., None] * axis[None]
    squared = gap[..., 0] * gap[..., 0] + gap[..., 1] * gap[..., 1] + gap[..., 2] * gap[..., 2]
    return (np.sqrt(squared) - radii).min(axis=1, initial=np.inf)


def _drake_thinning(cloud: PointCloud, voxel: float) -> np.ndarray:
    cropped = cloud.Crop(LOW.astype(np.float32), HIGH.astype(np.float32))
    return cropped.VoxelizedDownSample(voxel).xyzs().T.astype(float)


def _assert_same_points(mine: np.ndarray, drake: np.ndarray) -> None:
    """The same points in any order, to Drake's float precision."""
    assert mine.shape == drake.shape
    if mine.shape[0]:
        gap, nearest = cKDTree(drake).query(mine)
        assert gap.max() < 1e-6
        assert np.unique(nearest).size == mine.shape[0]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    voxel=st.sampled_from([0.01, 0.02, 0.03, 0.05]),
    count=st.integers(0, 3000),
    on_boundaries=st.floats(0.0, 1.0),
)
def test_voxel_thinning_gives_drakes_voxels_and_centroids(seed, voxel, count, on_boundaries):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(LOW - 0.2, HIGH + 0.2, (count, 3))
    # Points on voxel faces and on the box's faces, where floor(p / voxel) is decided
    # by the last bit; and pixels without a return.
    lattice = rng.random(count) < on_boundaries
    xyz[lattice] = np.round(xyz[lattice] / voxel) * voxel
    faces = rng.random((count, 3)) < 0.05
    xyz[faces] = np.where(rng.random((count, 3)) < 0.5, LOW, HIGH)[faces]
    xyz[rng.random(count) < 0.02] = np.nan
    cloud = PointCloud(count)
    cloud.mutable_xyzs()[:] = xyz.T.astype(np.float32)
    thinning = VoxelThinning(LOW, HIGH, voxel)
    mine, drake = thinning(cloud), _drake_thinning(cloud, voxel)
    _assert_same_points(mine, drake)


def test_thinning_keeps_the_order_of_first_points_and_grows_its_buffers():
    thinning = VoxelThinning(LOW, HIGH, 0.05)
    small = PointCloud(3)
    small.mutable_xyzs()[:] = np.array([[0.32, 0.1, 0.5], [0.01, 0.01, 0.1], [0.31, 0.12, 0.52]]).T
    np.testing.assert_allclose(
        thinning(small), [[0.315, 0.11, 0.51], [0.01, 0.01, 0.1]], rtol=0, atol=1e-6
    )
    rng = np.random.default_rng(0)
    large = PointCloud(20_000)
    large.mutable_xyzs()[:] = rng.uniform(LOW, HIGH, (20_000, 3)).T.astype(np.float32)
    mine = thinning(large)
    _assert_same_points(mine, _drake_thinning(large, 0.05))
    # The buffer returned by thin() is rewritten by the next call; __call__ copies.
    assert not np.shares_memory(mine, thinning.thin(small))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), points=st.integers(0, 300), capsules=st.integers(0, 6))
def test_capsule_clearance_is_the_reference(seed, points, capsules):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-1.0, 1.0, (points, 3))
    segments = rng.uniform(-0.8, 0.8, (capsules, 2, 3))
    if capsules:
        segments[0, 1] = segments[0, 0]  # a sphere: an axis of zero length
    radii = rng.uniform(0.01, 0.2, capsules)
    frames = np.empty((capsules, 8))
    capsule_frames(
        np.zeros((1, 4, 4)), np.zeros(0, np.int64), np.zeros((0, 2, 3)), segments, radii, frames
    )
    soa = np.ascontiguousarray(xyz.T)
    clearance = np.empty(points)
    capsule_clearance(soa[0], soa[1], soa[2], frames, clearance)
    np.testing.assert_allclose(
        clearance, _reference_clearance(xyz, segments, radii), rtol=0, atol=1e-12
    )


def test_capsule_frames_pose_the_moving_capsules():
    rng = np.random.default_rng(4)
    poses = np.tile(np.eye(4), (3, 1, 1))
    for pose in poses:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        pose[:3, :3], pose[:3, 3] = q, rng.normal(size=3)
    links = np.array([2, 0])
    ends = rng.normal(size=(2, 2, 3))
    fixed = rng.normal(size=(1, 2, 3))
    radii = np.array([0.1, 0.2, 0.3])
    frames = np.empty((3, 8))
    capsule_frames(poses, links, ends, fixed, radii, frames)
    world = np.concatenate(
        [np.einsum("cij,ckj->cki", poses[links, :3, :3], ends) + poses[links, None, :3, 3], fixed]
    )
    np.testing.assert_allclose(frames[:, :3], world[:, 0], atol=1e-12)
    np.testing.assert_allclose(frames[:, 3:6], world[:, 1] - world[:, 0], atol=1e-12)
    np.testing.assert_allclose(frames[:, 6], 1.0 / ((world[:, 1] - world[:, 0]) ** 2).sum(1))
    np.testing.assert_array_equal(frames[:, 7], radii)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    points=st.integers(0, 600),
    count=st.integers(1, 300),
    levels=st.sampled_from([5, 50, 10_000]),
)
def test_nearest_outside_is_a_stable_sort_cut_to_count(seed, points, count, levels):
    rng = np.random.default_rng(seed)
    # Few levels: many equal clearances, where the order falls to the index.
    clearance = np.round(rng.uniform(-0.1, 1.0, points) * levels) / levels
    margin = 0.03
    chosen = np.empty(count, dtype=np.int64)
    m = nearest_outside(clearance, margin, count, chosen, np.empty(count))
    outside = np.flatnonzero(clearance > margin)
    expected = outside[np.argsort(clearance[outside], kind="stable")][:count]
    np.testing.assert_array_equal(chosen[:m], expected)


def _reference_labels(points: np.ndarray, distance: float) -> np.ndarray:
    """The connected components of scipy, renumbered by each component's first point."""
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    _, components = connected_components(cdist(points, points) < distance, directed=False)
    _, first = np.unique(components, return_index=True)
    rank = np.argsort(np.argsort(first))  # a component's rank by its first point
    return rank[components]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    points=st.integers(0, 300),
    size=st.floats(0.05, 1.0),
    flat=st.booleans(),
)
def test_clusters_are_the_connected_components_numbered_by_first_point(seed, points, size, flat):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(0.0, size, (points, 3))
    if flat:
        xyz[:, 0] = 0.4  # a wall: the sweep runs along one of the other axes
    labels = cluster_labels(xyz, 0.05)
    np.testing.assert_array_equal(labels, _reference_labels(xyz, 0.05))
    if points:
        count = int(labels.max()) + 1
        expected = np.zeros((count, 3))
        np.add.at(expected, labels, xyz)
        expected /= np.bincount(labels, minlength=count)[:, None]
        np.testing.assert_allclose(cluster_centroids(xyz, labels, count), expected, atol=1e-15)


def _reference_match(centroids: np.ndarray, previous: np.ndarray, gate: float) -> np.ndarray:
    """The numpy reference: every pair by distance (stable), greedy, each old cluster taken once."""
    gaps = np.linalg.norm(centroids[:, None] - previous[None], axis=2)
    matched = np.full(centroids.shape[0], -1)
    taken = np.zeros(previous.shape[0], dtype=bool)
    for flat in np.argsort(gaps, axis=None, kind="stable"):
        i, j = divmod(int(flat), previous.shape[0])
        if gaps[i, j] > gate:
            break
        if matched[i] < 0 and not taken[j]:
            matched[i], taken[j] = j, True
    return matched


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(0, 40),
    old=st.integers(0, 40),
    gate=st.floats(0.01, 0.5),
)
def test_clusters_match_the_nearest_old_cluster_first(seed, count, old, gate):
    rng = np.random.default_rng(seed)
    previous = rng.uniform(0.0, 1.0, (old, 3))
    centroids = rng.uniform(0.0, 1.0, (count, 3))
    if count and old:
        # Moved a little, and one duplicated: two centroids want one old cluster.
        n = min(count, old)
        centroids[:n] = previous[:n] + rng.normal(0.0, 0.3 * gate, (n, 3))
        centroids[-1] = previous[0]
    np.testing.assert_array_equal(
        match_clusters(centroids, previous, gate), _reference_match(centroids, previous, gate)
    )


def _reference_tracks(centroids, matched, tracks, period, memory):
    """The tracks in state-space form, per axis: s <- F s + K (z - H F s); new ones at rest.

    s = (position, velocity), F = [[1, T], [0, 1]], H = [1, 0] and the
    fading-memory gains K = (1 - m^2, (1 - m)^2 / T).
    """
    transition = np.array([[1.0, period], [0.0, 1.0]])
    gain = np.array([1.0 - memory**2, (1.0 - memory) ** 2 / period])
    expected = np.concatenate([centroids, np.zeros_like(centroids)], axis=1)
    kept = matched >= 0
    state = tracks[matched[kept]].reshape(-1, 2, 3)  # (n, [position, velocity], axis)
    predicted = np.einsum("ij,njk->nik", transition, state)
    residual = centroids[kept] - predicted[:, 0]
    expected[kept] = (predicted + gain[None, :, None] * residual[:, None, :]).reshape(-1, 6)
    return expected


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(0, 40),
    old=st.integers(0, 40),
    memory=st.one_of(st.just(0.0), st.floats(0.0, 0.95)),
    period=st.floats(1e-3, 10.0),
)
def test_tracks_are_the_state_space_filter(seed, count, old, memory, period):
    rng = np.random.default_rng(seed)
    centroids = rng.uniform(-1.0, 1.0, (count, 3))
    tracks = np.concatenate([rng.uniform(-1, 1, (old, 3)), rng.uniform(-2, 2, (old, 3))], 1)
    # Each old track continued at most once; some clusters new.
    matched = np.full(count, -1, dtype=np.int64)
    n = min(count, old)
    continued = rng.random(n) < 0.7
    matched[:n][continued] = rng.permutation(old)[:n][continued]
    positions, velocities = track_clusters(
        centroids, matched, tracks[:, :3], tracks[:, 3:], period, memory
    )
    expected = _reference_tracks(centroids, matched, tracks, period, memory)
    np.testing.assert_allclose(positions, expected[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(velocities, expected[:, 3:], rtol=0, atol=1e-12)
    new = matched < 0
    np.testing.assert_array_equal(positions[new], centroids[new])
    np.testing.assert_array_equal(velocities[new], 0.0)
    if memory == 0.0:  # no memory: the raw difference of the centroids over the period
        raw = (centroids[~new] - tracks[matched[~new], :3]) / period
        np.testing.assert_allclose(velocities[~new], raw, rtol=0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    points=st.integers(1, 200),
    old=st.integers(0, 12),
    next_id=st.integers(0, 50),
    memory=st.floats(0.0, 0.95),
)
def test_cluster_frame_is_the_numpy_composition(seed, points, old, next_id, memory):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(0.0, 0.5, (points, 3))
    previous = rng.uniform(0.0, 0.5, (old, 3))
    previous_ids = rng.permutation(100)[:old].astype(np.int64)
    tracks = np.concatenate(
        [previous + rng.normal(0, 0.01, (old, 3)), rng.normal(0, 1, (old, 3))], 1
    )
    gate, period, id_range, per_cluster = 0.1, 1.0 / 30.0, 60, 1 << 13
    centroids, ids, new_tracks, after, grouped, velocities, point_ids, shape_ids = cluster_frame(
        xyz,
        0.05,
        previous,
        previous_ids,
        tracks,
        gate,
        period,
        memory,
        next_id,
        id_range,
        per_cluster,
    )
    labels = _reference_labels(xyz, 0.05)
    count = int(labels.max()) + 1
    expected_centroids = np.zeros((count, 3))
    np.add.at(expected_centroids, labels, xyz)
    expected_centroids /= np.bincount(labels)[:, None]
    np.testing.assert_allclose(centroids, expected_centroids, atol=1e-15)
    matched = _reference_match(expected_centroids, previous, gate)
    kept = matched >= 0
    expected_ids = np.full(count, -1)
    expected_ids[kept] = previous_ids[matched[kept]]
    fresh = np.flatnonzero(~kept)
    expected_ids[fresh] = (next_id + np.arange(fresh.size)) % id_range
    np.testing.assert_array_equal(ids, expected_ids)
    assert after == next_id + fresh.size
    expected_tracks = _reference_tracks(expected_centroids, matched, tracks, period, memory)
    np.testing.assert_allclose(new_tracks, expected_tracks, rtol=0, atol=1e-12)
    order = np.argsort(labels, kind="stable")
    np.testing.assert_array_equal(grouped, xyz[order])
    np.testing.assert_allclose(velocities, expected_tracks[labels[order], 3:], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(shape_ids, expected_ids[labels[order]])
    np.testing.assert_array_equal(point_ids, shape_ids * per_cluster + np.arange(points))
