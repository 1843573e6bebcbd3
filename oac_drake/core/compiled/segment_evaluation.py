"""The constraint evaluation of an arm with link volumes through the numba kernels.

:class:`CompiledSegmentEvaluator` is :func:`~oac_drake.core.evaluation.evaluate_constraints`
with ``segments`` given, for one fixed layout of capsules (the arm's
``link_segments``): each step it takes the link frames' poses, places the
segments in the world and evaluates them in one kernel call, into scratch
allocated once (grown when more obstacles arrive).
"""

from __future__ import annotations

import numpy as np

from oac_drake.core.active_set import OverloadPolicy
from oac_drake.core.compiled import constraint_kernels as kernels
from oac_drake.core.compiled.evaluation import CompiledEvaluation, kernel_active_constraints
from oac_drake.core.compiled.replay_kernels import replay_segments
from oac_drake.core.compiled.replay_sets import PackedObstacleSets, replay_packed
from oac_drake.core.compiled.segment_kernels import evaluate_segments, place_segments
from oac_drake.core.evaluation import MIN_OBSTACLES_TO_PRUNE, ActiveConstraints
from oac_drake.core.link_segments import LinkSegments
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidInputError


class CompiledSegmentEvaluator:
    """Evaluates the obstacle constraints of an n-joint arm's link volumes with the numba kernels.

    The pairs are (segment, obstacle) with g = d_c - r_link - r_o; each link's
    nearest segment is its one candidate per obstacle, and a row's Jacobian is
    that of the critical point fixed on the owning link. Not for concurrent
    calls from several threads: the scratch is shared.
    """

    #: Capsules keep a pair at a segment's end (see ActiveConstraints).
    chain_ends = False

    def __init__(
        self,
        segments: LinkSegments,
        num_joints: int,
        max_rows: int,
        policy: OverloadPolicy,
        prismatic: np.ndarray | None = None,
        influence_distance: float = 0.0,
        prune_margin: float | None = None,
    ):
        """Takes the segment layout and allocates the per-arm buffers.

        Args:
            segments: the capsules on the links (``arm.link_segments``).
            num_joints: n.
            max_rows: r, rows available for constraints.
            policy: "abort" or "closest".
            prismatic: (n,) prismatic-joint mask, all revolute if None.
            influence_distance: select pairs with g below this.
            prune_margin: the broadphase margin, or None for no pruning.

        Raises:
            InvalidInputError: a segment's link is not one of the n joints.
        """
        n, s = int(num_joints), segments.count
        if s and not 0 <= int(segments.link.min()) <= int(segments.link.max()) < n:
            raise InvalidInputError(
                f"segment links must be in [0, {n}); got {segments.link.tolist()}"
            )
        self._n, self._s, self._max_rows = n, s, int(max_rows)
        self._abort = policy == "abort"
        self._prune = None if prune_margin is None or not s else float(prune_margin)
        self._prismatic = np.zeros(n, bool) if prismatic is None else np.array(prismatic, bool)
        # numpy widens the margin by the largest radius (a float, in this order).
        widened = -1.0 if self._prune is None else self._prune + float(segments.radius.max())
        self._margin = widened
        self._settings = np.array(
            [self._max_rows, float(influence_distance), widened, MIN_OBSTACLES_TO_PRUNE]
        )
        self._segment_link = np.ascontiguousarray(segments.link, dtype=np.int64)
        self._layout = np.hstack((segments.start_in_frame, segments.end_in_frame))
        self._radius = np.array(segments.radius, float)
        self._frames = np.zeros((s, 6))  # length, direction, radius, unclipped length
        self._frames[:, 4] = segments.radius
        self._frames[:, 5] = np.inf
        self._ends = np.empty((2 * s, 3))
        self._rows = np.empty((max(self._max_rows, 1), 8 + n))
        self._none = ActiveConstraints.none(n)
        # Each link's first segment (the segments are sorted by link).
        self._first = np.zeros(0, np.intp)
        if s:
            starts_run = np.concatenate(([True], self._segment_link[1:] != self._segment_link[:-1]))
            self._first = np.flatnonzero(starts_run)
        self._capacity = 0
        self._grow(16)

    def _grow(self, k: int) -> None:
        if k <= self._capacity:
            return
        capacity = max(k, 2 * self._capacity)
        self._capacity = capacity
        self._scratch = np.empty((3, self._s, capacity))
        self._indices = np.empty((3, max(capacity, 2 * self._max_rows)), np.int64)
        self._indices[0, :capacity] = np.arange(capacity)

    def evaluate(
        self, poses: np.ndarray, theta_dot: np.ndarray, obstacles: ObstacleSet
    ) -> CompiledEvaluation:
        """Critical points, g, the active set and its rows, for one state.

        Args:
            poses: (n+1, 4, 4) world poses of the link frames
                (:meth:`~oac_drake.core.forward_kinematics.SerialChainKinematics.poses`).
            theta_dot: (n,) joint rates in chain order.
            obstacles: the obstacles.
        """
        self._grow(obstacles.count)
        kept, active_count, violated, smallest, _, pruned = evaluate_segments(
            poses,
            theta_dot,
            self._prismatic,
            obstacles.centers,
            obstacles.velocities,
            obstacles.soi_radii,
            obstacles.shape_ids,
            obstacles.grouped,
            self._settings,
            self._layout,
            self._segment_link,
            self._ends,
            self._frames,
            self._scratch,
            self._indices,
            self._rows,
        )
        active = kernel_active_constraints(
            self, obstacles.shape_ids, kept, active_count, violated, pruned
        )
        return CompiledEvaluation(active, smallest, pruned, poses, obstacles, self)

    def replay(
        self, terms: np.ndarray, q_all: np.ndarray, v_all: np.ndarray, sets: PackedObstacleSets
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` at every sample of a run in one kernel call.

        As ``CompiledEvaluator.replay``, the link frames placed from ``terms``
        at each sample.
        """
        self._grow(sets.largest)
        own = (self._prismatic, self._settings, self._layout, self._segment_link, self._ends)
        scratch = (self._frames, self._scratch, self._indices, self._rows)
        return replay_packed(replay_segments, terms, q_all, v_all, sets, own + scratch)

    def values(self, geometry: np.ndarray, obstacles: ObstacleSet) -> np.ndarray:
        """(n, k) each link's smallest g over its segments, in new arrays.

        +inf for a link without segments and for the obstacles the broadphase
        skips.

        Args:
            geometry: (n+1, 4, 4) the link frames' poses of the call.
            obstacles: the obstacles of the call.
        """
        k, s = obstacles.count, self._s
        g_full = np.full((self._n, k), np.inf)
        if not s:
            return g_full
        centers, soi = obstacles.centers, obstacles.soi_radii
        ends = np.empty((2 * s, 3))
        place_segments(geometry, self._segment_link, self._layout[:, :3], self._layout[:, 3:], ends)
        candidates = np.arange(k, dtype=np.int64)
        count = k
        if self._prune is not None and k >= MIN_OBSTACLES_TO_PRUNE:
            count = kernels.candidates_in_box(ends, centers, soi, self._margin, candidates)
        directions, lengths = np.empty((s, 3)), np.empty(s)
        kernels.segment_frames(ends[:s], ends[s:], directions, lengths)
        alpha, g = np.empty((s, count)), np.empty((s, count))
        kernels.critical_values(
            ends[:s],
            directions,
            lengths,
            self._radius,
            centers,
            soi,
            candidates,
            count,
            alpha,
            g,
        )
        per_link = np.minimum.reduceat(g, self._first, axis=0)
        g_full[np.ix_(self._segment_link[self._first], candidates[:count])] = per_link
        return g_full
