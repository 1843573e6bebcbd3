"""The checks of the controllers' update, compiled: one call per check.

The FAULT checks first, then the speed check (:func:`first_over_speed`).

:func:`~oac_drake.core.validation.all_finite` reduces each array with a
numpy call (about 1 µs each on arrays of 7 to 21 numbers); these kernels
take the arrays of one check in a single call. Like ``all_finite`` they test
that a sum of the entries is finite, which it is exactly when every entry is
(a NaN or an infinity anywhere makes it NaN or infinite), or for finite
entries whose sum overflows beyond ~1e308, treated as non-finite as well.
The sum runs entry by entry, where numpy's is pairwise: the two differ only
on sums within a rounding of the overflow threshold.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: The codes of a step that runs these checks itself (``ArmController.checks_in_step``):
#: stepped, refused a non-finite input (nothing written), or wrote a non-finite output.
STEPPED, NONFINITE_INPUT, NONFINITE_OUTPUT = 0, 1, 2


@njit(cache=True)
def _sum_into(total: float, values: np.ndarray) -> float:
    for value in values.ravel():
        total += value
    return total


@njit(cache=True)
def inputs_finite(
    state: np.ndarray,
    reference: np.ndarray,
    g: np.ndarray,
    error_rate: np.ndarray,
    jacobian: np.ndarray,
) -> bool:
    """Whether the state, the reference and the active rows are all finite.

    Args:
        state: (2n,) the arm's [q; v].
        reference: (3m,) the end-effector reference.
        g: (c,) the active rows' constraint values.
        error_rate: (c,) their error rates.
        jacobian: (c, n) their Jacobian rows.
    """
    total = _sum_into(0.0, state)
    total = _sum_into(total, reference)
    total = _sum_into(total, g)
    total = _sum_into(total, error_rate)
    total = _sum_into(total, jacobian)
    return math.isfinite(total)


@njit(cache=True)
def spans_finite(x: np.ndarray, spans: np.ndarray) -> bool:
    """Whether the entries of ``x`` in the spans ``[start, stop)`` are all finite.

    Args:
        x: (N,) the packed state.
        spans: (s, 2) start and stop of each span.
    """
    total = 0.0
    for i in range(spans.shape[0]):
        for j in range(spans[i, 0], spans[i, 1]):
            total += x[j]
    return math.isfinite(total)


@njit(cache=True)
def sum_finite(values: np.ndarray) -> bool:
    """Whether the entries of the 1-D ``values`` sum to a finite number (see the module)."""
    return math.isfinite(_sum_into(0.0, values))


@njit(cache=True)
def first_over_speed(state: np.ndarray, rates: np.ndarray, limits: np.ndarray) -> int:
    """The first joint whose rate is over its velocity limit, or -1 when none is.

    Args:
        state: (2n,) the arm's [q; v].
        rates: (n,) int64, where each joint's rate is in ``state``.
        limits: (n,) the velocity limits, +inf for a joint without one.
    """
    for i in range(rates.shape[0]):
        if abs(state[rates[i]]) > limits[i]:
            return i
    return -1
