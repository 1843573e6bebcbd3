"""Minimum-jerk reference: waypoints reached, derivatives consistent."""

import numpy as np
import pytest

from oac_drake.core.min_jerk import MinimumJerkPath
from oac_drake.core.rotations import rotation_matrix, rotation_vector
from oac_drake.errors import InvalidInputError
from oac_drake.systems.trajectory_source import MinimumJerkTrajectorySource

WAYPOINTS = np.array([[0.5, -0.2, 0.6], [0.6, 0.1, 0.5], [0.4, 0.3, 0.7]])


def test_passes_through_waypoints_at_rest():
    path = MinimumJerkPath(WAYPOINTS, [1.0, 2.0], start_time=0.5)
    for t, point in zip([0.5, 1.5, 3.5], WAYPOINTS):
        p, v, a = path.evaluate(t)
        np.testing.assert_allclose(p, point, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-9)
    np.testing.assert_allclose(path.evaluate(0.0)[0], WAYPOINTS[0])
    np.testing.assert_allclose(path.evaluate(10.0)[0], WAYPOINTS[-1])


@pytest.mark.parametrize("t", [0.7, 1.2, 2.0, 3.1])
def test_derivatives_match_finite_differences(t):
    path = MinimumJerkPath(WAYPOINTS, [1.0, 2.0], start_time=0.5)
    h = 1e-6
    p_plus, v_plus, _ = path.evaluate(t + h)
    p_minus, v_minus, _ = path.evaluate(t - h)
    _, v, a = path.evaluate(t)
    np.testing.assert_allclose(v, (p_plus - p_minus) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * h), atol=1e-6)


def test_orientation_reference_derivative():
    rotvecs = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.2], [0.3, 0.5, -0.4]])
    source = MinimumJerkTrajectorySource(WAYPOINTS, [1.0, 1.5], orientations=rotvecs)
    assert source.task_dimension == 6
    t, h = 1.7, 1e-6
    R_plus = rotation_matrix(source.reference_at(t + h)[3:6])
    R_minus = rotation_matrix(source.reference_at(t - h)[3:6])
    omega_fd = rotation_vector(R_plus @ R_minus.T) / (2 * h)
    np.testing.assert_allclose(source.reference_at(t)[9:12], omega_fd, atol=1e-6)
    np.testing.assert_allclose(
        rotation_matrix(source.reference_at(2.5)[3:6]), rotation_matrix(rotvecs[-1]), atol=1e-9
    )


def test_rotation_vector_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rotvec = axis * rng.uniform(0.0, np.pi - 1e-3)
        np.testing.assert_allclose(rotation_vector(rotation_matrix(rotvec)), rotvec, atol=1e-9)


def test_rejects_bad_durations():
    with pytest.raises(InvalidInputError, match="durations"):
        MinimumJerkPath(WAYPOINTS, [1.0, -1.0])
    with pytest.raises(InvalidInputError, match="durations"):
        MinimumJerkPath(WAYPOINTS, [1.0])


def test_stacked_equals_evaluate_everywhere():
    path = MinimumJerkPath(WAYPOINTS, [1.0, 2.0], start_time=0.5)
    for t in np.concatenate([[-1.0, 0.5, 1.5, 3.5, 9.0], np.linspace(0.4, 3.6, 97)]):
        np.testing.assert_array_equal(path.stacked(t), np.concatenate(path.evaluate(t)))
    held = path.stacked(10.0)
    held[:] = 0.0  # the caller owns what it gets
    np.testing.assert_array_equal(path.stacked(10.0)[:3], WAYPOINTS[-1])
    single = MinimumJerkPath(WAYPOINTS[:1], [])
    np.testing.assert_array_equal(single.stacked(1.0), np.concatenate(single.evaluate(1.0)))


@pytest.mark.parametrize("start", [float("nan"), float("inf")])
def test_rejects_a_start_time_that_is_not_finite(start):
    with pytest.raises(InvalidInputError, match="start_time"):
        MinimumJerkPath([[0.0], [1.0]], [1.0], start_time=start)


@pytest.mark.parametrize(
    ("waypoints", "durations", "start"),
    [(WAYPOINTS, [1.0, 2.0], 0.5), (WAYPOINTS, [0.3, 0.05], 0.0), (WAYPOINTS[:1], [], 0.2)],
)
def test_drake_trajectory_source_matches_the_python_source(waypoints, durations, start):
    from oac_drake.systems.trajectory_source import MinimumJerkReference

    python = MinimumJerkTrajectorySource(waypoints, durations, start_time=start)
    drake = MinimumJerkReference(waypoints, durations, start_time=start)
    assert drake.end_time == python.end_time
    context = drake.system.CreateDefaultContext()
    port = drake.get_ee_reference_output_port()
    assert port.size() == 9
    # Before the start, across every break, and past the end (the holds).
    for t in np.linspace(start - 1.0, python.end_time + 1.0, 997):
        context.SetTime(t)
        np.testing.assert_allclose(
            port.Eval(context), python.reference_at(t), rtol=1e-12, atol=1e-12
        )
        np.testing.assert_array_equal(drake.reference_at(t), python.reference_at(t))
