"""Joint limits as rows: g = theta - theta_min - margin >= 0, g = theta_max - theta - margin >= 0.

A joint limit is an inequality task exactly like an obstacle (eq. 11 in
docs/method.md): its value is the distance to the limit less an influence
margin (the joint's "SOI", in rad or m of travel), its row is J = +e_i for the
lower limit and -e_i for the upper one, and its error and rate are those of
an obstacle row (E_c = -g, dE_c/dt = -J theta_dot, eqs. 21-22). The rows are
offered to the same active-set selection as the obstacle pairs as two extra
candidate columns of the (n, k) g matrix (:mod:`oac_drake.core.extra_rows`),
so they share the cap r, the overload policies and the status. The design
reasoning is in docs/limits.md.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from oac_drake.core.compiled import limit_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.extra_rows import ROW_JOINT_LIMIT, ChainState, RowBlock
from oac_drake.errors import InvalidInputError

#: The ``obstacle_ids`` of joint-limit rows (obstacle ids are >= 0): -1 for a
#: lower limit, -2 for an upper one; the row's ``links`` entry is the joint.
LOWER_LIMIT_ID, UPPER_LIMIT_ID = -1, -2
#: Default influence margin as a fraction of a joint's range.
MARGIN_FRACTION = 0.03
#: Bounds of the default margin [rad or m].
MIN_DEFAULT_MARGIN, MAX_DEFAULT_MARGIN = 0.01, 0.2


def default_joint_limit_margins(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The default influence margin of each joint: 3 % of its range, within [0.01, 0.2].

    And at most a quarter of the range, so that the two margins of a short
    joint leave its middle free: both rows of a joint always inside its
    margins would push against each other. A joint without a finite range
    gets the largest margin (it never activates anyway).
    """
    span = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    span = np.where(np.isfinite(span), span, np.inf)
    margin = np.clip(MARGIN_FRACTION * span, MIN_DEFAULT_MARGIN, MAX_DEFAULT_MARGIN)
    return np.minimum(margin, 0.25 * span)


class JointLimitRows:
    """The joint-limit constraints of an n-joint chain, precomputed for the per-step path.

    Args:
        lower: (n,) lower position limits, chain order (-inf: none).
        upper: (n,) upper position limits (+inf: none).
        margin: influence margin per joint (scalar or (n,)), >= 0; None:
            :func:`default_joint_limit_margins`.
        scale: a lever per joint (scalar or (n,)) > 0 [m per rad]: the rows
            are g and J times it, the travel of a point at that distance from
            the axis, so that gains tuned for metres fit the joint (see
            :func:`~oac_drake.systems.default_gains.joint_limit_row_scales`);
            1 (None): rows in the joint's own units.
        braking: None, or (zone, start, full): a joint turning toward a limit
            is also measured by its time to reach it, t = d / u (d the
            distance left to the limit itself, u the approach speed, both in
            the row's units), and its g is the smaller of the distance value
            and zone (t - full) / (start - full). The row then enters the
            activation zone (of width ``zone``) ``start`` seconds before the
            joint would reach its limit and is fully weighed ``full``
            seconds before, however fast it turns. The time value is
            floored at 0, so that the error, the Jacobian and the rate stay
            those of the position constraint.

    Raises:
        InvalidInputError: shapes that do not match, lower > upper, a NaN
            limit, or a margin that is negative, not finite, or wider than
            half a joint's range, or braking times that are not
            0 < full < start (zone > 0).
    """

    def __init__(self, lower, upper, margin=None, scale=None, braking=None):
        """Checks the limits and margins and precomputes the shifted bounds."""
        lower = np.array(lower, dtype=float).ravel()
        upper = np.array(upper, dtype=float).ravel()
        n = lower.size
        if upper.size != n or np.isnan(lower).any() or np.isnan(upper).any():
            raise InvalidInputError(
                f"lower and upper limits must be two arrays of one size without NaN; "
                f"got {lower} and {upper}"
            )
        if (lower > upper).any():
            raise InvalidInputError(
                f"lower limits must not exceed upper ones; got {lower}, {upper}"
            )
        if margin is None:
            margin = default_joint_limit_margins(lower, upper)
        margin = np.broadcast_to(np.asarray(margin, dtype=float), (n,)).copy()
        if not (np.isfinite(margin).all() and (margin >= 0.0).all()):
            raise InvalidInputError(f"joint-limit margins must be finite and >= 0; got {margin}")
        if (2.0 * margin > upper - lower).any():
            raise InvalidInputError(
                f"joint-limit margins {margin} leave no free range within the limits "
                f"[{lower}, {upper}]: each must be at most half its joint's range"
            )
        scale = np.broadcast_to(np.asarray(1.0 if scale is None else scale, float), (n,)).copy()
        if not (np.isfinite(scale).all() and (scale > 0.0).all()):
            raise InvalidInputError(f"joint-limit row scales must be finite and > 0; got {scale}")
        self.lower, self.upper, self.margin, self.scale = lower, upper, margin, scale
        #: The signature of the arm these rows were built for (set by who built
        #: them for one, e.g. ``ArmKinematics.signature()``), or None.
        self.built_for: tuple | None = None
        self.braking = None if braking is None else check_braking(braking)
        # The distance value plus this is the distance left to the limit itself.
        self._to_limit = margin * scale
        # g = scale (sign * theta + offset): column 0 the lower limit, column 1 the upper.
        self._offset = np.stack([-(lower + margin), upper - margin], axis=1) * scale[:, None]
        self._slope = np.array([1.0, -1.0]) * scale[:, None]  # (n, 2)
        self._identity = np.eye(n)
        self._ids = np.array([LOWER_LIMIT_ID, UPPER_LIMIT_ID])
        # The braked values in one kernel call rather than a dozen numpy ones
        # (22 µs of a step); loaded (or compiled) here, not in a step.
        self._kernel_braking = None
        if self.braking is not None and use_numba():
            self._kernel_braking = np.array(self.braking)
            zeros = np.zeros(n)
            rest = ChainState(zeros, zeros, np.zeros((n + 1, 4, 4)), np.zeros((n + 1, 3)), zeros)
            self.values(rest)
            self.rows(np.zeros(1, np.intp), np.zeros(1, np.intp), rest)

    @property
    def num_joints(self) -> int:
        """The number of joints n."""
        return self.lower.size

    def values(self, state: ChainState) -> np.ndarray:
        """(n, 2) g of every joint: column 0 the lower limit, column 1 the upper (inf: none)."""
        n = self._offset.shape[0]
        # The kernel reads every joint of the state unchecked (a state of
        # another arm would be read past its end), and numpy would broadcast.
        if state.theta.shape != (n,) or state.theta_dot.shape != (n,):
            raise InvalidInputError(
                f"joint-limit rows for {n} joints given a state of "
                f"{state.theta.shape[0]} joint values and {state.theta_dot.shape[0]} rates"
            )
        if self._kernel_braking is not None:
            out = np.empty(self._offset.shape)
            limit_kernels.limit_values(
                np.ascontiguousarray(state.theta, dtype=float),
                np.ascontiguousarray(state.theta_dot, dtype=float),
                self._slope, self._offset, self._to_limit, self._kernel_braking, out,
            )  # fmt: skip
            return out
        g = state.theta[:, None] * self._slope + self._offset
        if self.braking is None:
            return g
        return self._braked(g, state.theta_dot[:, None] * self._slope, self._to_limit[:, None])

    def _braked(self, g: np.ndarray, g_rate: np.ndarray, to_limit: np.ndarray) -> np.ndarray:
        """``g`` lowered to the time-to-contact value where that is smaller (see ``braking``).

        ``g_rate`` is dg/dt and ``to_limit`` what g lacks of the distance to the limit itself.
        """
        zone, start, full = cast(tuple[float, float, float], self.braking)
        approach = np.maximum(-g_rate, 0.0)
        left = np.maximum(g + to_limit, 0.0)
        # zone (left / approach - full) / (start - full), as a product: no division by 0.
        timed = zone * (left - full * approach)
        spread = (start - full) * approach
        # The timed value is below g (spread > 0 there); a joint without a
        # limit has g = inf, which must not meet spread = 0.
        lower = timed < np.minimum(g, limit_kernels.FAR) * spread
        braked = np.where(lower, timed / np.where(lower, spread, 1.0), g)
        # The time only brings the row in: it is fully weighed from ``full``
        # on, but its error stays the position one. Pushing on the time as
        # well would be a damper with a gain of zone l / ((start - full) u^2),
        # unbounded at low speed: unstable on a light wrist at a 1 ms step.
        return np.minimum(g, np.maximum(braked, 0.0))

    def rows(self, links: np.ndarray, columns: np.ndarray, state: ChainState) -> RowBlock:
        """The rows of the limits (joint ``links[i]``, side ``columns[i]``: 0 lower, 1 upper).

        g = s (+-theta_i) + offset, so J = +-s e_i and dE_c/dt = -(+-s theta_dot_i),
        s the joint's scale; a row acts at its joint's origin and has no
        direction in space.
        """
        sign = self._slope[links, columns]
        g = sign * state.theta[links] + self._offset[links, columns]
        if self._kernel_braking is not None:
            limit_kernels.brake(
                g, sign * state.theta_dot[links], self._to_limit[links], self._kernel_braking
            )
        elif self.braking is not None:
            g = self._braked(g, sign * state.theta_dot[links], self._to_limit[links])
        jacobian = sign[:, None] * self._identity[links]
        error_rate = -sign * state.theta_dot[links]
        return RowBlock(
            g,
            error_rate,
            jacobian,
            links,
            self._ids[columns],
            state.points[links],
            np.zeros((links.size, 3)),
            ROW_JOINT_LIMIT,
        )


def check_braking(braking) -> tuple[float, float, float]:
    """``braking`` as three floats (zone, start, full), checked.

    Raises:
        InvalidInputError: not three numbers, or not zone > 0 and 0 < full < start.
    """
    try:
        zone, start, full = (float(x) for x in braking)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"joint-limit braking must be (zone [m], start [s], full [s]); got {braking!r}"
        ) from None
    if not (np.isfinite([zone, start, full]).all() and zone > 0.0 and 0.0 < full < start):
        raise InvalidInputError(
            f"joint-limit braking needs zone > 0 and times 0 < full < start [s]; got {braking!r}"
        )
    return zone, start, full
