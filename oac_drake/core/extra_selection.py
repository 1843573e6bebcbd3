"""Extra candidates (joint limits, self pairs) merged into an obstacle selection capped at r.

:func:`~oac_drake.core.evaluation.evaluate_constraints` ranks the obstacle
pairs and the extra candidates in one selection. A compiled evaluator ranks
the obstacle pairs alone and keeps the r closest; no obstacle pair beyond
those r can be among the r closest of the union, so merging the extra
candidates into the kept rows gives the same selection, ties broken the same
way (the order of the numpy path's candidate matrix), and the same counts.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from oac_drake.core.active_set import ActiveSet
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
    values = np.hstack(blocks)
    # Not "g < influence": a NaN value is unknown, so it counts as active.
    links, columns = np.nonzero(~(values >= influence_distance))  # row-major: the matrix's order
    g_extra = values[links, columns]
    violated_extra = (
        links.size if influence_distance <= 0.0 else int(np.count_nonzero(~(g_extra >= 0.0)))
    )
    count = active.count + links.size
    violated = active.violated + violated_extra
    overloaded, aborted = count > max_rows, abort and violated > max_rows
    pairs = active.g.shape[0]
    rows = active._replace(count=count, overloaded=overloaded, aborted=aborted, violated=violated)
    if not links.size:
        return rows
    if not pairs:
        # Extra candidates alone: the matrix's order is their row-major order.
        order = np.argsort(g_extra, kind="stable")[:max_rows]
        rows = rows._replace(chain_ends=False)
        selected = ActiveSet(links[order], 1 + columns[order], count, overloaded, aborted)
        return merge_extra_rows(rows, selected, 1, sources, widths, state)
    g = np.concatenate((active.g, g_extra))
    is_extra = np.arange(g.size) >= pairs
    # Within each kind, the rank it comes in (the pairs' is their selection order).
    rank = np.concatenate((np.arange(pairs), np.arange(links.size)))
    if pairs_first:
        kept = np.lexsort((rank, is_extra, g))[:max_rows]
    else:  # a link's pairs, then its extra candidates, link by link
        kept = np.lexsort((rank, is_extra, np.concatenate((active.links, links)), g))[:max_rows]
    pair_rows = int(np.count_nonzero(kept < pairs))  # a prefix of the pairs' rows
    if pair_rows < pairs:
        rows = rows._replace(
            error=active.error[:pair_rows],
            error_rate=active.error_rate[:pair_rows],
            jacobian=active.jacobian[:pair_rows],
            g=active.g[:pair_rows],
            links=active.links[:pair_rows],
            obstacle_ids=active.obstacle_ids[:pair_rows],
            points=active.points[:pair_rows],
            normals=active.normals[:pair_rows],
        )
    if pair_rows == 0:
        rows = rows._replace(chain_ends=False)  # no pair row to fade, as in the numpy path
    is_kept_extra = kept >= pairs
    extra = kept[is_kept_extra] - pairs
    chosen = np.zeros(kept.size, dtype=np.intp)
    chosen_links = np.zeros(kept.size, dtype=np.intp)
    chosen[is_kept_extra] = 1 + columns[extra]  # column 0 stands for every pair
    chosen_links[is_kept_extra] = links[extra]
    selected = ActiveSet(chosen_links, chosen, count, overloaded, aborted)
    return merge_extra_rows(rows, selected, 1, sources, widths, state)
