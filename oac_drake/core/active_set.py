"""Selection of the active obstacle constraints (eqs. 16, 20 in docs/method.md)."""

from __future__ import annotations

from typing import Literal, NamedTuple, cast

import numpy as np

from oac_drake.errors import InvalidInputError

OverloadPolicy = Literal["abort", "closest"]
OVERLOAD_POLICIES: tuple[str, ...] = ("abort", "closest")


class ActiveSet(NamedTuple):
    """The pairs selected as constraint rows.

    Attributes:
        links: (c_kept,) link index of each kept pair, closest (smallest g) first.
        obstacles: (c_kept,) obstacle index (position in the obstacle set).
        count: number of active pairs c before the cap at r.
        overloaded: True when c > r.
        aborted: True, under the "abort" policy, when more than r pairs are
            inside their SOI (g < 0): with a positive influence distance, the
            pairs that are only near their SOI do not abort the task.
        violated: number of selected pairs inside their SOI (g < 0, or NaN),
            before the cap; ``count`` with an influence distance <= 0.
    """

    links: np.ndarray
    obstacles: np.ndarray
    # Shadows tuple.count (mypy: incompatible override); the name is the API.
    count: int  # type: ignore[assignment]
    overloaded: bool
    aborted: bool
    violated: int = 0


_NO_INDEX = np.zeros(0, dtype=np.intp)
_NO_INDEX.setflags(write=False)

#: How near its link's far end [m] a critical point is taken as at it. A point
#: the projection puts on the joint (an obstacle square to both links, as in
#: a planar pose) comes out within rounding of the end but not clipped to it:
#: without the margin the two links' pairs at that one point both counted, or
#: not, by the last bit.
FAR_END_TOLERANCE = 1e-12


def check_policy(policy: str) -> OverloadPolicy:
    """Returns ``policy`` if it is one of :data:`OVERLOAD_POLICIES`."""
    if policy not in OVERLOAD_POLICIES:
        raise InvalidInputError(
            f"overload policy must be one of {OVERLOAD_POLICIES}; got {policy!r}"
        )
    return cast(OverloadPolicy, policy)


def _check_arrays(g, alpha, lengths) -> None:
    if not (isinstance(g, np.ndarray) and g.ndim == 2):
        raise InvalidInputError(
            f"g must be an (n, k) numpy array; got {type(g).__name__} of shape {np.shape(g)}"
        )
    if not (isinstance(alpha, np.ndarray) and alpha.shape == g.shape):
        raise InvalidInputError(
            f"alpha must be a numpy array of g's shape {g.shape}; got shape {np.shape(alpha)}"
        )
    if not (isinstance(lengths, np.ndarray) and lengths.shape == g.shape[:1]):
        raise InvalidInputError(
            f"lengths must be a numpy array of shape ({g.shape[0]},); got shape {np.shape(lengths)}"
        )


def select_active(
    g: np.ndarray,
    alpha: np.ndarray,
    lengths: np.ndarray,
    max_rows: int,
    policy: OverloadPolicy = "abort",
    influence_distance: float = 0.0,
) -> ActiveSet:
    """Picks the active pairs (g < influence_distance), closest first, at most ``max_rows`` of them.

    A NaN in ``g`` (an unknown distance) counts as active, never as clear.

    A pair whose critical point is clipped to the far end of its link (alpha =
    l_i, to within :data:`FAR_END_TOLERANCE`) sits on the joint it shares with
    link i+1, whose own critical point is at least as close: the two would
    give the same row twice, so only the next link's pair counts. The last
    link has no successor and always counts.

    Under "abort" (the patent's rule) an overload is flagged as aborted and the
    caller must stop the task; under "closest" the ``max_rows`` most violated
    pairs are kept and the overload is only reported.

    Args:
        g: (n, k) constraint values.
        alpha: (n, k) critical-point positions along their links.
        lengths: (n,) link lengths.
        max_rows: r, the number of rows available for constraints.
        policy: "abort" or "closest".
        influence_distance: pairs with g < influence_distance are selected.
            0 is the method's activation rule d_c < r_o (20); a positive value
            also selects pairs approaching the SOI (the QP controller's barrier
            rows), a negative one only pairs that are deep inside.

    Raises:
        InvalidInputError: ``max_rows`` is not an integer >= 0, or the arrays
            are not numpy arrays of matching shapes.
    """
    if isinstance(max_rows, bool) or not isinstance(max_rows, (int, np.integer)) or max_rows < 0:
        raise InvalidInputError(f"max_rows must be an integer >= 0; got {max_rows!r}")
    _check_arrays(g, alpha, lengths)
    check_policy(policy)
    # Not "g < influence_distance": a NaN distance is unknown, so it counts as active.
    inside = ~(g >= influence_distance)
    if g.shape[0] > 1:
        inside[:-1] &= alpha[:-1] < lengths[:-1, None] - FAR_END_TOLERANCE
    flat = inside.ravel().nonzero()[0]
    count = int(flat.size)
    if count == 0:  # the common case: nothing to sort or split
        return ActiveSet(_NO_INDEX, _NO_INDEX, 0, False, False)
    # Pairs inside their SOI (or of unknown distance) among those selected.
    violated = (
        count if influence_distance <= 0.0 else int(np.count_nonzero(~(g.ravel()[flat] >= 0.0)))
    )
    if count > 1:
        flat = flat[np.argsort(g.ravel()[flat], kind="stable")][:max_rows]
    elif max_rows == 0:
        flat = flat[:0]
    links, obstacles = np.divmod(flat, g.shape[1])
    overloaded = count > max_rows
    aborted = policy == "abort" and violated > max_rows
    return ActiveSet(links, obstacles, count, overloaded, aborted, violated)
