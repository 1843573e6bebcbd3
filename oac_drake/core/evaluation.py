"""One evaluation of every obstacle constraint of a chain: the per-step core."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import NamedTuple

import numpy as np

from oac_drake.core.active_set import ActiveSet, OverloadPolicy, select_active
from oac_drake.core.broadphase import candidate_obstacles
from oac_drake.core.constraint_rows import normals_from, rows_from_jacobian
from oac_drake.core.critical_points import (
    MIN_SEGMENT_LENGTH,
    CriticalPoints,
    critical_points_unchecked,
    segment_critical_points,
)
from oac_drake.core.extra_rows import (
    NOT_A_PAIR_ALPHA,
    ChainState,
    RowSource,
    merge_extra_rows,
    with_candidate_columns,
)
from oac_drake.core.jacobians import projected_jacobians
from oac_drake.core.link_segments import WorldSegments, nearest_per_link
from oac_drake.core.obstacles import ObstacleSet, nearest_per_shape

#: Below this many obstacles the exact pass is cheaper than the broadphase test.
MIN_OBSTACLES_TO_PRUNE = 64


class ActiveConstraints(NamedTuple):
    """The active constraint rows, ready for a controller (closest first).

    Treat the arrays as read-only: with no active pair they are one shared,
    write-protected set (copy before writing).

    Attributes:
        error: (c,) E_c = r_o - d_c (21), positive inside the SOI.
        error_rate: (c,) dE_c/dt (22).
        jacobian: (c, n) J_c (23-24); column i is chain joint i (chain order).
        g: (c,) constraint values (15).
        links: (c,) link index of each row (a joint-limit row: its joint).
        obstacle_ids: (c,) shape id of each row's obstacle (its id, for
            obstacles that are single spheres); negative for the rows that
            are not obstacle rows (see ``kinds``).
        points: (c, 3) critical points (a joint-limit row: its joint's origin).
        normals: (c, 3) unit vectors from obstacle centre to critical point
            (zero for a joint-limit row).
        count: number of active pairs before the cap at r.
        overloaded: count > r.
        aborted: more than r pairs inside their SOI under the "abort" policy.
        violated: number of active pairs inside their SOI (g < 0) before the
            cap; ``count`` when the influence distance is <= 0.
        kinds: (c,) what each row keeps off: ``ROW_OBSTACLE``,
            ``ROW_JOINT_LIMIT`` or ``ROW_SELF`` (oac_drake.core.extra_rows);
            None: every row is an obstacle row.
        chain_ends: the rows are on the chain's own segments, where a pair
            whose critical point reaches its link's far end leaves the set
            (:func:`~oac_drake.core.active_set.select_active`); a controller
            that weighs rows in can fade those out first
            (:func:`~oac_drake.core.activation_zone.end_fades`).
        chain: the (n+1, 3) chain points and (n, 3) world joint axes of the
            state the rows were computed from, or None. An
            ObstacleConstraintSystem sets it (its ``chain_kinematics``).
        chain_key: that state's bytes (``state.tobytes()``), or None: a
            controller takes ``chain`` only when its own state has the same.
        evaluation: the evaluation the rows were selected from (every
            pair's g, the smallest clearance), or None. An
            ObstacleConstraintSystem sets it, so that its other outputs read
            the rows' port instead of evaluating again.
    """

    error: np.ndarray
    error_rate: np.ndarray
    jacobian: np.ndarray
    g: np.ndarray
    links: np.ndarray
    obstacle_ids: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    # Shadows tuple.count (mypy: incompatible override); the name is the API.
    count: int  # type: ignore[assignment]
    overloaded: bool
    aborted: bool
    violated: int = 0
    kinds: np.ndarray | None = None
    chain_ends: bool = False
    chain: tuple[np.ndarray, np.ndarray] | None = None
    chain_key: bytes | None = None
    evaluation: object | None = None

    @classmethod
    def none(cls, n: int) -> ActiveConstraints:
        """No active constraint, for an arm of n joints."""
        empty = np.zeros(0)
        return cls(
            empty,
            empty,
            np.zeros((0, n)),
            empty,
            np.zeros(0, int),
            np.zeros(0, int),
            np.zeros((0, 3)),
            np.zeros((0, 3)),
            0,
            False,
            False,
        )


@cache
def _no_active(n: int) -> ActiveConstraints:
    """One shared, read-only :meth:`ActiveConstraints.none` per n, for the per-step path."""
    none = ActiveConstraints.none(n)
    for array in none[:8]:
        array.setflags(write=False)
    return none


class ConstraintEvaluation(NamedTuple):
    """Everything computed for one state: all pairs, and the active rows.

    Attributes:
        critical: critical points of the obstacles in ``kept`` (all if None),
            one row per chain link, or per link segment when link volumes
            are given (then ``alpha`` is measured from each segment's start).
        g: (n, k) constraint values of every link and obstacle (with link
            volumes, the smallest over the link's segments; +inf for a link
            without any); +inf for pruned obstacles.
        active_set: the selection, chain link indices, obstacle indices into
            the full set.
        active: the rows.
        kept: indices of the obstacles that survived pruning, or None.
    """

    critical: CriticalPoints
    g: np.ndarray
    active_set: ActiveSet
    active: ActiveConstraints
    kept: np.ndarray | None = None


def evaluate_constraints(
    chain_points: np.ndarray,
    joint_axes: np.ndarray,
    theta_dot: np.ndarray,
    obstacles: ObstacleSet,
    max_rows: int,
    policy: OverloadPolicy,
    prismatic: np.ndarray | None = None,
    influence_distance: float = 0.0,
    prune_margin: float | None = None,
    extra_rows: Sequence[RowSource] = (),
    chain_state: ChainState | None = None,
    segments: WorldSegments | None = None,
) -> ConstraintEvaluation:
    """Critical points, g of all pairs, the active set and its rows.

    Jacobians are computed only for the active pairs.

    Args:
        chain_points: (n+1, 3) joint origins and tip in the world.
        joint_axes: (n, 3) world joint axes.
        theta_dot: (n,) joint rates in chain order.
        obstacles: the obstacles.
        max_rows: r, rows available for constraints.
        policy: "abort" or "closest" (see :func:`select_active`).
        prismatic: (n,) prismatic-joint mask, all revolute if None.
        influence_distance: select pairs with g below this (see select_active).
        prune_margin: if given, obstacles that cannot come within this g of
            any link (see :func:`~oac_drake.core.broadphase.candidate_obstacles`)
            are skipped. The active rows are the same as without pruning when
            prune_margin >= max(influence_distance, 0); ``g`` is then exact
            for the kept obstacles and +inf for the skipped ones (all of which
            have g >= prune_margin).
        extra_rows: sources of rows that are not obstacle pairs (joint
            limits, self-collision: :mod:`oac_drake.core.extra_rows`); their
            candidates join the one active set.
        chain_state: the chain's state, for ``extra_rows``.
        segments: the link volumes in the world
            (:func:`~oac_drake.core.link_segments.world_segments`), or None
            for the chain's own segments X_i X_{i+1} with radius 0. With
            them, a pair is a segment and an obstacle, g = d_c - r_link - r_o
            with the critical point on the segment, and its Jacobian row is
            that of the critical point as a point fixed on the owning link
            (exact: the segment is fixed in the link's body). Rows still
            carry the owning chain link in ``links``.
    """
    if segments is not None:
        return _evaluate_segments(
            chain_points,
            joint_axes,
            theta_dot,
            obstacles,
            max_rows,
            policy,
            prismatic,
            influence_distance,
            prune_margin,
            segments,
            extra_rows,
            chain_state,
        )
    n = joint_axes.shape[0]
    centers, soi = obstacles.centers, obstacles.soi_radii
    kept = None
    if prune_margin is not None and obstacles.count >= MIN_OBSTACLES_TO_PRUNE:
        kept = candidate_obstacles(chain_points, obstacles.centers_by_axis, soi, prune_margin)
        if kept.size < obstacles.count:
            centers, soi = centers[kept], soi[kept]
        else:
            kept = None
    critical = critical_points_unchecked(chain_points, centers)
    g_kept = critical.distances - soi[None, :]
    g_candidates = g_kept
    if obstacles.grouped:  # one candidate row per (link, shape), its nearest sphere
        shapes = obstacles.shape_ids if kept is None else obstacles.shape_ids[kept]
        g_candidates = nearest_per_shape(g_kept, shapes)
    alpha = critical.alpha
    first_extra = g_candidates.shape[1]
    widths: list[int] = []
    if extra_rows and chain_state is not None:
        blocks = [source.values(chain_state) for source in extra_rows]
        widths = [block.shape[1] for block in blocks]
        g_candidates, alpha = with_candidate_columns(g_candidates, alpha, blocks)
    chosen = select_active(
        g_candidates, alpha, critical.lengths, max_rows, policy, influence_distance
    )
    selected = None  # the whole selection, when it has extra candidates
    if widths:  # keep the obstacle pairs for the rows below
        selected = chosen
        is_pair = chosen.obstacles < first_extra
        chosen = chosen._replace(links=chosen.links[is_pair], obstacles=chosen.obstacles[is_pair])
    links, obs = chosen.links, chosen.obstacles
    g = g_kept
    if kept is not None:
        # Report in the full obstacle set's indexing.
        g = np.full((n, obstacles.count), np.inf)
        g[:, kept] = g_kept
        chosen = chosen._replace(obstacles=kept[obs])
    if links.size == 0:
        evaluation = ConstraintEvaluation(critical, g, chosen, _without_rows(n, chosen), kept)
        return _with_extra(evaluation, selected, first_extra, extra_rows, widths, chain_state)
    full = chosen.obstacles
    points = critical.points[links, obs]
    distances = critical.distances[links, obs]
    normals = normals_from(points, obstacles.centers[full], distances, critical.directions[links])
    fractions = None
    if prismatic is not None:  # a prismatic joint may slide a link's far end
        lengths = critical.lengths[links]
        fractions = critical.alpha[links, obs] / np.maximum(lengths, MIN_SEGMENT_LENGTH)
    jacobian_rows = projected_jacobians(
        points, normals, links, chain_points[:-1], joint_axes, prismatic, fractions
    )
    rows = rows_from_jacobian(
        distances,
        jacobian_rows,
        normals,
        None if obstacles.static else obstacles.velocities[full],
        obstacles.soi_radii[full],
        theta_dot,
    )
    active = _pair_rows(rows, links, obstacles.shape_ids[full], points, chosen)
    evaluation = ConstraintEvaluation(critical, g, chosen, active._replace(chain_ends=True), kept)
    return _with_extra(evaluation, selected, first_extra, extra_rows, widths, chain_state)


def _without_rows(n: int, chosen: ActiveSet) -> ActiveConstraints:
    """No rows, with the selection's counts (pairs may be active with r = 0)."""
    active = _no_active(n)
    if not chosen.count:
        return active
    return active._replace(
        count=chosen.count,
        overloaded=chosen.overloaded,
        aborted=chosen.aborted,
        violated=chosen.violated,
    )


def _pair_rows(rows, links, obstacle_ids, points, chosen: ActiveSet) -> ActiveConstraints:
    """The obstacle pairs' rows with the selection's counts; every row an obstacle row."""
    return ActiveConstraints(
        rows.error,
        rows.error_rate,
        rows.jacobian,
        rows.g,
        links,
        obstacle_ids,
        points,
        rows.normals,
        chosen.count,
        chosen.overloaded,
        chosen.aborted,
        chosen.violated,
    )


def _with_extra(evaluation, selected, first_extra, sources, widths, chain_state):
    """The evaluation, with the selected extra rows merged in selection order."""
    if selected is None:
        return evaluation
    active = merge_extra_rows(
        evaluation.active, selected, first_extra, sources, widths, chain_state
    )
    return evaluation._replace(active=active)


def _evaluate_segments(
    chain_points: np.ndarray,
    joint_axes: np.ndarray,
    theta_dot: np.ndarray,
    obstacles: ObstacleSet,
    max_rows: int,
    policy: OverloadPolicy,
    prismatic: np.ndarray | None,
    influence_distance: float,
    prune_margin: float | None,
    segments: WorldSegments,
    extra_rows: Sequence[RowSource] = (),
    chain_state: ChainState | None = None,
) -> ConstraintEvaluation:
    """:func:`evaluate_constraints` on link volumes (``segments`` given).

    The candidates are one row per segment; extra rows (by chain link) get
    rows of their own below the segments', so that one selection ranks both.
    """
    n = joint_axes.shape[0]
    starts, ends, radius, owners = segments
    centers, soi = obstacles.centers, obstacles.soi_radii
    kept = None
    if prune_margin is not None and obstacles.count >= MIN_OBSTACLES_TO_PRUNE and owners.size:
        # Every critical point lies in the box of the segment ends; the
        # largest radius widens the margin so that skipped pairs keep g >= it.
        kept = candidate_obstacles(
            np.concatenate((starts, ends)),
            obstacles.centers_by_axis,
            soi,
            prune_margin + float(radius.max()),
        )
        if kept.size < obstacles.count:
            centers, soi = centers[kept], soi[kept]
        else:
            kept = None
    critical = segment_critical_points(starts, ends, centers)
    g_kept = critical.distances - radius[:, None] - soi[None, :]
    g_candidates = g_kept
    if obstacles.grouped:  # one candidate row per (segment, shape), its nearest sphere
        shapes = obstacles.shape_ids if kept is None else obstacles.shape_ids[kept]
        g_candidates = nearest_per_shape(g_kept, shapes)
    g_candidates = nearest_per_link(g_candidates, owners)
    # Capsules are not joined end to end, so the chain's rule that a pair at a
    # link's far end belongs to the next link does not apply: no length clips.
    alpha = critical.alpha
    s_rows, first_extra = owners.size, g_candidates.shape[1]
    widths: list[int] = []
    if extra_rows and chain_state is not None:
        blocks = [source.values(chain_state) for source in extra_rows]
        widths = [block.shape[1] for block in blocks]
        g_candidates, alpha = _with_link_rows(g_candidates, alpha, np.hstack(blocks))
    unclipped = np.full(g_candidates.shape[0], np.inf)
    chosen = select_active(g_candidates, alpha, unclipped, max_rows, policy, influence_distance)
    selected = None  # the whole selection, extra candidates by chain link
    if widths:
        is_pair = chosen.obstacles < first_extra
        selected = chosen._replace(links=np.where(is_pair, 0, chosen.links - s_rows))
        chosen = chosen._replace(links=chosen.links[is_pair], obstacles=chosen.obstacles[is_pair])
    rows_of, obs = chosen.links, chosen.obstacles
    g = _per_link(g_kept, owners, n)
    if kept is not None:
        # Report in the full obstacle set's indexing.
        g_full = np.full((n, obstacles.count), np.inf)
        g_full[:, kept] = g
        g = g_full
        chosen = chosen._replace(obstacles=kept[obs])
    links = owners[rows_of]
    chosen = chosen._replace(links=links)
    if links.size == 0:
        evaluation = ConstraintEvaluation(critical, g, chosen, _without_rows(n, chosen), kept)
        return _with_extra(evaluation, selected, first_extra, extra_rows, widths, chain_state)
    full = chosen.obstacles
    points = critical.points[rows_of, obs]
    distances = critical.distances[rows_of, obs]
    normals = normals_from(points, obstacles.centers[full], distances, critical.directions[rows_of])
    # Fixed in the link's body, a capsule's segment is not slid by a prismatic
    # joint i+1: no fractions.
    jacobian_rows = projected_jacobians(
        points, normals, links, chain_points[:-1], joint_axes, prismatic
    )
    rows = rows_from_jacobian(
        distances - radius[rows_of],
        jacobian_rows,
        normals,
        None if obstacles.static else obstacles.velocities[full],
        obstacles.soi_radii[full],
        theta_dot,
    )
    active = _pair_rows(rows, links, obstacles.shape_ids[full], points, chosen)
    evaluation = ConstraintEvaluation(critical, g, chosen, active, kept)
    return _with_extra(evaluation, selected, first_extra, extra_rows, widths, chain_state)


def _per_link(g_segments: np.ndarray, owners: np.ndarray, n: int) -> np.ndarray:
    """(n, k) the smallest g over each link's segments (sorted by link); +inf without any."""
    g = np.full((n, g_segments.shape[1]), np.inf)
    if owners.size:
        first = np.flatnonzero(np.concatenate(([True], owners[1:] != owners[:-1])))
        g[owners[first]] = np.minimum.reduceat(g_segments, first, axis=0)
    return g


def _with_link_rows(
    g: np.ndarray, alpha: np.ndarray, extra: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(s + n, k + j) candidates: the (s, k) segment pairs, then the (n, j) extra rows."""
    s_rows, k = g.shape
    n, j = extra.shape
    g_all = np.full((s_rows + n, k + j), np.inf)
    g_all[:s_rows, :k], g_all[s_rows:, k:] = g, extra
    alpha_all = np.zeros_like(g_all)
    alpha_all[:s_rows, :k], alpha_all[s_rows:, k:] = alpha, NOT_A_PAIR_ALPHA
    return g_all, alpha_all
