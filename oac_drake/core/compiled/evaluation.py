"""The constraint evaluation of one state through the numba kernels, into owned buffers.

:class:`CompiledEvaluator` is :func:`~oac_drake.core.evaluation.evaluate_constraints`
with its scratch arrays allocated once (grown when more obstacles arrive)
instead of every step. Only the rows handed out (a few entries per active
pair) are new arrays each call, so a caller may keep them.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from oac_drake.core.active_set import OverloadPolicy
from oac_drake.core.compiled import chain_kernels, replay_kernels
from oac_drake.core.compiled import constraint_kernels as kernels
from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.packed import PackedArrays
from oac_drake.core.compiled.replay_sets import PackedObstacleSets, replay_packed
from oac_drake.core.evaluation import MIN_OBSTACLES_TO_PRUNE, ActiveConstraints
from oac_drake.core.obstacles import ObstacleSet


class GValues(Protocol):
    """An evaluator that gives every pair's g again, from the geometry of a call."""

    def values(self, geometry: np.ndarray, obstacles: ObstacleSet) -> np.ndarray:
        """(n, k) g of every pair, +inf for the obstacles the broadphase skips."""
        ...


class CompiledEvaluation(NamedTuple):
    """What one call computed, and what it needs to give every pair's g on demand.

    Attributes:
        active: the active rows, as the numpy path gives them.
        min_clearance: the smallest g of the obstacles evaluated (+inf if none).
        pruned: whether the broadphase skipped some obstacles.
        geometry: what the evaluator places the links from: the chain points
            of the call, or the link frames' poses on link volumes.
        obstacles: the obstacles of the call.
        evaluator: the evaluator that made it.
    """

    active: ActiveConstraints
    min_clearance: float
    pruned: bool
    geometry: np.ndarray
    obstacles: ObstacleSet
    evaluator: GValues

    def full_g(self) -> np.ndarray:
        """(n, k) g of every pair, +inf for pruned obstacles (the numpy path's ``g``).

        Computed again here, into new arrays: the per-step call keeps its g in
        scratch, and most steps never ask for all of them.
        """
        return self.evaluator.values(self.geometry, self.obstacles)


class CompiledEvaluator:
    """Evaluates the obstacle constraints of an n-joint chain with the numba kernels.

    The chain's n links are its segments X_i X_{i+1} (radius 0, segment i on
    link i). Not for concurrent calls from several threads: the scratch is
    shared.
    """

    #: A pair at its link's far end leaves the set (see ActiveConstraints).
    chain_ends = True

    def __init__(
        self,
        num_joints: int,
        max_rows: int,
        policy: OverloadPolicy,
        prismatic: np.ndarray | None = None,
        influence_distance: float = 0.0,
        prune_margin: float | None = None,
    ):
        """Allocates the per-chain buffers; the per-obstacle ones grow on demand.

        Args:
            num_joints: n.
            max_rows: r, rows available for constraints.
            policy: "abort" or "closest".
            prismatic: (n,) prismatic-joint mask, all revolute if None.
            influence_distance: select pairs with g below this.
            prune_margin: the broadphase margin, or None for no pruning.
        """
        n = num_joints
        self._n, self._max_rows, self._policy = n, int(max_rows), policy
        self._abort = policy == "abort"
        self._influence = float(influence_distance)
        self._prune = None if prune_margin is None else float(prune_margin)
        self._prismatic = np.zeros(n, bool) if prismatic is None else np.array(prismatic, bool)
        self._joints = np.empty((2, n))  # evaluate_state's gathered q and v
        self._settings = np.array(
            [
                self._max_rows,
                self._influence,
                -1.0 if self._prune is None else self._prune,
                MIN_OBSTACLES_TO_PRUNE,
            ]
        )
        self._segment_link = np.arange(n, dtype=np.int64)
        self._segment_radius = np.zeros(n)
        self._frames = np.zeros((n, 5))  # length, direction, radius (0: line links)
        self._rows = np.empty((max(self._max_rows, 1), 8 + n))
        self._none = ActiveConstraints.none(n)
        self._capacity = 0
        self._grow(16)

    def _grow(self, k: int) -> None:
        """Scratch for k obstacles, packed for :func:`~.chain_kernels.state_rows` with the rest."""
        if k <= self._capacity:
            return
        capacity = max(k, 2 * self._capacity)
        self._capacity = capacity
        self._scratch = np.empty((3, self._n, capacity))
        self._indices = np.empty((3, max(capacity, 2 * self._max_rows)), np.int64)
        self._indices[0, :capacity] = np.arange(capacity)
        # The packed copies become the arrays every method writes through.
        names = chain_kernels.STATE_ROWS_FLOATS + chain_kernels.STATE_ROWS_INTS
        count = len(chain_kernels.STATE_ROWS_FLOATS)
        arrays = [getattr(self, "_" + name) for name in names]
        packed = PackedArrays(arrays[:count], arrays[count:])
        for name, view in zip(names, packed.views):
            setattr(self, "_" + name, view)
        self._packed = (packed.floats, packed.ints, packed.layout)
        # Where state_rows puts each of the rows' fields in its output block.
        self._out_size, *starts = chain_kernels.state_rows_layout(self._n, self._rows.shape[0])
        self._out_starts = tuple(starts)

    def evaluate(
        self,
        chain_points: np.ndarray,
        joint_axes: np.ndarray,
        theta_dot: np.ndarray,
        obstacles: ObstacleSet,
    ) -> CompiledEvaluation:
        """Critical points, g, the active set and its rows, for one state.

        Args:
            chain_points: (n+1, 3) joint origins and tip in the world.
            joint_axes: (n, 3) world joint axes.
            theta_dot: (n,) joint rates in chain order.
            obstacles: the obstacles.
        """
        self._grow(obstacles.count)
        kept, active_count, violated, smallest, count, pruned = kernels.evaluate_chain(
            chain_points,
            joint_axes,
            theta_dot,
            self._prismatic,
            obstacles.centers,
            obstacles.velocities,
            obstacles.soi_radii,
            obstacles.shape_ids,
            obstacles.grouped,
            self._settings,
            self._frames,
            self._segment_link,
            self._scratch,
            self._indices,
            self._rows,
        )
        active = kernel_active_constraints(
            self, obstacles.shape_ids, kept, active_count, violated, pruned
        )
        return CompiledEvaluation(active, smallest, pruned, chain_points, obstacles, self)

    def rows_at_state(
        self, chain: CompiledChain, state: np.ndarray, selectors: np.ndarray, obstacles: ObstacleSet
    ) -> ActiveConstraints:
        """:meth:`evaluate`'s rows at the arm state ``state``, the chain's kinematics included.

        One kernel call from the state to the rows (:func:`~.chain_kernels.state_rows`),
        which writes them, and the link poses, into one new block. The rows
        carry the chain points and joint axes (``ActiveConstraints.chain``),
        the state's bytes and, as ``evaluation``, the call's
        :class:`CompiledEvaluation` (whose own ``active`` is the empty set).

        Args:
            chain: the arm's chain.
            state: the arm's [q; v], plant order.
            selectors: (2, n) int64, the chain's joint values, then its
                rates, in ``state``.
            obstacles: the obstacles.
        """
        if obstacles.centers.shape[0] > self._capacity:
            self._grow(obstacles.centers.shape[0])
        n, rows = self._n, self._rows.shape[0]
        out, ids = np.empty(self._out_size), np.empty(2 * rows, np.int64)
        kept, active_count, violated, smallest, pruned = chain_kernels.state_rows(
            chain.terms, state, selectors, self._prismatic, obstacles.centers,
            obstacles.velocities, obstacles.soi_radii, obstacles.shape_ids, obstacles.grouped,
            *self._packed, out, ids,
        )  # fmt: skip
        poses = out[: 16 * (n + 1)].reshape(n + 1, 4, 4)
        points = poses[:, :3, 3]
        # The rows carry the evaluation, which does not carry them back
        # (its ``active`` is the empty set): no reference cycle per step.
        evaluation = CompiledEvaluation(self._none, smallest, pruned, points, obstacles, self)
        chain_kinematics = (points, poses[:-1, :3, 2])
        if kept == 0:
            return kernel_active_constraints(
                self, obstacles.shape_ids, 0, active_count, violated, pruned,
                chain_kinematics, state.tobytes(), evaluation,
            )  # fmt: skip
        error, rate, g, jacobian, points, normals = self._out_starts
        fields = (
            out[error : error + kept],
            out[rate : rate + kept],
            out[jacobian : jacobian + kept * n].reshape(kept, n),
            out[g : g + kept],
            ids[:kept],
            ids[rows : rows + kept],
            out[points : points + 3 * kept].reshape(kept, 3),
            out[normals : normals + 3 * kept].reshape(kept, 3),
        )
        counts = (active_count, violated)
        return _rows_of(self, fields, counts, chain_kinematics, state.tobytes(), evaluation)

    def replay(
        self, terms: np.ndarray, q_all: np.ndarray, v_all: np.ndarray, sets: PackedObstacleSets
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` at every sample of a run in one kernel call.

        Args:
            terms: the chain's constant terms (``CompiledChain.terms``).
            q_all: (T, n) joint values, chain order.
            v_all: (T, n) joint rates, chain order.
            sets: the samples' obstacles.

        Returns:
            (T,) each sample's ``min_clearance`` (+inf without obstacles) and
            (T,) its ``active.count``.
        """
        self._grow(sets.largest)
        own = (self._prismatic, self._settings, self._frames, self._segment_link)
        scratch = (self._scratch, self._indices, self._rows)
        return replay_packed(replay_kernels.replay_chain, terms, q_all, v_all, sets, own + scratch)

    def values(self, chain_points: np.ndarray, obstacles: ObstacleSet) -> np.ndarray:
        """(n, k) g of every pair, +inf for the obstacles the broadphase skips, in new arrays."""
        k = obstacles.count
        centers, soi = obstacles.centers, obstacles.soi_radii
        candidates = np.arange(k, dtype=np.int64)
        count = k
        if self._prune is not None and k >= MIN_OBSTACLES_TO_PRUNE:
            count = kernels.candidates_in_box(chain_points, centers, soi, self._prune, candidates)
        directions, lengths = np.empty((self._n, 3)), np.empty(self._n)
        starts = chain_points[:-1]
        kernels.segment_frames(starts, chain_points[1:], directions, lengths)
        alpha, g = np.empty((self._n, count)), np.empty((self._n, count))
        kernels.critical_values(
            starts,
            directions,
            lengths,
            self._segment_radius,
            centers,
            soi,
            candidates,
            count,
            alpha,
            g,
        )
        if count == k:
            return g
        full = np.full((self._n, k), np.inf)
        full[:, candidates[:count]] = g
        return full


def kernel_active_constraints(
    evaluator,
    shape_ids: np.ndarray,
    kept: int,
    active_count: int,
    violated: int,
    pruned: bool,
    chain: tuple[np.ndarray, np.ndarray] | None = None,
    chain_key: bytes | None = None,
    evaluation: object | None = None,
) -> ActiveConstraints:
    """The ActiveConstraints of one kernel evaluation, from ``evaluator``'s row buffers.

    ``evaluator`` is a compiled evaluator (its ``_rows``, ``_indices``,
    ``_segment_link``, ``_none``, ``_max_rows``, ``_abort`` and ``chain_ends``);
    ``kept`` rows were written, of ``active_count`` active pairs, ``violated``
    inside their SOI. ``chain``, ``chain_key`` and ``evaluation`` are the
    rows' fields of those names. Built as tuples: the NamedTuple's own
    constructor is a Python call of 17 arguments, on the loop's path.
    """
    r = evaluator._max_rows
    aborted = evaluator._abort and violated > r
    if kept == 0:
        if not active_count and chain is None and evaluation is None:
            return evaluator._none
        # No rows; pairs may be active without rows for them (r = 0).
        none = evaluator._none
        return tuple.__new__(
            ActiveConstraints,
            (
                *none[:8],
                active_count,
                active_count > 0,
                aborted,
                violated,
                None,
                False,  # no row to fade, as in the numpy evaluation
                chain,
                chain_key,
                evaluation,
            ),
        )
    n = evaluator._rows.shape[1] - 8
    scalars, jacobian = np.empty((3, kept)), np.empty((kept, n))
    ids, vectors = np.empty((2, kept), np.int64), np.empty((2, kept, 3))
    kernels.active_arrays(
        evaluator._rows,
        evaluator._indices,
        evaluator._segment_link,
        shape_ids,
        kept,
        r,
        pruned,
        scalars,
        jacobian,
        ids,
        vectors,
    )
    fields = (  # indexed, not unpacked: unpacking an array costs more
        scalars[0], scalars[1], jacobian, scalars[2], ids[0], ids[1], vectors[0], vectors[1],
    )  # fmt: skip
    return _rows_of(evaluator, fields, (active_count, violated), chain, chain_key, evaluation)


def _rows_of(evaluator, fields: tuple, counts: tuple[int, int], chain, chain_key, evaluation):
    """ActiveConstraints of kept rows: their eight arrays ``fields``, (active, violated) ``counts``.

    Built as a tuple: the NamedTuple's own constructor is a Python call of
    17 arguments, on the loop's path.
    """
    r = evaluator._max_rows
    active_count, violated = counts
    return tuple.__new__(
        ActiveConstraints,
        (
            *fields,
            active_count,
            active_count > r,
            evaluator._abort and violated > r,
            violated,
            None,
            evaluator.chain_ends,
            chain,
            chain_key,
            evaluation,
        ),
    )
