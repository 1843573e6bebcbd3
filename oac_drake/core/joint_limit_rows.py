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

import numpy as np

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

    A joint without a finite range gets the largest margin (it never
    activates anyway).
    """
    span = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    span = np.where(np.isfinite(span), span, np.inf)
    return np.clip(MARGIN_FRACTION * span, MIN_DEFAULT_MARGIN, MAX_DEFAULT_MARGIN)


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

    Raises:
        InvalidInputError: shapes that do not match, lower > upper, a NaN
            limit, or a margin that is negative, not finite, or wider than
            half a joint's range.
    """

    def __init__(self, lower, upper, margin=None, scale=None):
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
        # g = scale (sign * theta + offset): column 0 the lower limit, column 1 the upper.
        self._offset = np.stack([-(lower + margin), upper - margin], axis=1) * scale[:, None]
        self._slope = np.array([1.0, -1.0]) * scale[:, None]  # (n, 2)
        self._identity = np.eye(n)
        self._ids = np.array([LOWER_LIMIT_ID, UPPER_LIMIT_ID])

    @property
    def num_joints(self) -> int:
        """The number of joints n."""
        return self.lower.size

    def values(self, state: ChainState) -> np.ndarray:
        """(n, 2) g of every joint: column 0 the lower limit, column 1 the upper (inf: none)."""
        return state.theta[:, None] * self._slope + self._offset

    def rows(self, links: np.ndarray, columns: np.ndarray, state: ChainState) -> RowBlock:
        """The rows of the limits (joint ``links[i]``, side ``columns[i]``: 0 lower, 1 upper).

        g = s (+-theta_i) + offset, so J = +-s e_i and dE_c/dt = -(+-s theta_dot_i),
        s the joint's scale; a row acts at its joint's origin and has no
        direction in space.
        """
        sign = self._slope[links, columns]
        g = sign * state.theta[links] + self._offset[links, columns]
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
