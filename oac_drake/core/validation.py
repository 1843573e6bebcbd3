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


def per_joint(value, default, n: int, name: str) -> np.ndarray:
    """``value`` (a scalar or n values) as a finite n-vector; ``default`` if None.

    Args:
        value: a scalar, n values, or None.
        default: what None stands for (a scalar or n values).
        n: the number of joints.
        name: the parameter's name, for the message.

    Returns:
        A new (n,) float array.

    Raises:
        InvalidInputError: naming ``name`` when the value is not numeric, has
            another size, or is not finite.
    """
    chosen = default if value is None else value
    try:
        array = np.asarray(chosen, dtype=float)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f"{name} must be a scalar or {n} numbers; got {value!r}") from error
    if array.ndim > 1 or (array.ndim == 1 and array.size != n):
        raise InvalidInputError(f"{name} must be a scalar or {n} values; got {value!r}")
    if not np.isfinite(array).all():
        raise InvalidInputError(f"{name} must be finite; got {value!r}")
    return np.broadcast_to(array, (n,)).copy()


def check_optional_period(period) -> None:
    """Refuses a control period that is neither None (the scenario's) nor finite and > 0.

    Raises:
        InvalidInputError: naming the value and what is allowed.
    """
    if period is not None and not (
        isinstance(period, (int, float)) and math.isfinite(period) and period > 0
    ):
        raise InvalidInputError(
            f"period must be None (the scenario's) or a finite number > 0 [s]; got {period!r}"
        )


def check_joint_settings(
    config, names: tuple[str, ...], n: int, *, positive: tuple[str, ...] = ()
) -> None:
    """Each setting ``names`` of ``config`` is None, a scalar, or n finite values.

    Those in ``positive`` must be > 0; ``posture_kp`` and ``posture_kd`` >= 0.

    Raises:
        InvalidInputError: naming the setting, what it must be and its value.
    """
    for name in names:
        value = getattr(config, name)
        if value is None:
            continue
        array = np.asarray(value, float)
        if array.ndim > 1 or (array.ndim == 1 and array.size != n):
            raise InvalidInputError(f"{name} must be a scalar or {n} values; got {value!r}")
        if not np.isfinite(array).all():
            raise InvalidInputError(f"{name} must be finite; got {value!r}")
        if name in positive and np.any(array <= 0):
            raise InvalidInputError(f"{name} must be > 0; got {value!r}")
        if name in ("posture_kp", "posture_kd") and np.any(array < 0):
            raise InvalidInputError(f"{name} must be >= 0; got {value!r}")
