"""The end-effector reference (X_d, dX_d, ddX_d): a Python LeafSystem, or Drake's own.

A position-only reference (m = 3) is a polynomial in time, so Drake's C++
``TrajectorySource`` of a ``PiecewisePolynomial`` emits it
(:class:`MinimumJerkReference`) and the loop has one Python system fewer; the
m = 6 reference (rotation vectors along the shortest rotation) is not a
polynomial and stays :class:`MinimumJerkTrajectorySource`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import BasicVector, LeafSystem, OutputPort
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from oac_drake.core.min_jerk import MinimumJerkPath
from oac_drake.core.rotations import RotationPath
from oac_drake.core.validation import as_array
from oac_drake.errors import InvalidInputError


class MinimumJerkTrajectorySource(LeafSystem):
    """End-effector reference along minimum-jerk segments through waypoints.

    .. pydrake_system::

        name: MinimumJerkTrajectorySource
        output_ports:
        - ee_reference

    ``ee_reference`` is [X_d; dX_d; ddX_d] (3m). For m = 3, X_d is the
    position; for m = 6 it is [position; rotation vector of R_d in the world],
    with angular velocity and acceleration in the rates, and the orientation
    follows the shortest rotation between waypoints with the position's timing.
    """

    def __init__(
        self,
        positions: ArrayLike,
        durations: ArrayLike,
        orientations: ArrayLike | None = None,
        start_time: float = 0.0,
    ):
        """Builds the minimum-jerk paths through the waypoints and declares the output.

        Args:
            positions: (w, 3) position waypoints.
            durations: (w-1,) segment durations [s].
            orientations: (w, 3) rotation vectors of orientation waypoints, for m = 6.
            start_time: when the first segment starts [s].

        Raises:
            InvalidInputError: positions or orientations that are not finite
                (w, 3) arrays, durations that are not w - 1 finite values > 0,
                or a start time that is not finite.
        """
        super().__init__()
        self._position = _position_path(positions, durations, start_time)
        self._orientations: np.ndarray | None = None
        if orientations is not None:
            shape = self._position.waypoints.shape
            rotvecs = as_array(orientations, "orientations (one per position waypoint)", shape)
            self._orientations = rotvecs
            self._rotation_path = RotationPath(rotvecs)
            # The scalar 0 -> 1 progress along each segment, shared by both.
            self._progress = MinimumJerkPath(
                np.arange(rotvecs.shape[0], dtype=float)[:, None], durations, start_time
            )
        self.task_dimension = 3 if orientations is None else 6
        self._port = self.DeclareVectorOutputPort(
            "ee_reference",
            BasicVector(3 * self.task_dimension),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    @property
    def end_time(self) -> float:
        return self._position.end_time

    def get_ee_reference_output_port(self) -> OutputPort:
        return self._port

    def reference_at(self, t: float) -> np.ndarray:
        """The 3m reference vector at time t."""
        if self._orientations is None:
            return self._position.stacked(t)
        p, v, a = self._position.evaluate(t)
        s, s_dot, s_ddot = self._progress.evaluate(t)
        rotvec, omega, alpha = self._rotation_path.point(
            float(s[0]), float(s_dot[0]), float(s_ddot[0])
        )
        return np.concatenate([p, rotvec, v, omega, a, alpha])

    def _calc(self, context, output):
        output.SetFromVector(self.reference_at(context.get_time()))


def _position_path(positions: ArrayLike, durations: ArrayLike, start_time) -> MinimumJerkPath:
    """The minimum-jerk path through (w, 3) position waypoints, checked.

    Raises:
        InvalidInputError: what :class:`MinimumJerkPath` refuses, or waypoints
            that are not 3-D (a 2-D reference would fail in the first step).
    """
    path = MinimumJerkPath(positions, durations, start_time)
    if path.waypoints.shape[1] != 3:
        raise InvalidInputError(
            f"positions must be (w, 3) waypoints; got shape {path.waypoints.shape}"
        )
    return path


def minimum_jerk_polynomial(path: MinimumJerkPath) -> PiecewisePolynomial:
    """The minimum-jerk path as a piecewise quintic in time, one piece per segment.

    Segment s is p_s + d_s (10 tau^3 - 15 tau^4 + 6 tau^5) with tau = (t - t_s) / T_s,
    so in the segment's local time u = t - t_s its coefficients are
    [p_s, 0, 0, 10 d_s / T^3, -15 d_s / T^4, 6 d_s / T^5]. Drake evaluates a
    PiecewisePolynomial at the nearest end outside its breaks, which is the
    path's hold before its start and after its end.
    """
    waypoints = path.waypoints
    if path.durations.size == 0:  # one waypoint: hold it
        return PiecewisePolynomial(waypoints[0][:, None])
    pieces: list = []
    for s, T in enumerate(path.durations):
        delta = waypoints[s + 1] - waypoints[s]
        column = []
        for p, d in zip(waypoints[s], delta):
            coefficients = np.array([p, 0.0, 0.0, 10 * d / T**3, -15 * d / T**4, 6 * d / T**5])
            column.append([Polynomial(coefficients)])  # type: ignore[arg-type]  # pydrake stub
        pieces.append(np.array(column))
    return PiecewisePolynomial(pieces, path.breaks.tolist())


class MinimumJerkReference:
    """A position reference through waypoints as Drake's ``TrajectorySource`` (no Python per step).

    The same [X_d; dX_d; ddX_d] (9) as :class:`MinimumJerkTrajectorySource`
    with m = 3 (to rounding: the polynomial's coefficients are formed once),
    with its ``end_time``, ``reference_at`` and port, so a caller can use
    either. ``system`` is the Drake system to add to a diagram.
    """

    task_dimension = 3

    def __init__(self, positions: ArrayLike, durations: ArrayLike, start_time: float = 0.0):
        """Builds the path and its TrajectorySource.

        Args:
            positions: (w, 3) position waypoints.
            durations: (w-1,) segment durations [s].
            start_time: when the first segment starts [s].
        """
        self._path = _position_path(positions, durations, start_time)
        self.system = TrajectorySource(
            minimum_jerk_polynomial(self._path),
            output_derivative_order=2,
            zero_derivatives_beyond_limits=True,
        )

    @property
    def end_time(self) -> float:
        """When the last segment ends [s]."""
        return self._path.end_time

    def get_ee_reference_output_port(self) -> OutputPort:
        """The [X_d; dX_d; ddX_d] output of the TrajectorySource."""
        return self.system.get_output_port(0)

    def reference_at(self, t: float) -> np.ndarray:
        """The (9,) reference vector at time t, from the path itself."""
        return self._path.stacked(t)
