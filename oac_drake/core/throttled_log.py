"""Warnings logged at most once per interval of simulated time, per kind."""

from __future__ import annotations

import logging

import numpy as np


class ThrottledWarnings:
    """Logs each kind of warning at most once per ``interval`` of simulated time.

    A condition that comes and goes every other control step would otherwise
    log a line per step; the steps kept quiet are counted in the next message.

    Args:
        logger: where the warnings go.
        interval: shortest simulated time between two warnings of one kind [s].
    """

    def __init__(self, logger: logging.Logger, interval: float = 1.0):
        self._logger = logger
        self._interval = interval
        self._last: dict[str, tuple[float, int]] = {}  # kind -> (time, steps kept quiet)

    def warn(self, kind: str, t: float, message: str, *args) -> None:
        """Logs ``message % args`` unless a ``kind`` warning was logged within the interval.

        Args:
            kind: what the warning is about.
            t: simulated time [s].
            message: a %-format string.
            *args: its arguments.
        """
        last, quiet = self._last.get(kind, (-np.inf, 0))
        if t < last:  # time went back: a new run of the same system
            last, quiet = -np.inf, 0
        if t - last >= self._interval:
            suffix = f" ({quiet} more such steps since the last message)" if quiet else ""
            self._logger.warning(message + suffix, *args)
            self._last[kind] = (t, 0)
        else:
            self._last[kind] = (last, quiet + 1)

    def reset(self) -> None:
        """Forgets every warning logged so far (a new run)."""
        self._last = {}
