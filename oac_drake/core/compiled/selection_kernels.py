"""numba kernel of the extra candidates' selection (core.extra_selection).

The obstacle pairs come ranked and capped from the evaluators; this kernel
gathers the extra candidates (joint limits, self pairs) within the influence
distance and keeps the r first of both in the order of the numpy path's
candidate matrix: by g (NaN last), then, on the chain's own segments, by
link, then pairs before extra candidates, then each kind's own order.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _comes_first(g_a, link_a, extra_a, rank_a, g_b, link_b, extra_b, rank_b, by_link):
    """Whether candidate a sorts before candidate b (lexicographic keys, NaN g last)."""
    nan_a, nan_b = g_a != g_a, g_b != g_b
    if nan_a != nan_b:
        return nan_b
    if not nan_a and g_a != g_b:
        return g_a < g_b
    if by_link and link_a != link_b:
        return link_a < link_b
    if extra_a != extra_b:
        return extra_b
    return rank_a < rank_b


@njit(cache=True)
def select_with_extras(
    values, influence, pair_g, pair_links, max_rows, by_link,
    extra_links, extra_columns, extra_g, kept_extra, kept_index,
):  # fmt: skip
    """Gathers the extra candidates and selects the r first of them and the pairs.

    Args:
        values: (n, W) the extra candidates' g, +inf where there is none.
        influence: candidates with g below it (or NaN) are active.
        pair_g: (p,) the kept obstacle pairs' g, in their selection order.
        pair_links: (p,) their links.
        max_rows: r.
        by_link: rank ties in g by link (the chain's own segments).
        extra_links: (n W,) out: the active candidates' links, row-major.
        extra_columns: (n W,) out: their columns.
        extra_g: (n W,) out: their g.
        kept_extra: (>= r,) bool out: whether each kept row is an extra one.
        kept_index: (>= r,) out: each kept row's pair, or its extra candidate.

    Returns:
        (active extra candidates, those inside their SOI, rows kept); no row
        is kept when no extra candidate is active.
    """
    n, width = values.shape
    active = 0
    violated = 0
    for i in range(n):
        for j in range(width):
            value = values[i, j]
            if not value >= influence:  # NaN counts as active
                extra_links[active] = i
                extra_columns[active] = j
                extra_g[active] = value
                active += 1
                if not value >= 0.0:
                    violated += 1
    if influence <= 0.0:
        violated = active
    if active == 0:
        return 0, 0, 0
    pairs = pair_g.shape[0]
    total = pairs + active
    kept = min(max_rows, total)
    taken = np.zeros(total, dtype=np.bool_)
    for slot in range(kept):
        best = -1
        for c in range(total):
            if taken[c]:
                continue
            if best >= 0:
                if c < pairs:
                    g_c, link_c, extra_c, rank_c = pair_g[c], pair_links[c], False, c
                else:
                    e = c - pairs
                    g_c, link_c, extra_c, rank_c = extra_g[e], extra_links[e], True, e
                if best < pairs:
                    g_b, link_b, extra_b, rank_b = pair_g[best], pair_links[best], False, best
                else:
                    e = best - pairs
                    g_b, link_b, extra_b, rank_b = extra_g[e], extra_links[e], True, e
                if not _comes_first(
                    g_c, link_c, extra_c, rank_c, g_b, link_b, extra_b, rank_b, by_link
                ):
                    continue
            best = c
        taken[best] = True
        kept_extra[slot] = best >= pairs
        kept_index[slot] = best - pairs if best >= pairs else best
    return active, violated, kept
