"""The rotation kernels against the numpy rotation helpers they compile."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled.rotation_kernels import rotation_matrix_into, rotation_vector_into
from oac_drake.core.rotations import rotation_matrix, rotation_vector

# Angles over the branches: none (< 1e-12), the small-angle skew (< 1e-9),
# the skew form, and near pi, where the axis comes from the symmetric part.
ANGLES = st.one_of(
    st.floats(0.0, 1e-12),
    st.floats(1e-12, 1e-9),
    st.floats(1e-9, 3.0),
    st.floats(3.0, math.pi),
    st.just(math.pi),
)


def _axis(data):
    direction = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
    norm = np.linalg.norm(direction)
    return direction / norm if norm > 1e-3 else np.array([0.0, 0.0, 1.0])


@settings(max_examples=300, deadline=None)
@given(data=st.data(), angle=ANGLES)
def test_the_rotation_matrix_kernel_is_rodrigues_formula(data, angle):
    rotvec = angle * _axis(data)
    out = np.empty((3, 3))
    rotation_matrix_into(rotvec, out)
    np.testing.assert_allclose(out, rotation_matrix(rotvec), rtol=0, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), angle=ANGLES)
def test_the_rotation_vector_kernel_is_the_log_map(data, angle):
    R = rotation_matrix(angle * _axis(data))
    out = np.empty(3)
    rotation_vector_into(R, out)
    expected = rotation_vector(R)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    # and it is the rotation's: exp(log R) = R
    np.testing.assert_allclose(rotation_matrix(out), R, rtol=0, atol=1e-9)
