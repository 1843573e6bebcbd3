"""Crop and voxel thinning of a point cloud in one compiled pass, Drake's voxels.

Drake's ``PointCloud.VoxelizedDownSample`` bins points into voxels
``floor(p / voxel_size)`` of the cloud's frame and returns each occupied
voxel's centroid. :class:`VoxelThinning` computes the same voxels and
centroids, with the crop to a workspace box in the same pass, over a dense
grid of the box's voxels held between calls: a 320 x 240 cloud costs about
a millisecond where Drake's crop and downsample take tens (see
docs/world.md). A box too large for a dense grid falls back to Drake's.
"""

from __future__ import annotations

import numba
import numpy as np
from pydrake.perception import PointCloud

#: The most voxels a dense grid may have (4 bytes each).
MAX_GRID_VOXELS = 1 << 23


@numba.njit(cache=True)
def _crop_and_thin(xyz, low, high, voxel, first, dims, slot):  # pragma: no cover - compiled
    n = xyz.shape[1]
    sums = np.empty((n, 3))
    counts = np.empty(n)
    touched = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        x, y, z = xyz[0, i], xyz[1, i], xyz[2, i]
        # NaN fails every comparison, so non-finite points are dropped here.
        inside = low[0] <= x <= high[0] and low[1] <= y <= high[1] and low[2] <= z <= high[2]
        if not inside:
            continue
        ix = int(np.floor(x / voxel)) - first[0]
        iy = int(np.floor(y / voxel)) - first[1]
        iz = int(np.floor(z / voxel)) - first[2]
        cell = (ix * dims[1] + iy) * dims[2] + iz
        s = slot[cell]
        if s < 0:
            s = k
            slot[cell] = k
            touched[k] = cell
            sums[k, 0] = 0.0
            sums[k, 1] = 0.0
            sums[k, 2] = 0.0
            counts[k] = 0.0
            k += 1
        sums[s, 0] += x
        sums[s, 1] += y
        sums[s, 2] += z
        counts[s] += 1.0
    out = np.empty((k, 3))
    for j in range(k):
        out[j, 0] = sums[j, 0] / counts[j]
        out[j, 1] = sums[j, 1] / counts[j]
        out[j, 2] = sums[j, 2] / counts[j]
        slot[touched[j]] = -1  # the grid is clean for the next call
    return out


class VoxelThinning:
    """The points of a cloud in a box, one per occupied voxel (its points' centroid).

    Args:
        low: (3,) the box's lower corner [m].
        high: (3,) its upper corner [m].
        voxel_size: the voxels' edge [m].
    """

    def __init__(self, low: np.ndarray, high: np.ndarray, voxel_size: float):
        """Allocates the dense grid of the box's voxels (if it is small enough)."""
        self._low = np.asarray(low, dtype=np.float64)
        self._high = np.asarray(high, dtype=np.float64)
        self._voxel = float(voxel_size)
        self._first = np.floor(self._low / self._voxel).astype(np.int64)
        self._dims = np.floor(self._high / self._voxel).astype(np.int64) - self._first + 1
        cells = int(np.prod(self._dims))
        self._slot = np.full(cells, -1, dtype=np.int32) if cells <= MAX_GRID_VOXELS else None

    @property
    def compiled(self) -> bool:
        """True when the dense grid is used; False for Drake's crop and downsample."""
        return self._slot is not None

    def __call__(self, cloud: PointCloud) -> np.ndarray:
        """(k, 3) the centroids of the occupied voxels in the box, in no set order."""
        if self._slot is None:
            cropped = cloud.Crop(self._low, self._high)  # type: ignore[arg-type]  # pydrake stub
            thinned = cropped.VoxelizedDownSample(self._voxel).xyzs().T
            return np.asarray(thinned[np.isfinite(thinned).all(axis=1)], dtype=np.float64)
        return _crop_and_thin(
            cloud.xyzs(), self._low, self._high, self._voxel, self._first, self._dims, self._slot
        )
