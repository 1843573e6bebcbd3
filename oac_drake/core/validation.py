"""Argument checks shared by the numpy core. They run at API boundaries only."""

from __future__ import annotations

import math

import numpy as np

from oac_drake.errors import InvalidInputError


def as_array(value, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """Returns ``value`` as a finite float array of ``shape`` (None = any length).

    Raises:
        InvalidInputError: naming ``name``, the expected and the actual shape, or
            the first non-finite entry.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f"{name} must be numeric; got {value!r}") from error
    if array.ndim != len(shape) or any(
        want is not None and have != want for have, want in zip(array.shape, shape)
    ):
        expected = "x".join("k" if s is None else str(s) for s in shape) or "scalar"
        raise InvalidInputError(f"{name} must have shape {expected}; got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise InvalidInputError(
            f"{name} must be finite; entry {tuple(int(i) for i in bad)} is {array[tuple(bad)]}"
        )
    return array


def all_finite(*arrays: np.ndarray) -> bool:
    """True if no entry of the arrays is NaN or infinite (for the per-step path).

    One reduction per array: a sum is finite exactly when every term is, but
    for a sum of finite values beyond ~1e308, which no state or reference here
    reaches and which is treated as non-finite too.
    """
    total = 0.0
    for array in arrays:
        total += np.add.reduce(array, axis=None)
    return math.isfinite(total)


def as_positive(value, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """Like :func:`as_array`, and every entry must be > 0."""
    array = as_array(value, name, shape)
    if np.any(array <= 0.0):
        bad = np.argwhere(array <= 0.0)[0]
        raise InvalidInputError(
            f"{name} must be > 0; entry {tuple(int(i) for i in bad)} is {array[tuple(bad)]}"
        )
    return array
