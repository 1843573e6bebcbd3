"""Bumpless transfer where the adaptive controller's kept rows change pairs.

When one pair's row gives way to another's in one step (a candidate passing
the r-th closest under the cap, or a pair moving on to the next link at a
joint), the slot's integrals start again from zero on another Jacobian row
and the law's torque steps. The step keeps the previous torque instead, and
the difference fades linearly to zero over the transfer time. The numpy
reference of the compiled step's transfer (``adaptive_kernels``).
"""

from __future__ import annotations

import numpy as np


def swapped(before: list[float], after: list[float]) -> bool:
    """Whether the slot keys ``after`` an assignment lost a pair of ``before`` and gained another.

    0.0 is a free slot. A pair that only leaves, or only arrives, is no swap:
    its row fades out or in by its zone weight.
    """
    lost = any(key and key not in after for key in before)
    return lost and any(key and key not in before for key in after)


def transferred_torque(
    torque: np.ndarray,
    previous: np.ndarray,
    effort: np.ndarray,
    offset: np.ndarray,
    end: np.ndarray,
    t: float,
    swap: bool,
    duration: float,
) -> np.ndarray:
    """The law's ``torque`` with what is left of the transfer added, before the effort clip.

    The offset is taken against the law's torque as clipped, so that a law
    past the effort limit at the swap does not leave an offset larger than
    the limits allow. A transfer under way fades out whatever comes after.

    Args:
        torque: (n,) the step's torque from the law (and the governor).
        previous: (n,) the torque the controller put out at the step before.
        effort: (n,) the output's effort clip.
        offset: (n,) the transfer's offset, in the packed state: set at a swap.
        end: (1,) when the transfer ends [s], in the packed state: set at a swap.
        t: the step's time [s].
        swap: a transfer starts at this step (the kept rows changed pairs,
            :func:`swapped`, and no pair is inside its SOI).
        duration: the transfer time [s]; 0 is no transfer.
    """
    if duration <= 0.0:
        return torque
    if swap:
        offset[:] = previous - np.minimum(np.maximum(torque, -effort), effort)
        end[0] = t + duration
    left = end[0] - t
    if left > 0.0:  # at most 1: a context whose time went back keeps no larger share
        return torque + min(left / duration, 1.0) * offset
    return torque
