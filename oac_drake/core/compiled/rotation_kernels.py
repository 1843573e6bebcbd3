"""numba kernels of the rotation-vector helpers of :mod:`oac_drake.core.rotations`.

The loop forms of ``rotation_matrix`` (Rodrigues' formula) and
``rotation_vector`` (the log map, atan2 form with the branch near pi), for
the full-pose (m = 6) step of the adaptive controller; the property tests
hold them to the numpy functions.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def rotation_matrix_into(rotvec, out):
    """``rotation_matrix(rotvec)`` into ``out`` (3, 3)."""
    angle = math.sqrt(rotvec[0] * rotvec[0] + rotvec[1] * rotvec[1] + rotvec[2] * rotvec[2])
    if angle < 1e-12:
        for i in range(3):
            for j in range(3):
                out[i, j] = 1.0 if i == j else 0.0
        return
    k0, k1, k2 = rotvec[0] / angle, rotvec[1] / angle, rotvec[2] / angle
    s, c = math.sin(angle), 1.0 - math.cos(angle)
    # K = [k]x; I + sin K + (1 - cos) K K summed as rotation_matrix sums it.
    K = ((0.0, -k2, k1), (k2, 0.0, -k0), (-k1, k0, 0.0))
    for i in range(3):
        for j in range(3):
            KK = K[i][0] * K[0][j] + K[i][1] * K[1][j] + K[i][2] * K[2][j]
            out[i, j] = ((1.0 if i == j else 0.0) + s * K[i][j]) + c * KK


@njit(cache=True)
def rotation_vector_into(R, out):
    """``rotation_vector(R)`` into ``out`` (3,)."""
    s0, s1, s2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    twice_sin = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    angle = math.atan2(twice_sin, (R[0, 0] + R[1, 1] + R[2, 2]) - 1.0)
    if angle < 1e-9:
        out[0], out[1], out[2] = 0.5 * s0, 0.5 * s1, 0.5 * s2
        return
    if angle < 3.0 or twice_sin > 2e-7:
        scale = angle / twice_sin
        out[0], out[1], out[2] = scale * s0, scale * s1, scale * s2
        return
    # Near pi: the axis from the largest column of the symmetric part.
    cos_angle = math.cos(angle)
    column, largest = 0, -math.inf
    for i in range(3):
        diagonal = (R[i, i] - cos_angle) / (1.0 - cos_angle)
        if diagonal > largest:
            column, largest = i, diagonal
    norm = math.sqrt(largest)
    for i in range(3):
        symmetric = 0.5 * (R[i, column] + R[column, i]) - (cos_angle if i == column else 0.0)
        out[i] = symmetric / (1.0 - cos_angle) / norm
    dot = out[0] * s0 + out[1] * s1 + out[2] * s2
    sign = -1.0 if dot < 0.0 else 1.0
    for i in range(3):
        out[i] *= sign * angle
