"""The activation zone's weights in numba: the loop forms of ``core.activation_zone``.

:func:`end_fades` is :func:`~oac_drake.core.activation_zone.end_fades`;
:func:`zone_blend` is ``AdaptiveController._blend`` with the zone's weights
and rows (``zone_weights``, ``zone_rows``, ``displaced_shares``). The
property tests hold them to the numpy functions.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.extra_rows import ROW_OBSTACLE, ROW_SELF


@njit(cache=True)
def end_fades(chain_points, act_points, act_links, act_obstacle_ids, act_kinds, zone, fades):
    """:func:`~oac_drake.core.activation_zone.end_fades` into ``fades`` (its first c entries).

    ``act_kinds`` empty: every row is an obstacle row.
    """
    last = chain_points.shape[0] - 2
    c = fades.shape[0]
    kinds = act_kinds.shape[0] > 0
    for j in range(c):
        fades[j] = 1.0
        link = act_links[j]
        if link >= last or (kinds and act_kinds[j] != 0):
            continue
        successor = False
        for k in range(c):
            if (
                act_links[k] == link + 1
                and act_obstacle_ids[k] == act_obstacle_ids[j]
                and not (kinds and act_kinds[k] != 0)
            ):
                successor = True
                break
        if not successor:
            continue
        e = 0.0
        for a in range(3):
            d = chain_points[link + 1, a] - act_points[j, a]
            e += d * d
        s = min(max(np.sqrt(e) / zone, 0.0), 1.0)
        fades[j] = s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def zone_blend(
    g,
    act_error,
    act_rate,
    act_kinds,
    zone,
    slot_rows,
    first_posture,
    error,
    rate,
    weight,
    steps,
    fades,
    shares,
    lead,
    widest,
    rate_scale,
):
    """``AdaptiveController._blend`` with core.activation_zone's weights and rows.

    Constraint row j (slot ``slot_rows[j]``) weighs w = s^2 (3 - 2 s) times
    ``fades[j]``, s = clip(1 - g / z_j, 0, 1), z_j its zone widened by
    ``lead`` seconds of its approach speed up to ``widest`` (obstacle rows;
    ``lead_zones``), and tracks max(0, E) and ``rate_scale`` times the
    approach rate plus the receding rate weighed by the smoothstep of
    clip(-g / zone, 0, 1) (``zone_rows``); the posture rows from the last one
    up keep 1 - w of the weights in decreasing order (``displaced_shares``),
    left in ``shares`` for the posture follow. ``weight`` comes in as the rows
    in use (1/0) and ``steps`` as the same; the constraint rows integrate at
    their weight's step, the self-collision ones (``act_kinds``, empty: none)
    at full step within ``zone`` and not beyond (``row_steps``).
    """
    c = g.shape[0]
    kinds = act_kinds.shape[0] > 0
    for j in range(c):
        z = zone
        if lead > 0.0 and not (kinds and act_kinds[j] != ROW_OBSTACLE):
            z = min(zone + lead * max(act_rate[j], 0.0), widest)
        s = min(max(1.0 - g[j] / z, 0.0), 1.0)
        w = s * s * (3.0 - 2.0 * s) * fades[j]
        row = slot_rows[j]
        error[row] = max(act_error[j], 0.0)
        depth = min(max(-g[j] / zone, 0.0), 1.0)
        receding = depth * depth * (3.0 - 2.0 * depth)
        rate[row] = rate_scale * (max(act_rate[j], 0.0) + receding * min(act_rate[j], 0.0))
        weight[row] = w
        # Insertion into the decreasing shares (c <= r rows).
        i = j
        while i > 0 and shares[i - 1] < w:
            shares[i] = shares[i - 1]
            i -= 1
        shares[i] = w
    for j in range(c):
        weight[first_posture - j] = 1.0 - shares[j]
    for i in range(weight.shape[0]):
        steps[i] = weight[i]
    for j in range(c):
        if kinds and act_kinds[j] == ROW_SELF:
            steps[slot_rows[j]] = 1.0 if g[j] < zone else 0.0
        else:
            steps[slot_rows[j]] = weight[slot_rows[j]]
