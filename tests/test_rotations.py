"""rotation_vector: accurate at every angle, near 0 and near pi included."""

import numpy as np
import pytest

from oac_drake.core.rotations import rotation_matrix, rotation_vector


@pytest.mark.parametrize(
    "gap", [0.0, 1e-9, 5e-7, 1.1e-6, 2e-6, 1e-5, 1e-4, 1e-2, np.pi - 1e-3, np.pi - 1e-8]
)
def test_round_trip_at_angle_pi_minus_gap(gap):
    rng = np.random.default_rng(7)
    for _ in range(100):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rotvec = axis * (np.pi - gap)
        back = rotation_vector(rotation_matrix(rotvec))
        if gap == 0.0:  # a half turn: the axis and its opposite are the same rotation
            assert min(np.linalg.norm(back - rotvec), np.linalg.norm(back + rotvec)) < 1e-7
        else:
            np.testing.assert_allclose(back, rotvec, atol=1e-7)
        np.testing.assert_allclose(rotation_matrix(back), rotation_matrix(rotvec), atol=1e-12)


def test_identity_is_the_zero_vector():
    np.testing.assert_array_equal(rotation_vector(np.eye(3)), np.zeros(3))


def test_a_rotation_path_gives_rotation_path_point_bit_for_bit():
    """The segment constants made once change no bit of the path's points."""
    from oac_drake.core.rotations import RotationPath, rotation_path_point

    rng = np.random.default_rng(4)
    waypoints = rng.normal(scale=1.5, size=(4, 3))
    path = RotationPath(waypoints)
    for s in np.concatenate([np.linspace(0.0, 3.5, 301), [0.0, 1.0, 2.0, 3.0]]):
        s_dot, s_ddot = rng.normal(size=2)
        for ours, theirs in zip(
            path.point(s, s_dot, s_ddot), rotation_path_point(waypoints, s, s_dot, s_ddot)
        ):
            np.testing.assert_array_equal(ours, theirs)
    single = RotationPath(waypoints[:1])
    np.testing.assert_array_equal(single.point(0.3, 1.0, 1.0)[0], waypoints[0])
