"""ObstacleSet validation and defaults."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError, OacDrakeError

CENTERS = np.array([[0.5, 0.0, 0.5], [0.0, 0.4, 0.8]])


def _make(**overrides):
    kwargs = {"centers": CENTERS, "soi_radii": np.array([0.2, 0.15])}
    kwargs.update(overrides)
    return ObstacleSet(**kwargs)


def _raises(field, **overrides):
    with pytest.raises(InvalidInputError) as info:
        _make(**overrides)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, OacDrakeError)
    assert field in str(info.value), str(info.value)
    return str(info.value)


@pytest.mark.parametrize("soi", [0.0, -0.1, np.array([0.2, 0.0]), np.array([-1.0, 0.2])])
def test_nonpositive_soi_radius(soi):
    _raises("soi_radii", soi_radii=soi)


@pytest.mark.parametrize("physical", [np.array([0.0, 0.1]), np.array([0.1, -0.05])])
def test_nonpositive_physical_radius(physical):
    _raises("physical_radii", physical_radii=physical)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_centres(bad):
    centers = CENTERS.copy()
    centers[1, 2] = bad
    _raises("centers", centers=centers)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_velocities(bad):
    velocities = np.zeros((2, 3))
    velocities[0, 1] = bad
    _raises("velocities", velocities=velocities)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_radii(bad):
    _raises("soi_radii", soi_radii=np.array([0.2, bad]))
    _raises("physical_radii", physical_radii=np.array([bad, 0.1]))


@pytest.mark.parametrize(
    ("field", "overrides"),
    [
        ("centers", {"centers": np.zeros(3)}),
        ("centers", {"centers": np.zeros((2, 2))}),
        ("centers", {"centers": np.zeros((2, 3, 1))}),
        ("velocities", {"velocities": np.zeros((1, 3))}),
        ("velocities", {"velocities": np.zeros((2, 2))}),
        ("soi_radii", {"soi_radii": np.array([0.2, 0.2, 0.2])}),
        ("soi_radii", {"soi_radii": np.full((2, 1), 0.2)}),
        ("physical_radii", {"physical_radii": np.array([0.1])}),
        ("ids", {"ids": np.array([0, 1, 2])}),
        ("ids", {"ids": np.array([0.0, 1.0])}),
    ],
)
def test_wrong_shapes_or_types(field, overrides):
    _raises(field, **overrides)


def test_physical_radius_larger_than_soi():
    message = _raises("physical", physical_radii=np.array([0.1, 0.2]))
    assert "SOI" in message
    assert "obstacle 1" in message


def test_duplicate_ids():
    message = _raises("ids", ids=np.array([3, 3]))
    assert "unique" in message


def test_defaults_and_broadcast():
    obstacles = ObstacleSet(CENTERS, soi_radii=0.25)
    assert obstacles.count == 2
    np.testing.assert_array_equal(obstacles.velocities, np.zeros((2, 3)))
    np.testing.assert_array_equal(obstacles.soi_radii, [0.25, 0.25])
    np.testing.assert_array_equal(obstacles.physical_radii, [0.25, 0.25])
    np.testing.assert_array_equal(obstacles.ids, [0, 1])
    assert obstacles.ids.dtype == np.int64


def test_one_physical_radius_for_all_as_for_the_soi():
    obstacles = ObstacleSet(CENTERS, soi_radii=0.25, physical_radii=0.05)
    np.testing.assert_array_equal(obstacles.physical_radii, [0.05, 0.05])
    _raises("physical_radii", physical_radii=-0.05)


def test_physical_equal_to_soi_and_custom_ids_accepted():
    obstacles = _make(
        physical_radii=np.array([0.2, 0.1]),
        velocities=[[0.1, 0, 0], [0, 0, -0.2]],
        ids=[7, 2],
    )
    np.testing.assert_array_equal(obstacles.physical_radii, [0.2, 0.1])
    np.testing.assert_array_equal(obstacles.ids, [7, 2])
    np.testing.assert_array_equal(obstacles.velocities[1], [0, 0, -0.2])


def test_values_are_copied_and_read_only():
    centers = CENTERS.copy()
    obstacles = ObstacleSet(centers, soi_radii=0.2)
    centers[0, 0] = 99.0
    assert obstacles.centers[0, 0] == 0.5
    for array in (
        obstacles.centers,
        obstacles.velocities,
        obstacles.soi_radii,
        obstacles.physical_radii,
        obstacles.ids,
    ):
        with pytest.raises(ValueError):
            array[0] = 1


def test_empty_set():
    empty = ObstacleSet.empty()
    assert empty.count == 0
    assert empty.centers.shape == (0, 3)
    assert empty.velocities.shape == (0, 3)
    assert empty.soi_radii.shape == (0,)
    assert empty.ids.shape == (0,)


def test_moved_keeps_the_rest_and_checks_the_centres():
    base = ObstacleSet(
        np.zeros((3, 3)), np.ones((3, 3)), [0.1, 0.2, 0.3], [0.05, 0.1, 0.2], ids=[4, 5, 6]
    )
    moved = base.moved(np.full((2, 3), 2.0), np.array([True, False, True]))
    np.testing.assert_array_equal(moved.ids, [4, 6])
    np.testing.assert_array_equal(moved.soi_radii, [0.1, 0.3])
    np.testing.assert_array_equal(moved.centers, np.full((2, 3), 2.0))
    assert not moved.centers.flags.writeable
    with pytest.raises(InvalidInputError, match="centers"):
        base.moved(np.array([[np.nan, 0.0, 0.0], [0, 0, 0], [0, 0, 0]]))


def test_static_flag_of_sets_and_moved_sets():
    still = ObstacleSet(np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]]), soi_radii=0.2)
    assert still.static
    moving = ObstacleSet(still.centers, velocities=[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    assert not moving.static
    assert moving.moved(moving.centers[:1] + 0.1, np.array([0])).static  # the still one only
    assert not moving.moved(moving.centers + 0.1).static


def test_moved_refuses_an_index_that_repeats_an_obstacle():
    obstacles = ObstacleSet(np.zeros((2, 3)), soi_radii=0.1, ids=[10, 11])
    with pytest.raises(InvalidInputError, match="repeat"):
        obstacles.moved(np.zeros((2, 3)), np.array([0, 0]))
    kept = obstacles.moved(np.ones((1, 3)), np.array([False, True]))
    assert kept.ids.tolist() == [11]


@pytest.mark.parametrize("ids", [[-1, 3], [2**40, 0]])
def test_ids_outside_the_exact_key_range_are_refused(ids):
    with pytest.raises(InvalidInputError, match=r"\[0, 2\*\*40\)"):
        ObstacleSet(np.zeros((2, 3)), soi_radii=0.1, ids=ids)


def test_pair_keys_are_distinct_where_the_old_keys_collided():
    from oac_drake.core.obstacles import pair_keys

    # link * 1_000_003 + id + 1 gave (2, 2000006) and (4, 0) one key.
    keys = pair_keys(np.array([2, 4, 0, 6]), np.array([2000006, 0, 0, 2**40 - 1]))
    assert np.unique(keys).size == 4 and np.all(keys > 0)
    assert keys[-1] == (2**40 - 1) * 1024 + 7  # exact in float64


def test_deepcopy_shares_the_immutable_set():
    # Drake copies abstract values with deepcopy each update: the set is shared,
    # which is safe because none of its arrays can be written.
    import copy

    obstacles = ObstacleSet(np.zeros((2, 3)), soi_radii=0.1)
    assert copy.deepcopy(obstacles) is obstacles
    for name in ("centers", "velocities", "soi_radii", "physical_radii", "ids", "shape_ids"):
        with pytest.raises(ValueError):
            getattr(obstacles, name)[...] = 1.0
