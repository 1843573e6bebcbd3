"""Arrays packed into one buffer, and their views inside a kernel.

A numba call pays for every argument it types and unboxes (about 60 ns an
array), so a per-step kernel with a dozen constant and scratch arrays pays
more for passing them than for much of its arithmetic. :class:`PackedArrays`
copies such arrays into one float64 and one int64 buffer once, hands back
views of them for the caller to keep writing through, and a table of where
each one lies; the kernel rebuilds the views (:func:`view_1d` ...) at no
cost beyond a few integer reads.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.errors import InvalidInputError


class PackedArrays:
    """Float and integer arrays in two contiguous buffers, with their layout table.

    Args:
        floats: the float arrays, in the order the kernel reads them.
        ints: the integer arrays, in that order after the floats.

    Attributes:
        floats: (F,) float64, every float array one after the other.
        ints: (I,) int64, the integer arrays the same way.
        layout: (len(floats) + len(ints), 4) int64: each array's offset in
            its buffer and its shape, padded with 1s to three dimensions.
        views: the arrays as views of the buffers, in the order given.
    """

    def __init__(self, floats: list[np.ndarray], ints: list[np.ndarray]):
        arrays = [np.asarray(a, dtype=float) for a in floats]
        arrays += [np.asarray(a, dtype=np.int64) for a in ints]
        if any(a.ndim > 3 for a in arrays):
            raise InvalidInputError("only arrays of one to three dimensions are packed")
        self.layout = np.ones((len(arrays), 4), dtype=np.int64)
        sizes = {np.float64: 0, np.int64: 0}
        for i, a in enumerate(arrays):
            kind = a.dtype.type
            self.layout[i, 0] = sizes[kind]
            self.layout[i, 1 : 1 + a.ndim] = a.shape if a.ndim else (1,)
            sizes[kind] += max(a.size, 1)
        self.floats = np.zeros(sizes[np.float64])
        self.ints = np.zeros(sizes[np.int64], dtype=np.int64)
        self.views = []
        for i, a in enumerate(arrays):
            buffer = self.floats if a.dtype.type is np.float64 else self.ints
            start = self.layout[i, 0]
            view = buffer[start : start + a.size].reshape(a.shape)
            view[...] = a
            self.views.append(view)


@njit(cache=True, inline="always")
def view_1d(buffer, layout, i):
    """Array i of a :class:`PackedArrays` buffer as a 1-D view."""
    start = layout[i, 0]
    return buffer[start : start + layout[i, 1]]


@njit(cache=True, inline="always")
def view_2d(buffer, layout, i):
    """Array i of a :class:`PackedArrays` buffer as a 2-D view."""
    start, a, b = layout[i, 0], layout[i, 1], layout[i, 2]
    return buffer[start : start + a * b].reshape((a, b))


@njit(cache=True, inline="always")
def view_3d(buffer, layout, i):
    """Array i of a :class:`PackedArrays` buffer as a 3-D view."""
    start, a, b, c = layout[i, 0], layout[i, 1], layout[i, 2], layout[i, 3]
    return buffer[start : start + a * b * c].reshape((a, b, c))
