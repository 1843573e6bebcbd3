"""numba kernels of a camera frame: voxel thinning, arm clearance, the cap, clusters.

Their references: Drake's ``PointCloud.Crop`` and ``VoxelizedDownSample``
for the thinning, and the numpy (and scipy) functions of
``tests/test_cloud_kernels.py`` for the rest, which the kernels agree with:
the clearance to 1e-12 m, the cap, the clusters and the matching exactly.

Loops that read every point of a cloud run over contiguous one-dimensional
arrays, so that LLVM vectorizes them; the buffers are the caller's, kept
between frames.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.track_kernels import track_clusters


@njit(cache=True)
def voxel_cells(flat, low, high, voxel, first, dims, cells):  # pragma: no cover - compiled
    """Each point's cell in a dense grid of the box's voxels, -1 outside the box.

    Args:
        flat: (3n,) the points' x, y, z one after the other (a cloud's xyzs in
            memory order).
        low: (3,) the box's lower corner.
        high: (3,) its upper corner.
        voxel: the voxels' edge.
        first: (3,) the grid's first voxel, floor(low / voxel).
        dims: (3,) the grid's voxels along each axis.
        cells: (n,) int32 output: (ix dims[1] + iy) dims[2] + iz, or -1.
    """
    n = flat.shape[0] // 3
    l0, l1, l2 = low[0], low[1], low[2]
    h0, h1, h2 = high[0], high[1], high[2]
    f0, f1, f2 = np.float64(first[0]), np.float64(first[1]), np.float64(first[2])
    d1, d2 = np.float64(dims[1]), np.float64(dims[2])
    for i in range(n):
        x = np.float64(flat[3 * i])
        y = np.float64(flat[3 * i + 1])
        z = np.float64(flat[3 * i + 2])
        # NaN fails every comparison: points without a return are outside.
        inside = (l0 <= x) & (x <= h0) & (l1 <= y) & (y <= h1) & (l2 <= z) & (z <= h2)
        # Drake's voxel, floor(p / voxel); integers below 2^53 are exact in a double.
        cell = ((np.floor(x / voxel) - f0) * d1 + (np.floor(y / voxel) - f1)) * d2 + (
            np.floor(z / voxel) - f2
        )
        cells[i] = np.int32(cell if inside else -1.0)


@njit(cache=True)
def voxel_centroids(flat, cells, slot, sums, touched, centroids):  # pragma: no cover - compiled
    """The centroid of each occupied cell's points, cells in order of first point.

    Args:
        flat: (3n,) the points, as for :func:`voxel_cells`.
        cells: (n,) their cells (:func:`voxel_cells`).
        slot: (grid cells,) int32, all -1: left all -1 on return.
        sums: (n, 4) all zero: each cell's x, y, z sums and count, left all zero.
        touched: (n,) int32 work space: the occupied cells.
        centroids: (3, n) output: the first k columns are the centroids.

    Returns:
        k, the number of occupied cells.
    """
    n = cells.shape[0]
    k = 0
    for i in range(n):
        cell = cells[i]
        if cell < 0:
            continue
        # A cell's first point takes row k: selects, not a branch, as one point
        # in seven opens a cell, in no order a predictor could learn.
        s = slot[cell]
        fresh = s < 0
        s = k if fresh else s
        slot[cell] = s
        touched[k] = cell
        sums[s, 0] += flat[3 * i]
        sums[s, 1] += flat[3 * i + 1]
        sums[s, 2] += flat[3 * i + 2]
        sums[s, 3] += 1.0
        k += fresh
    for j in range(k):
        count = sums[j, 3]
        centroids[0, j] = sums[j, 0] / count
        centroids[1, j] = sums[j, 1] / count
        centroids[2, j] = sums[j, 2] / count
        # The grid and the sums are clean for the next frame.
        slot[touched[j]] = -1
        sums[j, 0] = 0.0
        sums[j, 1] = 0.0
        sums[j, 2] = 0.0
        sums[j, 3] = 0.0
    return k


@njit(cache=True)
def capsule_frames(poses, links, ends_in_link, fixed_ends, radii, frames):  # pragma: no cover
    """Each capsule's start, axis, 1 / |axis|^2 and radius in the world, into frames (c, 8).

    Args:
        poses: (n+1, 4, 4) the chain's joint frames in the world.
        links: (l,) the joint frame of each moving capsule.
        ends_in_link: (l, 2, 3) its ends in that frame.
        fixed_ends: (f, 2, 3) the ends of the capsules that do not move, in the world.
        radii: (l + f,) the radii, moving capsules first.
        frames: (l + f, 8) output.
    """
    moving = links.shape[0]
    for j in range(moving + fixed_ends.shape[0]):
        for end in range(2):
            for a in range(3):
                if j < moving:
                    pose = poses[links[j]]
                    p = ends_in_link[j, end]
                    value = pose[a, 0] * p[0] + pose[a, 1] * p[1] + pose[a, 2] * p[2] + pose[a, 3]
                else:
                    value = fixed_ends[j - moving, end, a]
                if end == 0:
                    frames[j, a] = value
                else:
                    frames[j, 3 + a] = value - frames[j, a]
        length2 = frames[j, 3] ** 2 + frames[j, 4] ** 2 + frames[j, 5] ** 2
        frames[j, 6] = 1.0 / max(length2, 1e-18)
        frames[j, 7] = radii[j]


@njit(cache=True)
def capsule_clearance(px, py, pz, frames, clearance):  # pragma: no cover - compiled
    """The least distance of each point to a capsule's surface (< 0 inside), into clearance.

    Args:
        px: (k,) the points' x.
        py: (k,) their y.
        pz: (k,) their z.
        frames: (c, 8) the capsules (:func:`capsule_frames`).
        clearance: (k,) output; inf with no capsule.
    """
    k = px.shape[0]
    for i in range(k):
        clearance[i] = np.inf
    # Capsule by capsule over all points: the inner loop has no branch and vectorizes.
    for j in range(frames.shape[0]):
        ax, ay, az = frames[j, 0], frames[j, 1], frames[j, 2]
        dx, dy, dz = frames[j, 3], frames[j, 4], frames[j, 5]
        inverse, radius = frames[j, 6], frames[j, 7]
        for i in range(k):
            ox, oy, oz = px[i] - ax, py[i] - ay, pz[i] - az
            t = min(max((ox * dx + oy * dy + oz * dz) * inverse, 0.0), 1.0)
            gx, gy, gz = ox - t * dx, oy - t * dy, oz - t * dz
            gap = np.sqrt(gx * gx + gy * gy + gz * gz) - radius
            clearance[i] = min(clearance[i], gap)


@njit(cache=True)
def _sift_down(values, indices, value, index, end):  # pragma: no cover - compiled
    """Puts (value, index) at the root of the max-heap values[:end] and sifts it down.

    Entries order by value, then index: a later point of equal clearance is
    the larger.
    """
    root = 0
    while True:
        child = 2 * root + 1
        if child >= end:
            break
        child_value, child_index = values[child], indices[child]
        if child + 1 < end:
            right_value, right_index = values[child + 1], indices[child + 1]
            if right_value > child_value or (
                right_value == child_value and right_index > child_index
            ):
                child, child_value, child_index = child + 1, right_value, right_index
        if not (child_value > value or (child_value == value and child_index > index)):
            break
        values[root], indices[root] = child_value, child_index
        root = child
    values[root], indices[root] = value, index


@njit(cache=True)
def nearest_outside(clearance, margin, count, chosen, values):  # pragma: no cover - compiled
    """The points of clearance above margin, the count nearest, nearest first.

    The order is by clearance, then index: a stable sort of the points
    above the margin, cut to ``count``.

    Args:
        clearance: (k,) each point's clearance.
        margin: points at or below it are left out.
        count: the most points kept.
        chosen: (>= count,) int64 output: the first m entries are the indices.
        values: (>= count,) work space: their clearances.

    Returns:
        m, the number chosen.
    """
    m = 0
    # A max-heap of the nearest so far, its values beside the indices (no
    # gather in the sift); a later point enters by beating its top.
    for i in range(clearance.shape[0]):
        value = clearance[i]
        if not value > margin:
            continue
        if m < count:
            child = m
            m += 1
            while child > 0:
                parent = (child - 1) // 2
                if value < values[parent]:  # equal: i, the latest index, is the larger
                    break
                values[child], chosen[child] = values[parent], chosen[parent]
                child = parent
            values[child], chosen[child] = value, i
        elif value < values[0]:
            _sift_down(values, chosen, value, i, m)
    for end in range(m - 1, 0, -1):
        value, index = values[end], chosen[end]
        values[end], chosen[end] = values[0], chosen[0]
        _sift_down(values, chosen, value, index, end)
    return m


@njit(cache=True)
def stable_order(values):  # pragma: no cover - compiled
    """(n,) the indices that sort finite values ascending, equal values in index order.

    :func:`nearest_outside` with no margin and no cap (numba's own sorts take
    seconds more to compile).
    """
    n = values.shape[0]
    order = np.empty(n, dtype=np.int64)
    nearest_outside(values, -np.inf, n, order, np.empty(n))
    return order


@njit(cache=True)
def cluster_labels(points, distance):  # pragma: no cover - compiled
    """(k,) cluster of each point: points closer than ``distance`` share one, 0, 1, ... in order.

    The clusters are the connected components of the graph of pairs closer
    than ``distance``; a cluster's label is its rank by its first point.
    """
    k = points.shape[0]
    parent = np.arange(k)
    limit = distance * distance
    # Sweep along the widest axis: a pair at least ``distance`` apart along
    # it is farther than ``distance``, and so is every later one.
    axis = 0
    widest = -1.0
    for a in range(3):
        low, high = np.inf, -np.inf
        for i in range(k):
            low, high = min(low, points[i, a]), max(high, points[i, a])
        if high - low > widest:
            axis, widest = a, high - low
    along = np.empty(k)
    for i in range(k):
        along[i] = points[i, axis]
    order = stable_order(along)
    for a in range(k):
        i = order[a]
        for b in range(a + 1, k):
            j = order[b]
            if points[j, axis] - points[i, axis] >= distance:
                break
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            if dx * dx + dy * dy + dz * dz < limit:
                root_i, root_j = i, j
                while parent[root_i] != root_i:  # path halving keeps the trees shallow
                    parent[root_i] = parent[parent[root_i]]
                    root_i = parent[root_i]
                while parent[root_j] != root_j:
                    parent[root_j] = parent[parent[root_j]]
                    root_j = parent[root_j]
                if root_i != root_j:
                    # The smaller index is the root: a component's root is its first point.
                    parent[max(root_i, root_j)] = min(root_i, root_j)
    labels = np.empty(k, dtype=np.int64)
    count = 0
    for i in range(k):
        root = i
        while parent[root] != root:
            root = parent[root]
        if root == i:
            labels[i] = count
            count += 1
        else:
            labels[i] = labels[root]  # the root comes first: it is the smallest index
    return labels


@njit(cache=True)
def cluster_centroids(points, labels, count):  # pragma: no cover - compiled
    """(count, 3) the mean of each cluster's points."""
    sums = np.zeros((count, 3))
    sizes = np.zeros(count)
    for i in range(points.shape[0]):
        c = labels[i]
        sums[c, 0] += points[i, 0]
        sums[c, 1] += points[i, 1]
        sums[c, 2] += points[i, 2]
        sizes[c] += 1.0
    for c in range(count):
        sums[c, 0] /= sizes[c]
        sums[c, 1] /= sizes[c]
        sums[c, 2] /= sizes[c]
    return sums


@njit(cache=True)
def match_clusters(centroids, previous, gate):  # pragma: no cover - compiled
    """(count,) the last frame's cluster each centroid takes the id of, or -1.

    Greedy, nearest pair first (ties by centroid, then old cluster): each
    old cluster passes its id on once, to a centroid within ``gate`` of it.

    Args:
        centroids: (count, 3) this frame's cluster centroids.
        previous: (p, 3) the last frame's.
        gate: the farthest a cluster moves between frames.
    """
    count, p = centroids.shape[0], previous.shape[0]
    gaps = np.empty(count * p)
    pairs = np.empty(count * p, dtype=np.int64)
    near = 0
    for i in range(count):
        for j in range(p):
            dx = centroids[i, 0] - previous[j, 0]
            dy = centroids[i, 1] - previous[j, 1]
            dz = centroids[i, 2] - previous[j, 2]
            gap = np.sqrt(dx * dx + dy * dy + dz * dz)
            if gap <= gate:
                gaps[near] = gap
                pairs[near] = i * p + j
                near += 1
    order = stable_order(gaps[:near])
    matched = np.full(count, -1, dtype=np.int64)
    taken = np.zeros(p, dtype=np.bool_)
    for a in range(near):
        i, j = divmod(pairs[order[a]], p)
        if matched[i] < 0 and not taken[j]:
            matched[i] = j
            taken[j] = True
    return matched


@njit(cache=True)
def cluster_frame(
    points,
    distance,
    previous,
    previous_ids,
    tracks,
    gate,
    period,
    memory,
    next_id,
    id_range,
    per_cluster,
):  # pragma: no cover - compiled
    """One frame's clusters, their ids and velocities, and the points grouped by cluster.

    Clusters by :func:`cluster_labels`; each keeps the id of the old cluster
    :func:`match_clusters` gives it, and continues its track
    (:func:`~oac_drake.core.compiled.track_kernels.track_clusters`, the
    filtered velocity); the others take new ids from ``next_id`` on (modulo
    ``id_range``), in cluster order, at rest.

    Args:
        points: (k, 3) the frame's points, k >= 1.
        distance: the cluster distance.
        previous: (p, 3) the last frame's centroids.
        previous_ids: (p,) their ids.
        tracks: (p, 6) their filtered positions and velocities.
        gate: the farthest a cluster moves between frames.
        period: the time between frames.
        memory: the tracks' filter memory, in [0, 1) (0: the centroid's
            velocity from the last frame's over ``period``).
        next_id: the first new id.
        id_range: ids are below it.
        per_cluster: a point's id is its cluster's id times this plus its index.

    Returns:
        centroids (c, 3), ids (c,), tracks (c, 6), the next new id, and per
        point, in cluster order (stable): the points (k, 3), their cluster's
        velocity (k, 3), their ids (k,) and their cluster's id (k,).
    """
    k = points.shape[0]
    labels = cluster_labels(points, distance)
    count = 0
    for i in range(k):
        count = max(count, labels[i] + 1)
    centroids = cluster_centroids(points, labels, count)
    ids = np.full(count, -1, dtype=np.int64)
    matched = np.full(count, -1, dtype=np.int64)
    if previous.shape[0]:
        matched = match_clusters(centroids, previous, gate)
        for c in range(count):
            if matched[c] >= 0:
                ids[c] = previous_ids[matched[c]]
    positions, velocities = track_clusters(
        centroids, matched, tracks[:, :3], tracks[:, 3:], period, memory
    )
    fresh = 0
    for c in range(count):
        if ids[c] < 0:
            ids[c] = (next_id + fresh) % id_range
            fresh += 1
    # Grouped by cluster, in frame order within one: a stable counting sort.
    start = np.zeros(count + 1, dtype=np.int64)
    for i in range(k):
        start[labels[i] + 1] += 1
    for c in range(count):
        start[c + 1] += start[c]
    grouped = np.empty((k, 3))
    point_velocities = np.empty((k, 3))
    point_ids = np.empty(k, dtype=np.int64)
    shape_ids = np.empty(k, dtype=np.int64)
    for i in range(k):
        c = labels[i]
        r = start[c]
        start[c] += 1
        for a in range(3):
            grouped[r, a] = points[i, a]
            point_velocities[r, a] = velocities[c, a]
        shape_ids[r] = ids[c]
        point_ids[r] = ids[c] * per_cluster + r
    tracks = np.concatenate((positions, velocities), axis=1)
    return centroids, ids, tracks, next_id + fresh, grouped, point_velocities, point_ids, shape_ids
