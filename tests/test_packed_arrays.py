"""Arrays packed into one buffer: the kernel's views are the arrays, and writes go through."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled.packed import PackedArrays, view_1d, view_2d, view_3d
from oac_drake.errors import InvalidInputError

_VIEWS = {1: view_1d, 2: view_2d, 3: view_3d}
_shapes = st.lists(st.integers(1, 5), min_size=1, max_size=3).map(tuple)


@settings(max_examples=40, deadline=None)
@given(
    float_shapes=st.lists(_shapes, min_size=1, max_size=6),
    int_shapes=st.lists(_shapes, max_size=3),
)
def test_each_view_is_its_array_and_shares_the_buffer(float_shapes, int_shapes):
    rng = np.random.default_rng(len(float_shapes) * 7 + len(int_shapes))
    floats = [rng.normal(size=shape) for shape in float_shapes]
    ints = [rng.integers(-9, 9, size=shape) for shape in int_shapes]
    packed = PackedArrays(floats, ints)
    for i, original in enumerate(floats + ints):
        buffer = packed.floats if i < len(floats) else packed.ints
        inside = _VIEWS[original.ndim](buffer, packed.layout, i)
        np.testing.assert_array_equal(inside, original)
        np.testing.assert_array_equal(packed.views[i], original)
        packed.views[i].flat[-1] = 42  # the caller's view and the kernel's are one memory
        assert _VIEWS[original.ndim](buffer, packed.layout, i).flat[-1] == 42


def test_arrays_of_four_dimensions_are_refused():
    with pytest.raises(InvalidInputError, match="one to three"):
        PackedArrays([np.zeros((1, 1, 1, 1))], [])
