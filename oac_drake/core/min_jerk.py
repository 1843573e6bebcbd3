"""Minimum-jerk motion through waypoints, with its first two derivatives."""

from __future__ import annotations

import numpy as np

from oac_drake.core.validation import as_array, as_positive
from oac_drake.errors import InvalidInputError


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
    """

    def __init__(self, waypoints, durations, start_time: float = 0.0):
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[0] < 1:
            raise InvalidInputError(
                f"waypoints must be a (w, d) array with w >= 1; got shape {points.shape}"
            )
        self.waypoints = as_array(points, "waypoints", (None, points.shape[1]))
        self.durations = as_positive(durations, "segment durations", (points.shape[0] - 1,))
        self.start_time = float(start_time)
        self.breaks = self.start_time + np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def end_time(self) -> float:
        return float(self.breaks[-1])

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time t."""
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
