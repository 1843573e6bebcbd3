"""Crop and voxel thinning of a point cloud, compiled, Drake's voxels.

Drake's ``PointCloud.VoxelizedDownSample`` bins points into voxels
``floor(p / voxel_size)`` of the cloud's frame and returns each occupied
voxel's centroid. :class:`VoxelThinning` computes the same voxels and
centroids, with the crop to a workspace box, over a dense grid of the box's
voxels held between calls (:mod:`oac_drake.core.compiled.cloud_kernels`):
one vectorized pass gives every point its voxel, a second sums the points
of each voxel. A 320 x 240 cloud costs a fraction of a millisecond where
Drake's crop and downsample take tens (see docs/world.md). A box too large
for a dense grid falls back to Drake's.
"""

from __future__ import annotations

import numpy as np
from pydrake.perception import PointCloud

from oac_drake.core.compiled.cloud_kernels import voxel_cells, voxel_centroids

#: The most voxels a dense grid may have (4 bytes each).
MAX_GRID_VOXELS = 1 << 23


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
        # Work space for clouds of up to _size points, grown on a larger cloud.
        self._size = -1
        self._resize(0)

    def _resize(self, size: int) -> None:
        self._size = size
        self._cells = np.empty(size, dtype=np.int32)
        self._sums = np.zeros((size, 4))  # kept all zero between calls
        self._touched = np.empty(size, dtype=np.int32)
        self._centroids = np.empty((3, size))

    @property
    def compiled(self) -> bool:
        """True when the dense grid is used; False for Drake's crop and downsample."""
        return self._slot is not None

    def thin(self, cloud: PointCloud) -> np.ndarray:
        """(3, k) the centroids of the occupied voxels in the box, in order of first point.

        The array is this object's buffer: the next call overwrites it. Its
        rows are contiguous (one per axis).
        """
        if self._slot is None:
            cropped = cloud.Crop(self._low, self._high)  # type: ignore[arg-type]  # pydrake stub
            thinned = cropped.VoxelizedDownSample(self._voxel).xyzs()
            return np.array(thinned[:, np.isfinite(thinned).all(axis=0)], dtype=np.float64)
        xyzs = np.asarray(cloud.xyzs())  # a view (asarray: the stub types it oddly)
        n = xyzs.shape[1]
        if n > self._size:
            self._resize(n)
        # The (3, n) column-major xyzs as one run of x, y, z: a view, no copy.
        flat = xyzs.ravel(order="F")
        voxel_cells(flat, self._low, self._high, self._voxel, self._first, self._dims, self._cells)
        k = voxel_centroids(
            flat, self._cells[:n], self._slot, self._sums, self._touched, self._centroids
        )
        return self._centroids[:, :k]

    def __call__(self, cloud: PointCloud) -> np.ndarray:
        """(k, 3) the centroids of the occupied voxels in the box, in a new array."""
        return np.ascontiguousarray(self.thin(cloud).T)
