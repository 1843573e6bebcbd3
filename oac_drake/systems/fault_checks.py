"""The numpy reference of the controllers' FAULT checks, and the packed state's spans."""

from __future__ import annotations

import numpy as np

from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.validation import all_finite


def numpy_inputs_finite(state, reference, g, error_rate, jacobian) -> bool:
    """:func:`~oac_drake.core.compiled.finite_kernels.inputs_finite` on the numpy path."""
    return all_finite(state, reference, g, error_rate, jacobian)


def numpy_spans_finite(x: np.ndarray, spans: np.ndarray) -> bool:
    """:func:`~oac_drake.core.compiled.finite_kernels.spans_finite` on the numpy path."""
    return all_finite(*[x[start:stop] for start, stop in spans])


def merged_spans(parts) -> tuple[slice, ...]:
    """The slices ``parts`` with adjacent ones merged: fewer reductions per step."""
    merged: list[slice] = []
    for part in sorted(parts, key=lambda p: p.start):
        if merged and merged[-1].stop == part.start:
            merged[-1] = slice(merged[-1].start, part.stop)
        else:
            merged.append(part)
    return tuple(merged)


def read_only_none(n: int) -> ActiveConstraints:
    """An empty ActiveConstraints with write-protected arrays, as the numpy path shares."""
    none = ActiveConstraints.none(n)
    for array in none[:8]:
        array.setflags(write=False)
    return none
