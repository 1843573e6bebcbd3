"""Minimum-jerk motion through waypoints, with its first two derivatives."""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

from oac_drake.core.validation import as_array, as_positive
from oac_drake.errors import InvalidInputError

#: The longest a path may last [s]: its squared durations stay finite floats.
MAX_PATH_TIME = 1e9


class MinimumJerkPath:
    """Rest-to-rest minimum-jerk segments through waypoints.

    Segment s goes from waypoint s to s+1 in ``durations[s]`` seconds along
    p(t) = p_s + (p_{s+1} - p_s) * (10 tau^3 - 15 tau^4 + 6 tau^5), tau = t/T,
    stopping at every waypoint. The path holds the first waypoint before
    ``start_time`` and the last one after the end.

    Args:
        waypoints: (w, d) points, w >= 1 (one waypoint: hold it).
        durations: (w-1,) segment durations [s], > 0.
        start_time: when the first segment starts [s].

    Raises:
        InvalidInputError: on wrong shapes, non-finite values, durations <= 0,
            or a start time or total duration beyond :data:`MAX_PATH_TIME`.
    """

    def __init__(self, waypoints, durations, start_time: float = 0.0):
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[0] < 1:
            raise InvalidInputError(
                f"waypoints must be a (w, d) array with w >= 1; got shape {points.shape}"
            )
        self.waypoints = as_array(points, "waypoints", (None, points.shape[1]))
        self.durations = as_positive(durations, "segment durations", (points.shape[0] - 1,))
        if self.durations.sum() > MAX_PATH_TIME:
            raise InvalidInputError(
                f"segment durations must add up to at most {MAX_PATH_TIME:g} s; "
                f"got {self.durations.sum():.4g}"
            )
        try:
            self.start_time = float(start_time)
        except (TypeError, ValueError):
            raise InvalidInputError(f"start_time must be a number; got {start_time!r}") from None
        if not (math.isfinite(self.start_time) and abs(self.start_time) <= MAX_PATH_TIME):
            raise InvalidInputError(
                f"start_time must be finite, within ±{MAX_PATH_TIME:g} s; got {start_time}"
            )
        self.breaks = self.start_time + np.concatenate([[0.0], np.cumsum(self.durations)])
        # For :meth:`stacked`: Python floats for the scalar arithmetic, and each
        # segment's start (in the position block) and displacement.
        self._break_list = self.breaks.tolist()
        self._duration_list = self.durations.tolist()
        d = self.waypoints.shape[1]
        self._starts = np.zeros((self.waypoints.shape[0], 3, d))
        self._starts[:, 0] = self.waypoints
        self._deltas = np.diff(self.waypoints, axis=0)

    @property
    def end_time(self) -> float:
        return float(self.breaks[-1])

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time t.

        Raises:
            InvalidInputError: ``t`` is NaN.
        """
        if t != t:
            raise InvalidInputError("t must be a time, not NaN")
        if self.durations.size == 0 or t <= self.breaks[0]:
            zero = np.zeros_like(self.waypoints[0])
            return self.waypoints[0].copy(), zero, zero.copy()
        if t >= self.breaks[-1]:
            zero = np.zeros_like(self.waypoints[0])
            return self.waypoints[-1].copy(), zero, zero.copy()
        s = int(np.searchsorted(self.breaks, t, side="right")) - 1
        T = self.durations[s]
        tau = (t - self.breaks[s]) / T
        shape = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        rate = tau**2 * (30.0 - 60.0 * tau + 30.0 * tau**2) / T
        accel = tau * (60.0 - 180.0 * tau + 120.0 * tau**2) / T**2
        delta = self.waypoints[s + 1] - self.waypoints[s]
        return self.waypoints[s] + shape * delta, rate * delta, accel * delta

    def stacked(self, t: float) -> np.ndarray:
        """[position; velocity; acceleration] at t as one (3d,) vector.

        The same values as :meth:`evaluate` with a few array operations instead
        of a dozen, for a source that runs every control step.
        """
        if t != t:
            raise InvalidInputError("t must be a time, not NaN")
        breaks = self._break_list
        if not self._duration_list or t <= breaks[0]:
            return self._starts[0].flatten()
        if t >= breaks[-1]:
            return self._starts[-1].flatten()
        s = bisect_right(breaks, t) - 1
        T = self._duration_list[s]
        tau = (t - breaks[s]) / T
        shape = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        rate = tau**2 * (30.0 - 60.0 * tau + 30.0 * tau**2) / T
        accel = tau * (60.0 - 180.0 * tau + 120.0 * tau**2) / T**2
        factors = np.array(((shape,), (rate,), (accel,)))
        return (self._starts[s] + factors * self._deltas[s]).ravel()
