"""Self-collision as constraint rows: g = d - r_a - r_b - margin >= 0 for pairs of link capsules.

Each link volume is a capsule, the points within r of a segment fixed on its
link. For a pair (a, b), d is the distance of the two segments' closest
points c_a and c_b (:mod:`oac_drake.core.segment_pairs`), and with the unit
normal u = (c_b - c_a) / d,

    dg/dtheta = u^T (J_b - J_a)

where J_a, J_b are the Jacobians of c_a and c_b taken as points fixed on
their links: as for an obstacle's critical point (eqs. 23-24 in
docs/method.md), sliding a closest point along its segment changes d only
to second order. The base (link -1) does not move. A row belongs to the
pair's distal link b (its row in the candidate matrix) and has the id
-3 - p for pair p, so that its key never meets an obstacle's or a joint
limit's. Design reasoning: docs/limits.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.constraint_rows import MIN_DIRECTION_NORM
from oac_drake.core.extra_rows import ROW_SELF, ChainState, RowBlock
from oac_drake.core.jacobians import projected_jacobians
from oac_drake.core.segment_pairs import SegmentPairs, closest_segment_points
from oac_drake.errors import InvalidInputError

#: Link index of the base (fixed in the world).
BASE_LINK = -1
#: ids of self-collision rows are FIRST_SELF_ID - p for pair p.
FIRST_SELF_ID = -3
#: Default margin [m]: the rows hold the capsules this far apart.
DEFAULT_SELF_MARGIN = 0.02


@dataclass(frozen=True)
class SelfCollisionSettings:
    """What a controller's self-collision rows check.

    Attributes:
        margin: [m] the clearance the rows keep between link capsules (their
            "SOI": a pair's row is active while the capsules are closer).
        skip: link pairs (a, b) never checked (chain indices, -1 the base);
            None: adjacent links, the links whose capsules overlap at the
            arm's home configuration, and pairs across one link whose
            capsules cannot come within ``margin`` anywhere in the two
            joints' ranges
            (:func:`~oac_drake.model.self_pairs.default_skipped_pairs`).
    """

    margin: float = DEFAULT_SELF_MARGIN
    skip: tuple[tuple[int, int], ...] | None = None


class SelfCollisionRows:
    """The self-collision constraints of capsule pairs, precomputed for the per-step path.

    Args:
        num_joints: n.
        links: (k,) each capsule's link: 0..n-1, or :data:`BASE_LINK`.
        ends: (k, 2, 3) each capsule's segment ends, in its link's joint frame
            (the frame of ``SerialChainKinematics.poses``), in the world for
            the base.
        radii: (k,) capsule radii [m].
        pairs: (P, 2) capsule indices of the pairs checked; a pair's links
            must differ.
        margin: [m] >= 0, the clearance the rows keep.
        prune_distance: if given, a pair whose capsules' bounding spheres
            show g >= this [m] is not evaluated: its value is +inf (a
            broadphase; the rows selected with an influence distance below
            it are the same as without). None: every pair is exact.
        scale: a factor per pair (scalar or (P,)) in (0, 1]: the rows are g
            and J times it, so that gains set for a heavier point keep a
            light pair (a hand against the base) within their discrete
            damping bound (see
            :func:`~oac_drake.model.self_pairs.self_pair_row_scales`); the
            pruning reads the unscaled distance. None: 1.

    Raises:
        InvalidInputError: inconsistent shapes, a link out of range, a pair of
            one link, a negative radius or margin, a scale outside (0, 1].
    """

    def __init__(
        self,
        num_joints,
        links,
        ends,
        radii,
        pairs,
        margin=DEFAULT_SELF_MARGIN,
        prune_distance=None,
        scale=None,
    ):
        """Checks the capsules and pairs and orders each pair proximal link first."""
        links = np.asarray(links, dtype=int).ravel()
        ends = np.asarray(ends, dtype=float)
        radii = np.asarray(radii, dtype=float).ravel()
        pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        k = links.size
        if ends.shape != (k, 2, 3) or radii.shape != (k,) or not np.isfinite(ends).all():
            raise InvalidInputError(
                f"{k} capsules need (k, 2, 3) finite ends and (k,) radii; "
                f"got {ends.shape} and {radii.shape}"
            )
        if k and (links.min() < BASE_LINK or links.max() >= num_joints):
            raise InvalidInputError(f"capsule links must be in [-1, {num_joints}); got {links}")
        if not (np.isfinite(radii).all() and (radii >= 0).all()):
            raise InvalidInputError(f"capsule radii must be finite and >= 0; got {radii}")
        if pairs.size and (pairs.min() < 0 or pairs.max() >= k):
            raise InvalidInputError(f"pairs must index the {k} capsules; got {pairs.tolist()}")
        if (links[pairs[:, 0]] == links[pairs[:, 1]]).any():
            raise InvalidInputError("a self-collision pair must join two different links")
        if not (np.isfinite(margin) and margin >= 0):
            raise InvalidInputError(f"the self-collision margin must be >= 0 [m]; got {margin}")
        scale = np.asarray(1.0 if scale is None else scale, float)
        if scale.size not in (1, pairs.shape[0]) or scale.ndim > 1:
            raise InvalidInputError(
                f"self-collision row scales: one, or one per pair ({pairs.shape[0]}); "
                f"got {scale.size}"
            )
        scale = np.broadcast_to(scale.ravel(), (pairs.shape[0],)).copy()
        if not (np.isfinite(scale).all() and (scale > 0.0).all() and (scale <= 1.0).all()):
            raise InvalidInputError(f"self-collision row scales must be in (0, 1]; got {scale}")
        # Proximal capsule first, so that the row's link is the pair's distal one.
        swap = links[pairs[:, 0]] > links[pairs[:, 1]]
        pairs[swap] = pairs[swap][:, ::-1]
        self.num_joints = int(num_joints)
        #: The signature of the arm these rows were built for, or None (see
        #: ``JointLimitRows.built_for``).
        self.built_for: tuple | None = None
        self.pairs = pairs
        self.margin = float(margin)
        self.radii = radii
        self.scale = scale
        self._links = links
        # Homogeneous segment ends, (k, 4, 2); the base's pose is the identity.
        self._ends = np.concatenate([ends, np.ones((k, 2, 1))], axis=2).transpose(0, 2, 1)
        self._offset = radii[pairs[:, 0]] + radii[pairs[:, 1]] + self.margin
        self._link_a = links[pairs[:, 0]]
        self._link_b = links[pairs[:, 1]]
        self._columns = np.arange(pairs.shape[0])
        self._ids = FIRST_SELF_ID - self._columns
        self._on_base = links == BASE_LINK
        self._frames = np.where(self._on_base, 0, links)
        # Bounding spheres: about the segment's middle, half its length plus the radius.
        self._middles = np.concatenate([ends.mean(axis=1), np.ones((k, 1))], axis=1)[:, :, None]
        bounds = 0.5 * np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1) + radii
        self._prune = (
            None
            if prune_distance is None
            else bounds[pairs[:, 0]] + bounds[pairs[:, 1]] + self.margin + float(prune_distance)
        )
        self._kernels = _SelfPairKernels(self) if use_numba() else None

    @property
    def num_pairs(self) -> int:
        """P, the number of capsule pairs checked."""
        return self.pairs.shape[0]

    def segments(self, poses: np.ndarray) -> np.ndarray:
        """(k, 2, 3) the capsules' segment ends in the world."""
        world = poses[self._frames] @ self._ends
        world[self._on_base] = self._ends[self._on_base]
        return world[:, :3, :].transpose(0, 2, 1)

    def values(self, state: ChainState) -> np.ndarray:
        """(n, P) g of every pair in the row of its distal link, +inf elsewhere (and if pruned)."""
        if self._kernels is not None:
            return self._kernels.values(state.poses)
        g = np.full((self.num_joints, self.num_pairs), np.inf)
        columns = self._columns
        if self._prune is not None:
            middles = (state.poses[self._frames] @ self._middles)[:, :3, 0]
            middles[self._on_base] = self._middles[self._on_base, :3, 0]
            gaps = middles[self.pairs[:, 0]] - middles[self.pairs[:, 1]]
            near = np.einsum("ij,ij->i", gaps, gaps) < self._prune * self._prune
            if not near.any():
                return g
            columns = columns[near]
        closest = self._closest(state.poses, columns)
        g[self._link_b[columns], columns] = self.scale[columns] * (
            closest.distances - self._offset[columns]
        )
        return g

    def rows(self, links: np.ndarray, columns: np.ndarray, state: ChainState) -> RowBlock:
        """The rows of the pairs ``columns`` (``links`` is each one's distal link)."""
        if self._kernels is not None:
            return self._kernels.rows(links, columns, state, self._ids[columns])
        closest = self._closest(state.poses, columns)
        gap = closest.points_b - closest.points_a
        distances = closest.distances
        normals = gap / np.maximum(distances, MIN_DIRECTION_NORM)[:, None]
        touching = distances <= MIN_DIRECTION_NORM
        if touching.any():  # the segments cross: any direction normal to both will do
            normals[touching] = self._crossing_normals(state.poses, columns[touching])
        link_a, link_b = self._link_a[columns], self._link_b[columns]
        origins, axes = state.points[:-1], state.axes
        row_b = projected_jacobians(
            closest.points_b, normals, link_b, origins, axes, state.prismatic
        )
        row_a = projected_jacobians(
            closest.points_a, normals, np.maximum(link_a, 0), origins, axes, state.prismatic
        )
        row_a *= (link_a >= 0)[:, None]  # the base does not move
        scale = self.scale[columns]
        jacobian = scale[:, None] * (row_b - row_a)
        g = scale * (distances - self._offset[columns])
        return RowBlock(
            g,
            -(jacobian @ state.theta_dot),
            jacobian,
            links,
            self._ids[columns],
            closest.points_b,
            normals,
            ROW_SELF,
        )

    def _closest(self, poses: np.ndarray, columns: np.ndarray):
        if self._kernels is not None:
            return self._kernels.closest(poses, columns)
        segments = self.segments(poses)
        a, b = self.pairs[columns, 0], self.pairs[columns, 1]
        return closest_segment_points(
            segments[a, 0], segments[a, 1], segments[b, 0], segments[b, 1]
        )

    def _crossing_normals(self, poses: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """A unit normal to both segments of each pair (to the first if they are parallel)."""
        segments = self.segments(poses)
        a, b = self.pairs[columns, 0], self.pairs[columns, 1]
        da = segments[a, 1] - segments[a, 0]
        db = segments[b, 1] - segments[b, 0]
        normal = np.cross(da, db)
        norm = np.linalg.norm(normal, axis=1)
        fallback = np.cross(da, np.where(np.abs(da[:, 2:3]) < 0.9, [[0, 0, 1.0]], [[1.0, 0, 0]]))
        normal = np.where((norm > MIN_DIRECTION_NORM)[:, None], normal, fallback)
        lengths = np.linalg.norm(normal, axis=1, keepdims=True)
        return np.where(lengths > 0, normal / np.where(lengths > 0, lengths, 1.0), [[1.0, 0, 0]])


class _SelfPairKernels:
    """The compiled values and closest points of a :class:`SelfCollisionRows` (its scratch).

    The kernels (:mod:`oac_drake.core.compiled.self_pair_kernels`) run once
    here, so that numba loads or compiles them at construction, not in a
    control step.
    """

    def __init__(self, rows: SelfCollisionRows):
        """Takes the rows' constants in the kernels' layout and warms the kernels up."""
        from oac_drake.core.compiled import self_pair_kernels

        self._module = self_pair_kernels
        k = rows.radii.size
        self._frames = np.ascontiguousarray(rows._frames, dtype=np.int64)
        self._on_base = np.ascontiguousarray(rows._on_base)
        self._ends = np.ascontiguousarray(rows._ends)
        self._middles = np.ascontiguousarray(rows._middles[:, :, 0])
        self._pairs = np.ascontiguousarray(rows.pairs, dtype=np.int64)
        self._link_a = np.ascontiguousarray(rows._link_a, dtype=np.int64)
        self._link_b = np.ascontiguousarray(rows._link_b, dtype=np.int64)
        self._prismatic = np.zeros(rows.num_joints, dtype=bool)  # a state without the flags
        self._offset = np.ascontiguousarray(rows._offset)
        self._scale = np.ascontiguousarray(rows.scale)
        self._prune = np.ascontiguousarray(np.zeros(0) if rows._prune is None else rows._prune)
        self._segments = np.empty((k, 2, 3))
        self._centres = np.empty((k, 3))
        self._g = np.empty((rows.num_joints, rows.num_pairs))
        poses = np.tile(np.eye(4), (rows.num_joints + 1, 1, 1))
        self.values(poses)
        self.closest(poses, np.arange(min(rows.num_pairs, 1), dtype=np.int64))
        n = rows.num_joints
        state = ChainState(np.zeros(n), np.zeros(n), poses, poses[:, :3, 3], poses[:-1, :3, 2])
        first = np.arange(min(rows.num_pairs, 1), dtype=np.int64)
        self.rows(first, first, state, first)

    def values(self, poses: np.ndarray) -> np.ndarray:
        """:meth:`SelfCollisionRows.values` at the link frames' ``poses``."""
        self._place(poses)
        self._module.self_pair_values(
            self._segments, self._centres, self._pairs, self._link_b, self._offset,
            self._scale, self._prune, self._g,
        )  # fmt: skip
        return self._g.copy()

    def closest(self, poses: np.ndarray, columns: np.ndarray) -> SegmentPairs:
        """The closest points of the pairs ``columns`` (only the points and distances)."""
        self._place(poses)
        c = columns.shape[0]
        points_a, points_b, distances = np.empty((c, 3)), np.empty((c, 3)), np.empty(c)
        self._module.self_pair_points(
            self._segments, self._pairs, np.ascontiguousarray(columns, dtype=np.int64),
            points_a, points_b, distances,
        )  # fmt: skip
        return SegmentPairs(np.empty(0), np.empty(0), points_a, points_b, distances)

    def rows(
        self, links: np.ndarray, columns: np.ndarray, state: ChainState, ids: np.ndarray
    ) -> RowBlock:
        """:meth:`SelfCollisionRows.rows` of the pairs ``columns``."""
        self._place(state.poses)
        c, n = columns.shape[0], state.theta_dot.shape[0]
        g, error_rate, jacobian = np.empty(c), np.empty(c), np.empty((c, n))
        points, normals = np.empty((c, 3)), np.empty((c, 3))
        self._module.self_pair_rows(
            self._segments, self._pairs, np.ascontiguousarray(columns, dtype=np.int64),
            self._link_a, self._link_b, self._offset, self._scale,
            np.ascontiguousarray(state.points[:-1]), np.ascontiguousarray(state.axes),
            self._prismatic if state.prismatic is None else state.prismatic,
            np.ascontiguousarray(state.theta_dot, dtype=float), MIN_DIRECTION_NORM,
            g, error_rate, jacobian, points, normals,
        )  # fmt: skip
        return RowBlock(g, error_rate, jacobian, links, ids, points, normals, ROW_SELF)

    def _place(self, poses: np.ndarray) -> None:
        self._module.place_capsules(
            np.ascontiguousarray(poses), self._frames, self._on_base, self._ends,
            self._middles, self._segments, self._centres,
        )  # fmt: skip
