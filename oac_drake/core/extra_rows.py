"""Constraint rows that are not link/obstacle pairs, offered to the same active set.

The arm's own limits (joint limits, self-collision; docs/limits.md) are
inequalities g(theta) >= 0 exactly like the obstacle constraints (eq. 11 in
docs/method.md). A source of such rows gives, for one state, the (n, j)
matrix of its candidate values (row i: the link a candidate belongs to, +inf
where it has none), which is appended to the obstacle pairs' (n, k) g matrix
before :func:`~oac_drake.core.active_set.select_active`: one selection,
closest first, one cap r, one overload policy, one count. The selected
candidates then get their rows from their source and are merged with the
obstacle rows in selection order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np

#: Row kinds in :class:`~oac_drake.core.evaluation.ActiveConstraints`.
ROW_OBSTACLE, ROW_JOINT_LIMIT, ROW_SELF = 0, 1, 2
#: ``alpha`` of a candidate column that is not a link/obstacle pair: below any
#: link length, so the active set never drops it as a duplicate of the next link.
NOT_A_PAIR_ALPHA = -1.0


class ChainState(NamedTuple):
    """The chain at one instant, as the row sources need it (chain order).

    Attributes:
        theta: (n,) joint positions.
        theta_dot: (n,) joint rates.
        poses: (n + 1, 4, 4) world poses of the joint frames (see
            :meth:`~oac_drake.core.forward_kinematics.SerialChainKinematics.poses`).
        points: (n + 1, 3) chain points (the poses' origins).
        axes: (n, 3) world joint axes.
        prismatic: (n,) prismatic-joint mask, or None (all revolute).
    """

    theta: np.ndarray
    theta_dot: np.ndarray
    poses: np.ndarray
    points: np.ndarray
    axes: np.ndarray
    prismatic: np.ndarray | None = None


class RowBlock(NamedTuple):
    """The rows of c selected candidates of one source.

    Attributes:
        g: (c,) constraint values.
        error_rate: (c,) dE_c/dt = -dg/dt.
        jacobian: (c, n) dg/dtheta.
        links: (c,) the link each row belongs to (its row in the candidates).
        ids: (c,) negative ids (obstacle ids are >= 0), unique per candidate.
        points: (c, 3) a point of the arm each row acts at.
        normals: (c, 3) the row's direction in space, zero if it has none.
        kind: the rows' kind (``ROW_JOINT_LIMIT``, ``ROW_SELF``).
    """

    g: np.ndarray
    error_rate: np.ndarray
    jacobian: np.ndarray
    links: np.ndarray
    ids: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    kind: int


class RowSource(Protocol):
    """What a source of extra constraint rows provides."""

    def values(self, state: ChainState) -> np.ndarray:
        """(n, j) candidate values g, +inf where a link has no candidate."""
        ...

    def rows(self, links: np.ndarray, columns: np.ndarray, state: ChainState) -> RowBlock:
        """The rows of the candidates (links[i], columns[i]) of :meth:`values`."""
        ...


class NearerThan:
    """A :class:`RowSource` whose candidates count only nearer than ``distance``.

    Its values are the source's, +inf from ``distance`` on, and its rows the
    source's. For rows whose influence is narrower than the constraint
    system's: the adaptive controller's obstacle zones widen with a pair's
    speed, its joint-limit and self-collision rows keep the zone, and must
    not take a row at weight 0 from a pair that has weight.
    """

    def __init__(self, source: RowSource, distance: float):
        self.source, self.distance = source, float(distance)

    @property
    def num_joints(self) -> int:
        """The source's n (AttributeError if it does not say)."""
        return self.source.num_joints  # type: ignore[attr-defined]

    @property
    def built_for(self) -> tuple | None:
        """The arm the source was built for, as its ``built_for`` says, or None."""
        return getattr(self.source, "built_for", None)

    def values(self, state: ChainState) -> np.ndarray:
        g = self.source.values(state)
        return np.where(g < self.distance, g, np.inf)

    def rows(self, links: np.ndarray, columns: np.ndarray, state: ChainState) -> RowBlock:
        return self.source.rows(links, columns, state)


def with_candidate_columns(
    g: np.ndarray, alpha: np.ndarray, blocks: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """``g`` and ``alpha`` with the (n, j) candidate blocks appended as columns.

    The appended columns get :data:`NOT_A_PAIR_ALPHA`, so the active set's
    rule for a critical point clipped to its link's far end never drops them.
    """
    extra = np.hstack(blocks)
    return np.hstack([g, extra]), np.hstack([alpha, np.full(extra.shape, NOT_A_PAIR_ALPHA)])


def merge_extra_rows(active, selected, first_column, sources, widths, state):
    """The obstacle rows ``active`` with the selected extra rows, in selection order.

    Args:
        active: ActiveConstraints of the selected obstacle pairs, in order.
        selected: the whole ActiveSet, extra candidates from column
            ``first_column`` on, source after source.
        first_column: the number of obstacle candidate columns.
        sources: the row sources, in the order of their columns.
        widths: the number of columns of each source.
        state: the ChainState the candidates were evaluated at.

    Returns:
        An ActiveConstraints whose rows are the selection's, closest first,
        with ``kinds`` telling the rows apart.
    """
    is_extra = selected.obstacles >= first_column
    if not is_extra.any():
        return active
    links, columns = selected.links[is_extra], selected.obstacles[is_extra] - first_column
    if links.size == is_extra.size:
        # Every row an extra candidate's: when all are one source's, in the
        # selection's order, that source's block is the rows as they are.
        lowest, highest = int(columns.min()), int(columns.max())
        start = 0
        for source, width in zip(sources, widths):
            if start <= lowest and highest < start + width:
                block = source.rows(links, columns - start, state)
                return active._replace(
                    error=-block.g,
                    error_rate=block.error_rate,
                    jacobian=block.jacobian,
                    g=block.g,
                    links=np.asarray(block.links, dtype=active.links.dtype),
                    obstacle_ids=np.asarray(block.ids, dtype=np.int64),
                    points=block.points,
                    normals=block.normals,
                    kinds=np.full(links.size, block.kind, dtype=np.int64),
                )
            start += width
    # Each row is written where the selection puts it: the obstacle rows in
    # their order at the pairs' places, each source's rows at its own.
    extra_at = np.flatnonzero(is_extra)
    pair_at = np.flatnonzero(~is_extra)
    total, n = is_extra.size, active.jacobian.shape[1]
    g, error_rate, jacobian = np.empty(total), np.empty(total), np.empty((total, n))
    row_links, ids = np.empty(total, dtype=active.links.dtype), np.empty(total, dtype=np.int64)
    points, normals = np.empty((total, 3)), np.empty((total, 3))
    kinds = np.empty(total, dtype=np.int64)
    merged = (g, error_rate, jacobian, row_links, ids, points, normals)
    if pair_at.size:
        pairs = (active.g, active.error_rate, active.jacobian, active.links,
                 active.obstacle_ids, active.points, active.normals)  # fmt: skip
        for out, part in zip(merged, pairs):
            out[pair_at] = part
        kinds[pair_at] = ROW_OBSTACLE if active.kinds is None else active.kinds
    start = 0
    for source, width in zip(sources, widths):
        mine = (columns >= start) & (columns < start + width)
        if mine.any():
            block = source.rows(links[mine], columns[mine] - start, state)
            at = extra_at[mine]
            parts = (block.g, block.error_rate, block.jacobian, block.links, block.ids,
                     block.points, block.normals)  # fmt: skip
            for out, part in zip(merged, parts):
                out[at] = part
            kinds[at] = block.kind
        start += width
    return active._replace(
        error=-g,
        error_rate=error_rate,
        jacobian=jacobian,
        g=g,
        links=row_links,
        obstacle_ids=ids,
        points=points,
        normals=normals,
        kinds=kinds,
    )
