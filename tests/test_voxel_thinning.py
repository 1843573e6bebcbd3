"""VoxelThinning gives Drake's VoxelizedDownSample of the cropped cloud."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.perception import PointCloud

from oac_drake.systems import voxel_thinning
from oac_drake.systems.voxel_thinning import VoxelThinning

LOW, HIGH = np.array([-1.0, -0.8, 0.05]), np.array([1.0, 1.0, 1.6])


def _cloud(seed: int = 0) -> PointCloud:
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-1.3, 1.8, (3, 40_000)).astype(np.float32)
    xyz[:, :40] = np.nan  # pixels without a return
    xyz[2, 40:80] = np.inf
    cloud = PointCloud(xyz.shape[1])
    cloud.mutable_xyzs()[:] = xyz
    return cloud


def _drake(cloud: PointCloud, voxel: float) -> np.ndarray:
    cropped = cloud.Crop(LOW.astype(np.float32), HIGH.astype(np.float32))
    return cropped.VoxelizedDownSample(voxel).xyzs().T.astype(float)


def _sorted(points: np.ndarray) -> np.ndarray:
    return points[np.lexsort(points.T)]


@pytest.mark.parametrize("voxel", [0.02, 0.05])
def test_the_same_voxels_and_centroids_as_drake(voxel):
    thinning = VoxelThinning(LOW, HIGH, voxel)
    assert thinning.compiled
    cloud = _cloud()
    mine, drake = thinning(cloud), _drake(cloud, voxel)
    assert mine.shape == drake.shape and mine.shape[0] > 1000
    np.testing.assert_allclose(_sorted(mine), _sorted(drake), atol=1e-6)
    # The grid is clean after a call: a second cloud gives its own voxels only.
    other = _cloud(seed=1)
    np.testing.assert_allclose(_sorted(thinning(other)), _sorted(_drake(other, voxel)), atol=1e-6)


def test_a_box_too_large_for_a_grid_uses_drakes(monkeypatch):
    monkeypatch.setattr(voxel_thinning, "MAX_GRID_VOXELS", 1000)
    thinning = VoxelThinning(LOW, HIGH, 0.02)
    assert not thinning.compiled
    cloud = _cloud()
    np.testing.assert_allclose(_sorted(thinning(cloud)), _sorted(_drake(cloud, 0.02)), atol=1e-6)
