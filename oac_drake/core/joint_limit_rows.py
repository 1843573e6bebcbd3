"""Joint limits as rows: g = theta - theta_min - margin >= 0, g = theta_max - theta - margin >= 0.

A joint limit is an inequality task exactly like an obstacle (eq. 11 in
docs/method.md): its value is the distance to the limit less an influence
margin (the joint's "SOI", in rad or m of travel), its row is J = +e_i for the
lower limit and -e_i for the upper one, and its error and rate are those of
an obstacle row (E_c = -g, dE_c/dt = -J theta_dot, eqs. 21-22). The rows are
offered to the same active-set selection as the obstacle pairs as two extra
candidate columns of the (n, k) g matrix (:func:`with_candidate_columns`), so
they share the cap r, the overload policies and the status. The design
reasoning is in docs/limits.md.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.errors import InvalidInputError

#: Row kinds in :class:`~oac_drake.core.evaluation.ActiveConstraints`.
ROW_OBSTACLE, ROW_JOINT_LIMIT, ROW_SELF = 0, 1, 2
#: The ``obstacle_ids`` of joint-limit rows (obstacle ids are >= 0): -1 for a
#: lower limit, -2 for an upper one; the row's ``links`` entry is the joint.
LOWER_LIMIT_ID, UPPER_LIMIT_ID = -1, -2
#: Default influence margin as a fraction of a joint's range.
MARGIN_FRACTION = 0.03
#: Bounds of the default margin [rad or m].
MIN_DEFAULT_MARGIN, MAX_DEFAULT_MARGIN = 0.01, 0.2
#: ``alpha`` of a candidate column that is not a link/obstacle pair: below any
#: link length, so the active set never drops it as a duplicate of the next link.
NOT_A_PAIR_ALPHA = -1.0


def default_joint_limit_margins(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The default influence margin of each joint: 3 % of its range, within [0.01, 0.2].

    A joint without a finite range gets the largest margin (it never
    activates anyway).
    """
    span = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    span = np.where(np.isfinite(span), span, np.inf)
    return np.clip(MARGIN_FRACTION * span, MIN_DEFAULT_MARGIN, MAX_DEFAULT_MARGIN)


class LimitRows(NamedTuple):
    """The rows of c selected joint limits.

    Attributes:
        g: (c,) constraint values.
        error: (c,) E_c = -g.
        error_rate: (c,) dE_c/dt = -J theta_dot.
        jacobian: (c, n) +e_i (lower limit) or -e_i (upper limit).
        joints: (c,) joint index of each row.
        ids: (c,) :data:`LOWER_LIMIT_ID` or :data:`UPPER_LIMIT_ID`.
    """

    g: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    jacobian: np.ndarray
    joints: np.ndarray
    ids: np.ndarray


class JointLimitRows:
    """The joint-limit constraints of an n-joint chain, precomputed for the per-step path.

    Args:
        lower: (n,) lower position limits, chain order (-inf: none).
        upper: (n,) upper position limits (+inf: none).
        margin: influence margin per joint (scalar or (n,)), >= 0; None:
            :func:`default_joint_limit_margins`.

    Raises:
        InvalidInputError: shapes that do not match, lower > upper, a NaN
            limit, or a margin that is negative, not finite, or wider than
            half a joint's range.
    """

    def __init__(self, lower, upper, margin=None):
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
        self.lower, self.upper, self.margin = lower, upper, margin
        # g = sign * theta + offset: column 0 the lower limit, column 1 the upper.
        self._offset = np.stack([-(lower + margin), upper - margin], axis=1)
        self._sign = np.array([1.0, -1.0])
        self._identity = np.eye(n)
        self._ids = np.array([LOWER_LIMIT_ID, UPPER_LIMIT_ID])

    @property
    def num_joints(self) -> int:
        """The number of joints n."""
        return self.lower.size

    def values(self, theta: np.ndarray) -> np.ndarray:
        """(n, 2) g of every joint: column 0 the lower limit, column 1 the upper (inf: none)."""
        return theta[:, None] * self._sign + self._offset

    def rows(
        self, joints: np.ndarray, sides: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray
    ) -> LimitRows:
        """The rows of the limits (joints, sides), side 0 the lower and 1 the upper limit."""
        sign = self._sign[sides]
        g = sign * theta[joints] + self._offset[joints, sides]
        jacobian = sign[:, None] * self._identity[joints]
        g_dot = sign * theta_dot[joints]
        return LimitRows(g, -g, -g_dot, jacobian, joints, self._ids[sides])


def with_candidate_columns(
    g: np.ndarray, alpha: np.ndarray, extra: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``g`` and ``alpha`` with the (n, j) candidates ``extra`` appended as columns.

    The appended columns get :data:`NOT_A_PAIR_ALPHA`, so the active set's
    rule for a critical point clipped to its link's far end never drops them.
    """
    alpha_extra = np.full(extra.shape, NOT_A_PAIR_ALPHA)
    return np.hstack([g, extra]), np.hstack([alpha, alpha_extra])


def merge_limit_rows(active, selected, limit_column, joint_limits, theta, theta_dot, origins):
    """The obstacle rows ``active`` with the selected joint-limit rows, in selection order.

    Args:
        active: ActiveConstraints of the selected obstacle pairs, in order.
        selected: the whole ActiveSet, limit candidates at columns
            ``limit_column`` (lower) and ``limit_column + 1`` (upper).
        limit_column: the number of obstacle candidate columns.
        joint_limits: the :class:`JointLimitRows` the candidates came from.
        theta: (n,) joint positions, chain order.
        theta_dot: (n,) joint rates.
        origins: (n, 3) or more: the joints' origins, the rows' ``points``.

    Returns:
        An ActiveConstraints whose rows are the selection's, closest first,
        with ``kinds`` telling obstacle and joint-limit rows apart.
    """
    is_limit = selected.obstacles >= limit_column
    if not is_limit.any():
        return active
    joints = selected.links[is_limit]
    limits = joint_limits.rows(
        joints, selected.obstacles[is_limit] - limit_column, theta, theta_dot
    )
    # Where each selected row sits among [obstacle rows; limit rows].
    order = np.argsort(np.concatenate([np.flatnonzero(~is_limit), np.flatnonzero(is_limit)]))
    c_obstacle = active.g.shape[0]
    kinds = np.concatenate(
        [
            np.full(c_obstacle, ROW_OBSTACLE) if active.kinds is None else active.kinds,
            np.full(joints.size, ROW_JOINT_LIMIT),
        ]
    )
    return active._replace(
        error=np.concatenate([active.error, limits.error])[order],
        error_rate=np.concatenate([active.error_rate, limits.error_rate])[order],
        jacobian=np.concatenate([active.jacobian, limits.jacobian])[order],
        g=np.concatenate([active.g, limits.g])[order],
        links=np.concatenate([active.links, joints])[order],
        obstacle_ids=np.concatenate([active.obstacle_ids, limits.ids])[order],
        points=np.concatenate([active.points, origins[joints]])[order],
        normals=np.concatenate([active.normals, np.zeros((joints.size, 3))])[order],
        kinds=kinds[order],
    )
