"""The adaptation law of configuration control (eqs. 9-10 in docs/method.md), one row per entry.

Each row of the configuration vector Y gets its own scalar gains: row i's
force is

    q_i   = W_p,i E_i + W_v,i dE_i
    F_i   = d_i + K_p,i E_i + K_v,i dE_i + C_i Yd_i + B_i dYd_i + A_i ddYd_i   (9)

with every gain its initial value plus k times the integral of q times its
signal plus h times q times its signal (10). This is the decentralized form
of (10): the gain matrices are kept diagonal, so a row mixes no other row's
signals. Rows of Y carry different units (metres, radians) and change meaning
when a constraint displaces a posture task; with diagonal gains a row that
changes meaning can take fresh or stored integrals without corrupting the
others.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from oac_drake.errors import InvalidInputError

#: Order of the six adaptive terms; integrals are stored in this order.
TERMS = ("d", "K_p", "K_v", "C", "B", "A")


@dataclass(frozen=True)
class AdaptiveGains:
    """Gains of one group of rows (scalars, or one value per row of the group).

    Attributes:
        d0, kp0, kv0, c0, b0, a0: initial values d(0), K_p(0), ..., A(0);
            K_p(0) and K_v(0) >= 0.
        k: (k1..k6) integral adaptation rates, > 0 for an adaptive term
            (0 freezes that term at its initial value).
        h: (h1..h6) proportional adaptation gains, >= 0.
        wp, wv: weights W_p, W_v of the error in q = W_p E + W_v dE, >= 0.
    """

    d0: float | tuple = 0.0
    kp0: float | tuple = 0.0
    kv0: float | tuple = 0.0
    c0: float | tuple = 0.0
    b0: float | tuple = 0.0
    a0: float | tuple = 0.0
    k: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    h: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    wp: float | tuple = 1.0
    wv: float | tuple = 0.0

    def __post_init__(self):
        for f in fields(self):
            try:
                value = np.asarray(getattr(self, f.name), dtype=float)
            except (TypeError, ValueError) as error:
                raise InvalidInputError(
                    f"gain {f.name} must be a number or a flat list of numbers; "
                    f"got {getattr(self, f.name)!r}"
                ) from error
            if not np.all(np.isfinite(value)):
                raise InvalidInputError(f"gain {f.name} must be finite; got {value}")
        for name in ("k", "h"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape[:1] != (6,):
                raise InvalidInputError(
                    f"gain {name} must list 6 values (one per term {TERMS}); "
                    f"got {getattr(self, name)!r}"
                )
            if np.any(value < 0):
                raise InvalidInputError(f"gain {name} must be >= 0; got {value}")
        # A negative stiffness or damping pushes the error away, and a negative
        # weight turns the adaptation against it: either diverges.
        for name in ("kp0", "kv0", "wp", "wv"):
            value = np.asarray(getattr(self, name), dtype=float)
            if np.any(value < 0):
                raise InvalidInputError(
                    f"gain {name} must be >= 0 (every entry); got {getattr(self, name)!r}"
                )

    def as_rows(self, rows: int) -> np.ndarray:
        """(rows, 20) table: 6 initial values, 6 k, 6 h, W_p, W_v."""
        table = np.empty((rows, 20))
        columns = (self.d0, self.kp0, self.kv0, self.c0, self.b0, self.a0)
        try:
            for j, value in enumerate(columns):
                table[:, j] = value
            table[:, 6:12] = np.broadcast_to(np.asarray(self.k, float).T, (rows, 6))
            table[:, 12:18] = np.broadcast_to(np.asarray(self.h, float).T, (rows, 6))
            table[:, 18] = self.wp
            table[:, 19] = self.wv
        except ValueError as error:
            raise InvalidInputError(
                f"a per-row gain does not match the group's {rows} rows: {error}"
            ) from error
        return table


def adaptive_forces(
    error: np.ndarray,
    error_rate: np.ndarray,
    reference: np.ndarray,
    integrals: np.ndarray,
    table: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forces of equation 9 with gains from equation 10, for all rows at once.

    Args:
        error: (rows,) E.
        error_rate: (rows,) dE/dt.
        reference: (rows, 3) Y_d, dY_d, ddY_d (zeros for constraint rows: no
            feedforward, eq. 13).
        integrals: (rows, 6) the integrals of q times (1, E, dE, Y_d, dY_d, ddY_d).
        table: (rows, 20) gains from :meth:`AdaptiveGains.as_rows`.

    Returns:
        F (rows,), the gains (rows, 6) in :data:`TERMS` order, and the
        integrands (rows, 6) whose time integral updates ``integrals``.

    Raises:
        InvalidInputError: an argument's shape does not fit the rows of ``error``.
    """
    error = np.asarray(error, float)
    if error.ndim != 1:
        raise InvalidInputError(f"error must be a 1-D array (rows,); got shape {error.shape}")
    rows = error.shape[0]
    for name, value, shape in (
        ("error", error, (rows,)),
        ("error_rate", error_rate, (rows,)),
        ("reference", reference, (rows, 3)),
        ("integrals", integrals, (rows, 6)),
        ("table", table, (rows, 20)),
    ):
        if np.shape(value) != shape:  # numpy would broadcast one row over all
            raise InvalidInputError(
                f"{name} must have shape {shape} for {rows} rows; got {np.shape(value)}"
            )
    signals = np.empty((rows, 6))
    signals[:, 0] = 1.0
    signals[:, 1] = error
    signals[:, 2] = error_rate
    signals[:, 3:] = reference
    return adaptive_forces_of_signals(signals, integrals, GainTable.of(table))


class GainTable(NamedTuple):
    """A (rows, 20) gain table split into contiguous parts, for the per-step path.

    Attributes:
        initial: (rows, 6) initial values of the six terms.
        k: (rows, 6) integral adaptation rates.
        h: (rows, 6) proportional adaptation gains, or None when all are zero.
        weights: (rows, 2) W_p, W_v.
    """

    initial: np.ndarray
    k: np.ndarray
    h: np.ndarray | None
    weights: np.ndarray

    @classmethod
    def of(cls, table: np.ndarray) -> GainTable:
        """Splits a (rows, 20) gain table; h is None when its columns are all zero."""
        h = np.ascontiguousarray(table[:, 12:18])
        return cls(
            np.ascontiguousarray(table[:, 0:6]),
            np.ascontiguousarray(table[:, 6:12]),
            h if h.any() else None,
            np.ascontiguousarray(table[:, 18:20]),
        )


def adaptive_forces_of_signals(
    signals: np.ndarray, integrals: np.ndarray, gains: GainTable
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`adaptive_forces` with the signals side by side and a :class:`GainTable`.

    The signals (1, E, dE, Y_d, dY_d, ddY_d) of each row are a (rows, 6) array,
    as a controller that assembles them in place passes them.
    """
    q = np.add.reduce(gains.weights * signals[:, 1:3], axis=1)
    integrands = q[:, None] * signals
    current = gains.initial + gains.k * integrals
    if gains.h is not None:
        current += gains.h * integrands
    forces = np.add.reduce(current * signals, axis=1)
    return forces, current, integrands
