"""numba kernel of the constraint slots: which virtual row each kept pair occupies.

The loop form of :func:`oac_drake.systems.constraint_slots.assign_slots` on the
adaptive controller's packed state, called by ``adaptive_kernels.controller_step``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.obstacles import MAX_LINKS

MAX_LINKS_FLOAT = float(MAX_LINKS)


@njit(cache=True)
def assign_slot_rows(links, obstacle_ids, c, x, o_slots, r, integrals, first_row, rows_out):
    """``constraint_slots.assign_slots`` on the packed state: the kept pairs' slot rows.

    The pair keys are ``core.obstacles.pair_keys``. A slot whose pair is not
    among the first c pairs is cleared (its integrals zeroed); a pair keeps
    its slot, and a new one takes the first free slot. Writes the row of
    each kept pair into ``rows_out[:c]``. Returns whether a slot was cleared
    and another pair placed (``core.swap_transfer.swapped``).
    """
    keys = np.empty(c)
    for j in range(c):
        keys[j] = obstacle_ids[j] * MAX_LINKS_FLOAT + (links[j] + 1.0)
    cleared = placed = False
    for i in range(r):
        key = x[o_slots + i]
        if key != 0.0:
            kept = False
            for j in range(c):
                if keys[j] == key:
                    kept = True
                    break
            if not kept:
                cleared = True
                x[o_slots + i] = 0.0
                for t in range(6):
                    integrals[first_row + i, t] = 0.0
    for j in range(c):
        slot = -1
        for i in range(r):
            if x[o_slots + i] == keys[j]:
                slot = i
                break
        if slot < 0:
            for i in range(r):
                if x[o_slots + i] == 0.0:
                    slot = i
                    break
            if slot < 0:
                raise ValueError("no free constraint slot")
            x[o_slots + slot] = keys[j]
            placed = True
        rows_out[j] = first_row + slot
    return cleared and placed
