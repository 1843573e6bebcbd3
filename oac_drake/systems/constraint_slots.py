"""Constraint slots of the adaptive controller: one (link, obstacle) pair per slot."""

from __future__ import annotations

import numpy as np


def assign_slots(slots: list, keys: list, integrals: np.ndarray, first_row: int) -> np.ndarray:
    """Maps the kept pairs to slots, keeping a pair's slot and integrals.

    A slot whose pair is no longer active is cleared (its integrals zeroed),
    so a newly active pair always starts from fresh integrals; a new pair
    takes the first free slot.

    Args:
        slots: the pair key of each slot (0.0 for a free slot), updated in place.
        keys: the pair keys of the kept constraints, closest first.
        integrals: (rows, 6) the controller's integrals; slot i is row
            ``first_row + i``.
        first_row: the row of slot 0.

    Returns:
        The (read-only) row of each kept constraint, in the order of ``keys``.
    """
    for i, key in enumerate(slots):
        if key and key not in keys:
            slots[i] = 0.0
            integrals[first_row + i] = 0.0
    rows = []
    for key in keys:
        if key in slots:
            rows.append(slots.index(key))
        else:
            free = slots.index(0.0)
            slots[free] = key
            rows.append(free)
    result = first_row + np.array(rows, dtype=int)
    result.setflags(write=False)
    return result
