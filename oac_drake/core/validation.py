"""Argument checks shared by the numpy core. They run at API boundaries only."""

from __future__ import annotations

import math
import numbers
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike

from oac_drake.errors import InvalidInputError, excerpt

_Config = TypeVar("_Config")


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

    A bool is refused: True would pass as a period of 1 s.

    Raises:
        InvalidInputError: naming the value and what is allowed.
    """
    if period is not None and not (_is_real(period) and _finite(period) and period > 0):
        raise InvalidInputError(
            f"period must be None (the scenario's) or a finite number > 0 [s]; got {period!r}"
        )


def config_or_default(config: object, config_class: type[_Config]) -> _Config:
    """A controller's ``config``: ``config_class()`` if None, else it, checked to be one.

    A dict or another controller's config would otherwise fail later on a
    missing attribute.

    Raises:
        InvalidInputError: naming the expected class and what was given.
    """
    if config is None:
        return config_class()
    if not isinstance(config, config_class):
        raise InvalidInputError(
            f"config must be None (the defaults) or an instance of {config_class.__name__}; "
            f"got {type(config).__name__}: {excerpt(config)}"
        )
    return config


def task_dimension(value) -> int:
    """A config's ``task_dimension``, checked: 3 or 6, and None (not set) as 3.

    Raises:
        InvalidInputError: naming the value and what is allowed.
    """
    m = 3 if value is None else value
    if not isinstance(m, numbers.Integral) or isinstance(m, bool) or m not in (3, 6):
        raise InvalidInputError(f"task_dimension must be 3 or 6; got {excerpt(value)}")
    return int(m)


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


def _is_real(value) -> bool:
    """A real number, numpy's included; not a bool (True would pass as 1)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _allowed(kind: str, low, high, low_open: bool, high_open: bool, unit: str) -> str:
    """The words of what a number check allows, e.g. "a finite number in (0, 2)"."""
    if low is not None and high is not None:
        text = f"{kind} in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    elif low is not None:
        text = f"{kind} {'>' if low_open else '>='} {low}"
    elif high is not None:
        text = f"{kind} {'<' if high_open else '<='} {high}"
    else:
        text = kind
    return f"{text} [{unit}]" if unit else text


def _finite(number) -> bool:
    try:
        return math.isfinite(number)
    except OverflowError:  # an int beyond the floats
        return False


def _within(number, low, high, low_open: bool, high_open: bool) -> bool:
    return (low is None or (number > low if low_open else number >= low)) and (
        high is None or (number < high if high_open else number <= high)
    )


def check_number(
    value,
    name: str,
    *,
    low=None,
    high=None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    unit: str = "",
) -> None:
    """Refuses ``value`` unless it is one finite real number within the bounds.

    ``integer``: it must be an int (numpy's too); 4.0 is refused, as OSQP and
    the row counts refuse it. A bound of None is no bound.

    Raises:
        InvalidInputError: naming ``name``, what is allowed and the value.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:  # numpy's 0-d array: its number
        value = value.item()
    ok = _is_real(value) and (isinstance(value, numbers.Integral) if integer else _finite(value))
    if not (ok and _within(value, low, high, low_open, high_open)):
        kind = "an integer" if integer else "a finite number"
        allowed = _allowed(kind, low, high, low_open, high_open, unit)
        raise InvalidInputError(f"{name} must be {allowed}; got {excerpt(value)}")


def check_numbers(value, name: str, *, low=None, low_open: bool = False, unit: str = "") -> None:
    """Refuses ``value`` unless it is a number or a flat list of them, finite and within bounds.

    For a per-joint setting checked before the arm is known: its length is
    the arm's check.

    Raises:
        InvalidInputError: naming ``name``, what is allowed and the value.
    """
    entries = value if isinstance(value, (list, tuple)) else [value]
    if isinstance(value, np.ndarray):  # a nested array is refused below: not a flat list
        entries = list(value) if value.ndim == 1 else [value.item() if value.ndim == 0 else value]
    for entry in entries:
        if not (_is_real(entry) and _finite(entry) and _within(entry, low, None, low_open, False)):
            allowed = _allowed("a finite number", low, None, low_open, False, unit)
            raise InvalidInputError(
                f"{name} must be {allowed} or a list of them (one per joint); got {excerpt(value)}"
            )


def check_flag(value, name: str) -> None:
    """Refuses ``value`` unless it is True or False (None or 0 would pass as false).

    Raises:
        InvalidInputError: naming ``name`` and the value.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidInputError(f"{name} must be True or False; got {excerpt(value)}")


#: The largest condition number of a mass matrix gains and steps can be computed with.
MAX_MASS_CONDITION = 1e12


def mass_matrix_problem(mass: ArrayLike) -> str | None:
    """What makes ``mass`` unusable as an arm's mass matrix, or None when it is usable.

    Not positive-definite (a link with no mass or no moments of inertia), or
    so ill-conditioned that its inverse is noise (a link orders of magnitude
    lighter than the rest).
    """
    mass = np.asarray(mass, dtype=float)
    try:
        np.linalg.cholesky(mass)
    except np.linalg.LinAlgError:
        return "is not positive-definite (a link without mass or moments of inertia?)"
    condition = float(np.linalg.cond(mass))
    if not condition < MAX_MASS_CONDITION:
        lightest = int(np.argmin(np.diag(mass)))
        return (
            f"is ill-conditioned (condition number {condition:.3g}, at most "
            f"{MAX_MASS_CONDITION:.0e}): its lightest joint, velocity {lightest}, has "
            f"{float(mass[lightest, lightest]):.3g} kg m^2 (a link far lighter than the rest?)"
        )
    return None
