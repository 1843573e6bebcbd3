"""Extra candidates (joint limits, self pairs) merged into an obstacle selection capped at r.

:func:`~oac_drake.core.evaluation.evaluate_constraints` ranks the obstacle
pairs and the extra candidates in one selection. A compiled evaluator ranks
the obstacle pairs alone and keeps the r closest; no obstacle pair beyond
those r can be among the r closest of the union, so merging the extra
candidates into the kept rows gives the same selection, ties broken the same
way (the order of the numpy path's candidate matrix), and the same counts.
The gathering and the ranking are one numba call
(:func:`~oac_drake.core.compiled.selection_kernels.select_with_extras`); the
rows are merged by :func:`~oac_drake.core.extra_rows.merge_extra_rows`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from oac_drake.core.active_set import ActiveSet
from oac_drake.core.compiled.selection_kernels import select_with_extras as _select_with_extras
from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.extra_rows import ChainState, RowSource, merge_extra_rows


def with_extra_candidates(
    active: ActiveConstraints,
    sources: Sequence[RowSource],
    state: ChainState,
    max_rows: int,
    abort: bool,
    influence_distance: float,
    pairs_first: bool,
) -> ActiveConstraints:
    """The rows of the obstacle pairs and the extra candidates, closest first, capped at r.

    Args:
        active: the obstacle pairs' rows, closest first, at most r of them,
            with the counts of all active obstacle pairs (a compiled
            evaluator's ``active``).
        sources: the extra row sources, in column order.
        state: the chain state the rows were evaluated at.
        max_rows: r.
        abort: whether the policy is "abort".
        influence_distance: candidates with g below this are active.
        pairs_first: the candidates are link volumes' segment pairs, whose
            rows come before every extra candidate's in the numpy path's
            matrix; False for the chain's own segments, where a link's pairs
            come before the extra candidates of that link only.

    Returns:
        The merged ActiveConstraints (its ``kinds`` tell the rows apart when
        an extra row is kept), with the counts of both kinds of candidate.
    """
    blocks = [source.values(state) for source in sources]
    widths = [block.shape[1] for block in blocks]
    values = np.ascontiguousarray(blocks[0] if len(blocks) == 1 else np.hstack(blocks))
    size, slots = values.size, max(max_rows, 1)
    extra_links, extra_columns = np.empty(size, np.int64), np.empty(size, np.int64)
    extra_g = np.empty(size)
    kept_extra, kept_index = np.empty(slots, np.bool_), np.empty(slots, np.int64)
    extra, violated_extra, kept = _select_with_extras(
        values, float(influence_distance), active.g,
        np.ascontiguousarray(active.links, dtype=np.int64), max_rows, not pairs_first,
        extra_links, extra_columns, extra_g, kept_extra, kept_index,
    )  # fmt: skip
    if not extra:
        # No extra candidate is active: the pairs' counts and flags stand
        # (none inside its zone is inside its margin either).
        return active
    count = active.count + extra
    violated = active.violated + violated_extra
    overloaded, aborted = count > max_rows, abort and violated > max_rows
    is_extra, index = kept_extra[:kept], kept_index[:kept]
    pair_rows = kept - int(np.count_nonzero(is_extra))  # a prefix of the pairs' rows
    changes: dict = dict(count=count, overloaded=overloaded, aborted=aborted, violated=violated)
    if pair_rows == 0:
        changes["chain_ends"] = False  # no pair row to fade, as in the numpy path
    # The pairs' rows cut to those kept; with only extra rows kept, the merge
    # writes every row field anyway.
    if pair_rows < active.g.shape[0] and (pair_rows or not kept):
        changes.update(
            error=active.error[:pair_rows],
            error_rate=active.error_rate[:pair_rows],
            jacobian=active.jacobian[:pair_rows],
            g=active.g[:pair_rows],
            links=active.links[:pair_rows],
            obstacle_ids=active.obstacle_ids[:pair_rows],
            points=active.points[:pair_rows],
            normals=active.normals[:pair_rows],
        )
    rows = active._replace(**changes)
    chosen, chosen_links = np.zeros(kept, dtype=np.intp), np.zeros(kept, dtype=np.intp)
    candidates = index[is_extra]
    chosen[is_extra] = 1 + extra_columns[candidates]  # column 0 stands for every pair
    chosen_links[is_extra] = extra_links[candidates]
    selected = ActiveSet(chosen_links, chosen, count, overloaded, aborted)
    return merge_extra_rows(rows, selected, 1, sources, widths, state)
