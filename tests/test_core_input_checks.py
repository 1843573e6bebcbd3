"""Bad arguments to the core objects and the constraint system: our errors, naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.sphere_cover import sphere_cover
from oac_drake.errors import InvalidInputError
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: ObstacleSet([[0.0, 0.0, 0.0]], soi_radii="a"), "soi_radii"),
        (lambda: ObstacleSet([[0.0, 0.0, 0.0]], soi_radii=-1.0), "soi_radii"),
        (lambda: ObstacleSet(np.zeros((2, 3)), soi_radii=[0.1, [0.2]]), "soi_radii"),
        (lambda: ObstacleSet(np.zeros((2, 3)), ids=[[1, 2], [3]]), "ids"),
        (lambda: ObstacleSet(np.zeros((2, 3)), shape_ids=[[1, 2], [3]]), "shape_ids"),
        (lambda: ObstacleSet([[0.0, 0.0, 0.0]]).moved_along("abc"), "along a path"),
        (lambda: ObstacleSet([[0.0, 0.0, 0.0]]).moved_along(np.zeros((2, 2, 3))), r"\(T, 1, 3\)"),
        (lambda: sphere_cover("box", "abc"), "size"),
        (lambda: sphere_cover("box", [0.1, 0.1, 0.1], None), "cover margin"),
        (lambda: sphere_cover("box", [0.1, 0.1, 0.1], "x"), "cover margin"),
    ],
)
def test_core_objects_name_the_bad_field(build, field):
    with pytest.raises(InvalidInputError, match=field):
        build()


def test_a_numpy_zero_d_margin_is_a_number():
    assert sphere_cover("box", [0.1, 0.1, 0.1], np.array(0.01)).radii.size > 0


def test_one_soi_radius_for_all_still_broadcasts():
    obstacles = ObstacleSet(np.zeros((3, 3)), soi_radii=0.2)
    np.testing.assert_array_equal(obstacles.soi_radii, [0.2, 0.2, 0.2])


@pytest.mark.parametrize(
    "settings, field",
    [
        ({"task_dimension": "x"}, "task_dimension"),
        ({"task_dimension": 3.5}, "task_dimension"),  # would have made 3.5 rows
        ({"task_dimension": -10}, "task_dimension"),  # would have made 17 rows for 7 joints
        ({"task_dimension": 8}, "task_dimension"),
        ({"influence_distance": None}, "influence_distance"),
        ({"influence_distance": "a"}, "influence_distance"),
        ({"prune_margin": "a"}, "prune_margin"),
        ({"extra_rows": [1]}, "row sources"),
        ({"extra_rows": 5}, "extra_rows"),
        ({"max_rows": True}, "max_rows"),
    ],
)
def test_the_constraint_system_names_the_bad_setting(arm, settings, field):
    with pytest.raises(InvalidInputError, match=field):
        ObstacleConstraintSystem(arm, **settings)


def test_no_extra_rows_may_be_given_as_none(arm):
    assert ObstacleConstraintSystem(arm, extra_rows=None).max_rows == 4
    assert ObstacleConstraintSystem(arm, task_dimension=6).max_rows == 1
