"""LeafSystem that turns plant state and obstacles into constraint rows."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import cast

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, InputPort, LeafSystem, OutputPort

from oac_drake.core.active_set import check_policy
from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.evaluation import CompiledEvaluation, CompiledEvaluator
from oac_drake.core.compiled.segment_evaluation import CompiledSegmentEvaluator
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import ActiveConstraints, ConstraintEvaluation, evaluate_constraints
from oac_drake.core.extra_rows import ChainState, RowSource
from oac_drake.core.extra_selection import with_extra_candidates
from oac_drake.core.forward_kinematics import SerialChainKinematics
from oac_drake.core.link_segments import world_segments
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.validation import check_number
from oac_drake.errors import InvalidInputError, excerpt
from oac_drake.model.arm import ArmKinematics

_log = logging.getLogger(__name__)


def _with_chain(chain, evaluation, state: np.ndarray, zeros=None) -> ActiveConstraints:
    """``evaluation``'s rows, carrying ``chain``, the state's bytes and the evaluation itself.

    Built as a tuple (the last three fields replaced), not by ``_replace``.
    ``zeros``: an int64 array of zeros, one per row a system keeps at most,
    given by a system with rows of the arm's own: its rows' kinds are given
    even when every row is an obstacle's (a controller that asks for such
    rows tells a system without them by kinds None).
    """
    fields = evaluation.active[:-3]
    if zeros is not None and evaluation.active.kinds is None:  # fields end with kinds, chain_ends
        fields = (*fields[:-2], zeros[: evaluation.active.g.shape[0]], fields[-1])
    return tuple.__new__(ActiveConstraints, (*fields, chain, state.tobytes(), evaluation))


class ObstacleConstraintSystem(LeafSystem):
    """Evaluates the obstacle constraints g = d_c - r_o >= 0 of an arm.

    .. pydrake_system::

        name: ObstacleConstraintSystem
        input_ports:
        - state
        - obstacles
        output_ports:
        - constraint_values
        - active_constraints
        - chain_kinematics
        - min_clearance

    ``state`` is the arm's [q; v] (2n) in the plant's per-instance order and
    ``obstacles`` an :class:`~oac_drake.core.ObstacleSet`, whose size may change
    between steps (ids keep their identity). ``constraint_values`` is the (n, k)
    array of g (eq. 15 in docs/method.md); ``active_constraints`` the
    :class:`~oac_drake.core.ActiveConstraints` of the active pairs (E_c, dE_c/dt
    and J_c, eqs. 21-24; J_c's column i is chain joint i, whatever the plant's
    velocity order), closest first, capped at r, with the count, the
    overload flags and the state's chain kinematics (``chain``, keyed by the
    state's bytes in ``chain_key``); ``chain_kinematics`` the (n+1, 3) chain
    points and (n, 3) world joint axes of the state; ``min_clearance`` the
    smallest g [m], +inf with no obstacle and exact whenever it is below the
    pruning margin. All outputs come from one cached evaluation of the two
    inputs; on the compiled path (``OAC_DRAKE_KERNELS``, see
    :mod:`oac_drake.core.compiled`) that evaluation keeps every pair's g in
    scratch only, and ``constraint_values`` computes them again when it is
    evaluated (the loop never asks for it).

    An arm with link volumes (``arm.link_segments``, capsules fixed on its
    links) has its critical points taken on their segments, g = d_c - r_link
    - r_o, each row's Jacobian that of the critical point fixed on the owning
    link; ``constraint_values`` then holds each link's smallest g.
    """

    def __init__(
        self,
        arm: ArmKinematics,
        max_rows: int | None = None,
        overload_policy: str = "abort",
        task_dimension: int = 3,
        influence_distance: float = 0.0,
        prune_margin: float | None = None,
        extra_rows: Sequence[RowSource] | None = (),
    ):
        """Checks the settings and declares the ports and the evaluation cache entry.

        Args:
            arm: the chain description from :func:`~oac_drake.model.add_arm`.
            max_rows: r, the rows available for constraints; n - task_dimension
                if None.
            overload_policy: "abort" (the patent's) or "closest".
            task_dimension: m, used only when max_rows is None.
            influence_distance: report pairs with g below this [m]. 0 (the
                method's rule) reports pairs inside the SOI; the QP controller
                uses a positive value to see pairs before they enter it.
            prune_margin: obstacles whose centre is farther than their SOI
                radius plus ``max(influence_distance, 0) + prune_margin`` from
                the arm's bounding box are skipped (a broadphase: cost grows with
                the obstacles near the arm). Rows are identical with and without
                it; ``constraint_values`` holds +inf and ``min_clearance`` a value
                of at least ``prune_margin`` for skipped obstacles. None (the
                default) evaluates every pair exactly; the scenario builder
                turns pruning on with 0.1 m.
            extra_rows: sources of the arm's own constraint rows (joint
                limits, self-collision; docs/limits.md), which join the
                obstacle pairs in ``active_constraints``: one active set, one
                cap r, one overload policy. ``constraint_values`` and
                ``min_clearance`` stay the obstacles' only.
        """
        super().__init__()
        n = arm.num_joints
        if max_rows is None:  # m = 3: a position task, 6: the full pose
            check_number(task_dimension, "task_dimension", low=0, high=n, integer=True)
            r = n - int(task_dimension)
        else:
            check_number(max_rows, "max_rows", low=0, integer=True)
            r = int(max_rows)
        self._arm = arm
        self._n = n
        self._max_rows = r
        self._policy = check_policy(overload_policy)
        check_number(influence_distance, "influence_distance", unit="m")
        self._influence = float(influence_distance)
        if prune_margin is not None:
            check_number(prune_margin, "prune_margin", low=0, unit="m")
        self._prune = (
            None if prune_margin is None else max(self._influence, 0.0) + float(prune_margin)
        )
        extra_rows = () if extra_rows is None else extra_rows
        if isinstance(extra_rows, (str, bytes)) or not hasattr(extra_rows, "__iter__"):
            raise InvalidInputError(
                f"extra_rows must be a sequence of row sources; got {excerpt(extra_rows)}"
            )
        extra_rows = tuple(extra_rows)  # a generator is read once
        for source in extra_rows:
            if not (
                callable(getattr(source, "values", None))
                and callable(getattr(source, "rows", None))
            ):
                raise InvalidInputError(
                    "extra_rows takes row sources (with values() and rows(), e.g. "
                    f"JointLimitRows, SelfCollisionRows); got {excerpt(source)}"
                )
            # A wrapper (NearerThan) is named by what it wraps.
            kind = type(getattr(source, "source", source)).__name__
            joints = getattr(source, "num_joints", n)
            if joints != n:
                raise InvalidInputError(f"a {kind} for {joints} joints; the arm has {n}")
            built_for = getattr(source, "built_for", None)
            if built_for is not None and built_for != arm.signature():
                raise InvalidInputError(
                    f"a {kind} built for another arm ({_describe_arm(built_for)}); this "
                    f"constraint system's arm is {_describe_arm(arm.signature())}: build "
                    "the rows on the arm of the constraint system"
                )
        self._extra_rows = extra_rows
        # The rows' kinds when every row is an obstacle's (read-only by use);
        # a selection keeps max(r, 1) rows at most.
        self._obstacle_kinds = np.zeros(max(r, 1), dtype=np.int64)
        self._q_index, self._v_index = arm.state_selectors()
        self._selectors = np.array([arm.position_indices, n + arm.velocity_indices], np.int64)
        self._prismatic = arm.prismatic if arm.prismatic.any() else None
        self._segments = arm.link_segments
        # The compiled kernels (OAC_DRAKE_KERNELS, see core.compiled), or the numpy path.
        self._compiled: CompiledEvaluator | None = None
        self._compiled_segments: CompiledSegmentEvaluator | None = None
        self._forward: SerialChainKinematics | CompiledChain = arm.forward
        # The kernels rank the obstacle pairs; extra rows are merged into
        # their r closest (core.extra_selection). Link volumes without any
        # segment take the numpy path (nothing to evaluate).
        if use_numba():
            settings = (r, self._policy, self._prismatic, self._influence, self._prune)
            if self._segments is None:
                self._forward = CompiledChain(arm.forward)
                self._compiled = CompiledEvaluator(n, *settings)
            elif self._segments.count:
                self._forward = CompiledChain(arm.forward)
                self._compiled_segments = CompiledSegmentEvaluator(self._segments, n, *settings)
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        # The rows' port is the one the loop reads every step: it evaluates,
        # and the other outputs read it (its value carries the evaluation),
        # so a step costs one calc into Python rather than a cache entry's
        # and a port's. Every output depends on the two inputs alone.
        evaluation_ticket = {
            self.input_port_ticket(self._state_port.get_index()),
            self.input_port_ticket(self._obstacles_port.get_index()),
        }
        self._values_port = self.DeclareAbstractOutputPort(
            "constraint_values",
            lambda: Value[object](np.zeros((n, 0))),
            self._calc_values,
            prerequisites_of_calc=evaluation_ticket,
        )
        self._active_port = self.DeclareAbstractOutputPort(
            "active_constraints",
            lambda: Value[object](ActiveConstraints.none(n)),
            self._calc_active,
            prerequisites_of_calc=evaluation_ticket,
        )
        self._chain_port = self.DeclareAbstractOutputPort(
            "chain_kinematics",
            lambda: Value[object](None),
            self._calc_chain,
            prerequisites_of_calc=evaluation_ticket,
        )
        self._clearance_port = self.DeclareVectorOutputPort(
            "min_clearance",
            BasicVector(1),
            self._calc_clearance,
            prerequisites_of_calc=evaluation_ticket,
        )
        self.DeclareInitializationPublishEvent(self._check_start)
        if self._compiled is not None or self._compiled_segments is not None:
            self._warm_up()

    @property
    def max_rows(self) -> int:
        """r, the number of constraint rows kept."""
        return self._max_rows

    @property
    def overload_policy(self) -> str:
        """What happens when more than r pairs are active."""
        return self._policy

    def get_state_input_port(self) -> InputPort:
        return self._state_port

    def get_obstacles_input_port(self) -> InputPort:
        return self._obstacles_port

    def get_constraint_values_output_port(self) -> OutputPort:
        return self._values_port

    def get_active_constraints_output_port(self) -> OutputPort:
        return self._active_port

    def get_min_clearance_output_port(self) -> OutputPort:
        return self._clearance_port

    def get_chain_kinematics_output_port(self) -> OutputPort:
        return self._chain_port

    def _warm_up(self) -> None:
        """Runs the kernels once, so that numba loads (or compiles) them here, not in a step.

        A cold numba cache costs seconds on the first call, a warm one tens of
        milliseconds: either would be a control step's deadline missed.
        """
        lower, upper = self._arm.lower_position_limits(), self._arm.upper_position_limits()
        q = np.clip(np.zeros(self._n), lower, upper)
        v = np.zeros(self._n)
        points, axes = self._forward.chain_points(q)
        # Both with active rows (an SOI over the whole arm) and without.
        for soi in (10.0, 1e-3):
            obstacles = ObstacleSet(points[-1:] + 1.0, soi_radii=soi)
            state = np.zeros(2 * self._n)
            state[self._selectors[0]] = q
            if self._extra_rows:
                self._compiled_with_extra(q, v, obstacles, state)
            elif self._compiled is not None:
                self._compiled.rows_at_state(
                    cast(CompiledChain, self._forward), state, self._selectors, obstacles
                )
            elif self._compiled_segments is not None:
                poses = cast(CompiledChain, self._forward).poses(q)
                self._compiled_segments.evaluate(poses, v, obstacles)

    def _calc_active(self, context, output):
        output.set_value(self._evaluate(context))

    def _check_start(self, context) -> None:
        """At each run's initialization: warns if a link starts inside an obstacle itself."""
        if not (self._state_port.HasValue(context) and self._obstacles_port.HasValue(context)):
            return
        rows = cast(ActiveConstraints, self._active_port.Eval(context))
        _warn_if_overlapping(rows.evaluation, cast(ObstacleSet, self._obstacles_port.Eval(context)))

    def _evaluate(self, context) -> ActiveConstraints:
        """The rows at the context's state and obstacles, carrying their evaluation."""
        state = cast(np.ndarray, self._state_port.Eval(context))
        obstacles = self._obstacles_port.Eval(context)
        if not isinstance(obstacles, ObstacleSet):
            raise InvalidInputError(
                f"the obstacles input port carries {type(obstacles).__name__}; "
                "it takes an ObstacleSet"
            )
        if self._compiled is not None and not self._extra_rows:
            forward = cast(CompiledChain, self._forward)
            # The kernel's rows carry the chain, the state and the evaluation.
            return self._compiled.rows_at_state(forward, state, self._selectors, obstacles)
        q, v = state[self._q_index], state[self._v_index]
        if self._extra_rows and (self._compiled is not None or self._compiled_segments is not None):
            return self._compiled_with_extra(q, v, obstacles, state)
        if self._compiled_segments is not None:
            poses = cast(CompiledChain, self._forward).poses(q)
            evaluation = self._compiled_segments.evaluate(poses, v, obstacles)
            return _with_chain((poses[:, :3, 3], poses[:-1, :3, 2]), evaluation, state)
        chain_state = segments = None
        if self._extra_rows or self._segments is not None:
            poses = self._arm.forward.poses(q)
            points, axes = poses[:, :3, 3], poses[:-1, :3, 2]
            if self._extra_rows:
                chain_state = ChainState(q, v, poses, points, axes, self._prismatic)
            if self._segments is not None:
                segments = world_segments(self._segments, poses)
        else:
            points, axes = self._arm.forward.chain_points(q)
        evaluated = evaluate_constraints(
            points,
            axes,
            v,
            obstacles,
            self._max_rows,
            self._policy,
            self._prismatic,
            self._influence,
            self._prune,
            extra_rows=self._extra_rows,
            chain_state=chain_state,
            segments=segments,
        )
        zeros = self._obstacle_kinds if self._extra_rows else None
        return _with_chain((points, axes), evaluated, state, zeros)

    def _compiled_with_extra(self, q, v, obstacles: ObstacleSet, state) -> ActiveConstraints:
        """The compiled evaluation of the obstacle pairs, the extra rows merged in."""
        poses = cast(CompiledChain, self._forward).poses(np.ascontiguousarray(q))
        points, axes = poses[:, :3, 3], poses[:-1, :3, 2]
        v = np.ascontiguousarray(v)
        evaluation: CompiledEvaluation
        if self._compiled is not None:
            evaluation = self._compiled.evaluate(points, axes, v, obstacles)
        else:
            evaluation = cast(CompiledSegmentEvaluator, self._compiled_segments).evaluate(
                poses, v, obstacles
            )
        active = with_extra_candidates(
            evaluation.active,
            self._extra_rows,
            ChainState(q, v, poses, points, axes, self._prismatic),
            self._max_rows,
            self._policy == "abort",
            self._influence,
            pairs_first=self._compiled is None,
        )
        if active is not evaluation.active:  # extra rows merged in
            evaluation = evaluation._replace(active=active)
        return _with_chain((points, axes), evaluation, state, self._obstacle_kinds)

    def _evaluation_of(self, context) -> ConstraintEvaluation | CompiledEvaluation:
        rows = cast(ActiveConstraints, self._active_port.Eval(context))
        return cast(ConstraintEvaluation | CompiledEvaluation, rows.evaluation)

    def _calc_values(self, context, output):
        evaluation = self._evaluation_of(context)
        if isinstance(evaluation, CompiledEvaluation):
            output.set_value(evaluation.full_g())
            return
        output.set_value(evaluation.g)

    def _calc_chain(self, context, output):
        output.set_value(cast(ActiveConstraints, self._active_port.Eval(context)).chain)

    def _calc_clearance(self, context, output):
        evaluation = self._evaluation_of(context)
        if isinstance(evaluation, CompiledEvaluation):
            smallest = evaluation.min_clearance
            if smallest == np.inf and evaluation.obstacles.count and self._prune is not None:
                smallest = self._prune  # every obstacle pruned
            output.SetAtIndex(0, smallest)
            return
        g = evaluation.g if evaluation.kept is None else evaluation.g[:, evaluation.kept]
        if g.size:
            output.SetAtIndex(0, g.min())
        else:
            # Nothing within the pruning margin (or no obstacle at all).
            output.SetAtIndex(0, np.inf if evaluation.g.size == 0 else self._prune)


def _describe_arm(signature: tuple) -> str:
    """An arm's signature (``ArmKinematics.signature``) as its joints' names and limits."""
    return ", ".join(f"{name} [{lower:.4g}, {upper:.4g}]" for name, lower, upper in signature)


def _warn_if_overlapping(evaluation, obstacles: ObstacleSet) -> None:
    """Warns when a link starts inside an obstacle itself, not only inside its SOI.

    The obstacles exert no force in these simulations, and a real arm that
    starts so has collided already: avoidance can only push the link out.
    """
    k = obstacles.count
    if k == 0:
        return
    g = evaluation.full_g() if isinstance(evaluation, CompiledEvaluation) else evaluation.g
    # g = d - r_link - r_soi, so the gap to the obstacle itself is g + r_soi - r.
    gap = g[:, :k] + (obstacles.soi_radii - obstacles.physical_radii)[None, :]
    if not gap.size or gap.min() >= 0.0:
        return
    link, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
    _log.warning(
        "link %d starts %.1f mm inside obstacle %d (its radius %.3f m; a cover sphere's, for "
        "a shape): the arm and the obstacle overlap from the start, and avoidance can only "
        "push the link out",
        link,
        -1e3 * gap[link, j],
        int(obstacles.ids[j]),
        float(obstacles.physical_radii[j]),
    )
