"""Weights of constraint rows across the activation zone outside an SOI.

See docs/smooth_avoidance.md: a pair within ``zone`` of its SOI enters the
adaptive controller's torque with a weight that rises smoothly from 0 at the
zone's outer edge to 1 at the SOI boundary, so that the torque changes with
the state and not with the pair's arrival in the active set.
"""

from __future__ import annotations

import numpy as np

from oac_drake.core.extra_rows import ROW_OBSTACLE, ROW_SELF


def zone_weights(g: np.ndarray, zone: float | np.ndarray) -> np.ndarray:
    """W = s^2 (3 - 2 s), s = clip(1 - g / zone, 0, 1), for ``zone`` > 0 (one, or one per row).

    0 at g >= zone, 1 at g <= 0, with zero slope at both ends.
    """
    s = np.clip(1.0 - g / zone, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def lead_zones(
    error_rate: np.ndarray, kinds: np.ndarray | None, zone: float, lead: tuple[float, float]
) -> np.ndarray:
    """(c,) each row's zone: ``zone`` widened by ``lead`` = (T, widest) of its approach speed.

    An obstacle row's zone is min(zone + T max(0, dE/dt), widest), so a fast
    link is weighed in from farther out and its approach damper ramps in over
    a longer way; a slow one keeps ``zone``. The other rows (joint limits,
    self-collision) keep ``zone``. T = 0 leaves every row at ``zone``;
    ``widest`` is at least ``zone`` (``adaptive_config.zone_lead``).
    """
    time, widest = lead
    zones = np.full(error_rate.shape[0], zone)
    if time > 0.0:
        widened = np.minimum(zone + time * np.maximum(error_rate, 0.0), widest)
        zones = widened if kinds is None else np.where(kinds == ROW_OBSTACLE, widened, zone)
    return zones


def zone_rows(
    g: np.ndarray, error: np.ndarray, error_rate: np.ndarray, zone: float, rate_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The error and rate a constraint row tracks, inside the zone or the SOI.

    The error is the patent's max(0, -g) (eq. 12). The rate keeps the approach
    speed max(0, -dg/dt) everywhere: a damper on a link coming closer. A
    receding link's rate min(0, -dg/dt) is weighed in with the depth inside
    the SOI, by the smoothstep of clip(-g / zone, 0, 1): 0 at the SOI boundary,
    the patent's full -dg/dt (eq. 22) from ``zone`` deep. Damping of a
    receding link that stopped at the boundary would step the force there by
    the damping times the exit speed; weighed so, the rate is continuous in g.

    Args:
        g: (c,) constraint values.
        error: (c,) E_c = -g of the rows (21).
        error_rate: (c,) dE_c/dt = -dg/dt (22).
        zone: the activation zone's width [m], > 0.
        rate_scale: the factor on the rate (the start ramp, :func:`start_ramp`).

    Returns:
        (error, rate) of the rows, each (c,).
    """
    depth = np.clip(-g / zone, 0.0, 1.0)
    receding = depth * depth * (3.0 - 2.0 * depth)
    rate = np.maximum(error_rate, 0.0) + receding * np.minimum(error_rate, 0.0)
    return np.maximum(error, 0.0), rate_scale * rate


def start_ramp(t: float, ramp: float) -> float:
    """The smoothstep of clip(t / ramp, 0, 1): 0 at switch-on, 1 from ``ramp`` [s] on; 1 for ramp 0.

    A pair already moving in the zone when the controller starts would meet
    the full approach damper in the first step; its rate comes in over ``ramp``.
    """
    if ramp <= 0.0:
        return 1.0
    s = min(max(t / ramp, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def end_fades(
    chain_points: np.ndarray,
    points: np.ndarray,
    links: np.ndarray,
    obstacle_ids: np.ndarray,
    obstacle_rows: np.ndarray | None,
    zone: float,
) -> np.ndarray:
    """(c,) how much of each row's weight is left as its critical point nears its link's far end.

    On the chain's own segments a pair whose critical point reaches the far
    end of link i (the joint it shares with link i+1) leaves the active set,
    since link i+1's pair with the same obstacle is at least as close there
    (``select_active``). When that pair has a row too, link i's row fades out
    before it leaves, by the smoothstep of clip(e / zone, 0, 1), e the point's
    distance from that end, so that the two rows of one point become one
    without a step. A row whose successor pair has no row (the rows are
    capped at r) keeps its weight: fading it would leave the contact to no
    row. The last link, and the rows that are not obstacle rows, keep 1.

    Args:
        chain_points: (n+1, 3) joint origins and tip.
        points: (c, 3) the rows' critical points.
        links: (c,) their links.
        obstacle_ids: (c,) their obstacles' ids.
        obstacle_rows: (c,) bool, which rows are obstacle rows; None: all.
        zone: the fade's length [m], > 0.
    """
    last = chain_points.shape[0] - 2
    ends = chain_points[np.minimum(links + 1, last + 1)]
    s = np.clip(np.linalg.norm(ends - points, axis=1) / zone, 0.0, 1.0)
    fades = s * s * (3.0 - 2.0 * s)
    successor = (links[:, None] + 1 == links[None, :]) & (
        obstacle_ids[:, None] == obstacle_ids[None, :]
    )
    if obstacle_rows is not None:
        successor &= obstacle_rows[None, :]
    keep = ~successor.any(axis=1)
    keep |= links >= last if obstacle_rows is None else (links >= last) | ~obstacle_rows
    return np.where(keep, 1.0, fades)


def row_steps(
    weights: np.ndarray, kinds: np.ndarray | None, g: np.ndarray, zone: float
) -> np.ndarray:
    """(c,) the fraction of a full integration step each constraint row's integrals take.

    Obstacle and joint-limit rows integrate at their weight's step: a row
    adapts as much as it counts, so a pair that sits far out in a (widened)
    zone does not wind its gains up at a weight near 0 for a small change of
    weight to step the torque with later. Self-collision rows integrate at
    full step within ``zone`` of their margin (g < zone), whatever their
    weight, and not at all beyond it (where a constraint system wired with
    a wider influence distance than the zone reports them).

    Args:
        weights: (c,) the rows' weights.
        kinds: (c,) their kinds, or None: every row an obstacle row.
        g: (c,) the rows' values.
        zone: the activation zone's width [m].
    """
    if kinds is None:
        return weights.copy()
    return np.where(kinds == ROW_SELF, (g < zone).astype(float), weights)


def displaced_shares(weights: np.ndarray) -> np.ndarray:
    """The constraint weights in decreasing order: the posture rows' shares, last row first.

    The lowest-priority posture row gives way to the largest weight, the next
    row to the next largest, and so on. Ordered by weight rather than by g,
    the shares stay continuous when a row fades out (a fading row need not be
    the farthest pair).
    """
    return np.sort(weights)[::-1]


def constraint_weights(
    active, c: int, chain_points: np.ndarray, zone: float, lead: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """(c,) the weights of the first c rows of ``active`` (an ActiveConstraints).

    The zone weight of each row's g in its own zone (:func:`lead_zones`),
    times its end fade when the rows are on the chain's own segments
    (``active.chain_ends``, :func:`end_fades`, over ``zone``).
    """
    row_kinds = None if active.kinds is None else active.kinds[:c]
    w = zone_weights(active.g[:c], lead_zones(active.error_rate[:c], row_kinds, zone, lead))
    if not active.chain_ends:
        return w
    kinds = None if row_kinds is None else row_kinds == ROW_OBSTACLE
    rows = active.points[:c], active.links[:c], active.obstacle_ids[:c]
    return w * end_fades(chain_points, *rows, kinds, zone)


def blend_rows(
    active,
    c: int,
    slot_rows: np.ndarray,
    chain_points: np.ndarray,
    rows: tuple[int, int, float, float],
    error: np.ndarray,
    rate: np.ndarray,
    used: np.ndarray,
    posture_ref: np.ndarray,
    joints: np.ndarray | None,
    lead: tuple[float, float] = (0.0, 0.0),
    rate_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The adaptive step's constraint rows weighed in across the zone (numpy path).

    The kept rows' error and rate (:func:`zone_rows`) go into ``error`` and
    ``rate`` at ``slot_rows``; the posture row a pair displaces keeps 1 - w
    of its force (:func:`displaced_shares`), and with ``joints`` its target
    follows the joint by that share, so that it resumes in place. The
    compiled step's ``zone_kernels.zone_blend`` is the same.

    Args:
        active: the ActiveConstraints; its first ``c`` rows are kept.
        c: the rows kept.
        slot_rows: (c,) the row of Y each one takes.
        chain_points: (n+1, 3) the chain's points (for the end fades).
        rows: (m, r, zone, period): the task and redundant rows' counts, the
            zone's width [m] and the control period [s].
        error: (rows,) the rows' errors, written at ``slot_rows``.
        rate: (rows,) their rates, the same.
        used: (rows,) bool, the rows in use.
        posture_ref: (r,) the posture targets, moved in place.
        joints: (r,) the posture joints' values, or None: targets held.
        lead: (T, widest) the zones' widening by approach speed (:func:`lead_zones`).
        rate_scale: the rows' rate factor (:func:`start_ramp`).

    Returns:
        The rows' weights in the torque, and their integration steps (rows, 1).
    """
    m, r, zone, period = rows
    w = constraint_weights(active, c, chain_points, zone, lead)
    error[slot_rows], rate[slot_rows] = zone_rows(
        active.g[:c], active.error[:c], active.error_rate[:c], zone, rate_scale
    )
    weight = used.astype(float)
    weight[slot_rows] = w
    shares = displaced_shares(w)  # the largest w displaces the last posture row
    weight[m + r - 1 - np.arange(c)] = 1.0 - shares
    if joints is not None:
        follow = r - 1 - np.arange(c)
        posture_ref[follow] += shares * (joints[follow] - posture_ref[follow])
    integrate = weight.copy()
    kinds = None if active.kinds is None else active.kinds[:c]
    integrate[slot_rows] = row_steps(w, kinds, active.g[:c], zone)
    return weight, (period * integrate)[:, None]
