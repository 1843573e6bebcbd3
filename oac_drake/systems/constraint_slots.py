"""Constraint slots of the adaptive controller: one (link, obstacle) pair per slot."""

from __future__ import annotations

import numpy as np

from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.obstacles import pair_keys
from oac_drake.core.swap_transfer import swapped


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


def rows_by_count(m: int, r: int, dt: float) -> tuple[list, list, list, list, list]:
    """The adaptive step's row tables for each constraint count c in 0..r.

    For m task rows, r posture rows and r slots: the rows in use (bool),
    their integration steps (``dt`` where used, a column), the rows reported
    in Y order (the slots' places left 0), the posture rows kept and those
    displaced (as 1.0).
    """
    rows = m + 2 * r
    used_by_count, dt_used, y_rows, kept, displaced = [], [], [], [], []
    for c in range(r + 1):
        used = np.zeros(rows, dtype=bool)
        used[: m + r - c] = True
        used_by_count.append(used)
        dt_used.append((dt * used)[:, None])
        y_rows.append(np.concatenate([np.arange(m + r - c), np.zeros(c, dtype=int)]))
        kept.append(np.arange(r) < r - c)
        displaced.append((~kept[-1]).astype(float))
    return used_by_count, dt_used, y_rows, kept, displaced


class SlotAssignment:
    """:func:`assign_slots` for a controller's packed state, remembering its last answer.

    Most steps keep the pairs of the step before, in the same slots: the
    last assignment (keys, slots after it, rows) is given again when both
    match, so any context may call.

    Args:
        first_row: the row of slot 0.
    """

    def __init__(self, first_row: int):
        self._first_row = first_row
        self._last: tuple = (None, None, None)
        #: Whether the last call's assignment lost a pair and gained another
        #: (``core.swap_transfer.swapped``).
        self.swapped = False

    def rows(
        self, slot_keys: np.ndarray, integrals: np.ndarray, active: ActiveConstraints, c: int
    ) -> np.ndarray:
        """The slot row of each of the c kept constraints of ``active``; updates ``slot_keys``.

        Args:
            slot_keys: (r,) the packed state's slot keys, written in place.
            integrals: (rows, 6) the controller's integrals, a cleared slot's zeroed.
            active: the active constraints.
            c: how many of them are kept.
        """
        keys = pair_keys(active.links[:c], active.obstacle_ids[:c]).tolist()
        slots = slot_keys.tolist()
        last_keys, last_slots, last_rows = self._last
        if last_rows is not None and keys == last_keys and slots == last_slots:
            self.swapped = False
            return last_rows
        before = list(slots)
        rows = assign_slots(slots, keys, integrals, self._first_row)
        self.swapped = swapped(before, slots)
        slot_keys[:] = slots
        self._last = (keys, slots, rows)
        return rows
