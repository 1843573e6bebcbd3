"""Small rotation helpers (rotation vectors), for the m = 6 pose task."""

from __future__ import annotations

import math

import numpy as np


def rotation_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation matrix of a rotation vector."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, angle in [0, pi]) of R.

    The angle comes from atan2(|skew| / 2, (tr R - 1) / 2), accurate at every
    angle (arccos of the trace loses half the digits near 0 and pi).
    """
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    twice_sin = float(np.linalg.norm(skew))
    angle = math.atan2(twice_sin, float(np.trace(R)) - 1.0)
    if angle < 1e-9:
        return 0.5 * skew
    if angle < 3.0 or twice_sin > 2e-7:  # the skew part gives the axis to ~1e-9
        return angle / twice_sin * skew
    # Near pi the skew part vanishes. The symmetric part is
    # cos(angle) I + (1 - cos(angle)) k k^T: its largest column gives the
    # axis, and what is left of the skew part its sign.
    cos_angle = math.cos(angle)
    outer = (0.5 * (R + R.T) - cos_angle * np.eye(3)) / (1.0 - cos_angle)
    column = int(np.argmax(np.diag(outer)))
    axis = outer[:, column] / math.sqrt(outer[column, column])
    return angle * (-axis if axis @ skew < 0.0 else axis)


def rotation_path_point(
    rotvecs: np.ndarray, s: float, s_dot: float, s_ddot: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orientation, angular velocity and acceleration along orientation waypoints.

    Between waypoints a and a+1 the orientation is R_a exp(tau * w_a) with w_a
    the relative rotation vector and tau = s - a, so the world angular velocity
    is R_a w_a * ds/dt (constant axis within a segment). The plain form of
    :class:`RotationPath`, which makes each segment's constants once, and its
    tested reference.
    """
    last = rotvecs.shape[0] - 1
    a = min(int(np.floor(s)), max(last - 1, 0))
    if last == 0:
        return rotvecs[0].copy(), np.zeros(3), np.zeros(3)
    tau = s - a
    R_a = rotation_matrix(rotvecs[a])
    relative = rotation_vector(R_a.T @ rotation_matrix(rotvecs[a + 1]))
    R = R_a @ rotation_matrix(tau * relative)
    axis_world = R_a @ relative
    return rotation_vector(R), axis_world * s_dot, axis_world * s_ddot


class RotationPath:
    """:func:`rotation_path_point` along fixed waypoints, each segment's constants made once.

    A segment's start rotation R_a, relative rotation vector w_a and world
    axis R_a w_a depend on the waypoints only; :meth:`point` computes the
    rest as :func:`rotation_path_point` does, so the two agree bit for bit.
    """

    def __init__(self, rotvecs: np.ndarray):
        """Takes (w, 3) rotation vectors of the orientation waypoints."""
        self._rotvecs = np.array(rotvecs, dtype=float)
        self._segments = []
        for a in range(max(self._rotvecs.shape[0] - 1, 0)):
            R_a = rotation_matrix(self._rotvecs[a])
            relative = rotation_vector(R_a.T @ rotation_matrix(self._rotvecs[a + 1]))
            self._segments.append((R_a, relative, R_a @ relative))

    def point(self, s: float, s_dot: float, s_ddot: float):
        """Orientation, angular velocity and acceleration at progress s (see rotation_path_point).

        s in [0, w - 1] along the waypoints (a minimum-jerk progress holds
        there); beyond either end the nearest segment is extended.
        """
        last = self._rotvecs.shape[0] - 1
        if last == 0:
            return self._rotvecs[0].copy(), np.zeros(3), np.zeros(3)
        a = max(min(int(np.floor(s)), last - 1), 0)  # before the start: the first segment
        tau = s - a
        R_a, relative, axis_world = self._segments[a]
        R = R_a @ rotation_matrix(tau * relative)
        return rotation_vector(R), axis_world * s_dot, axis_world * s_ddot
