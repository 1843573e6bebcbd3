"""LeafSystem emitting the end-effector reference (X_d, dX_d, ddX_d)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pydrake.systems.framework import BasicVector, LeafSystem, OutputPort

from oac_drake.core.min_jerk import MinimumJerkPath
from oac_drake.core.rotations import rotation_path_point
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
        """
        super().__init__()
        self._position = MinimumJerkPath(positions, durations, start_time)
        self._orientations: np.ndarray | None = None
        if orientations is not None:
            rotvecs = np.asarray(orientations, dtype=float)
            if rotvecs.shape != self._position.waypoints.shape:
                raise InvalidInputError(
                    f"orientations must have the shape of the positions "
                    f"{self._position.waypoints.shape}; got {rotvecs.shape}"
                )
            self._orientations = rotvecs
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
        rotvec, omega, alpha = rotation_path_point(
            self._orientations, float(s[0]), float(s_dot[0]), float(s_ddot[0])
        )
        return np.concatenate([p, rotvec, v, omega, a, alpha])

    def _calc(self, context, output):
        output.SetFromVector(self.reference_at(context.get_time()))
