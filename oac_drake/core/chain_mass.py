"""The joint-space mass matrix of a serial chain from its link frames: composite-rigid-body sums.

Each link l is rigid with its joint frame M'_l (the chain's poses: origin on
the joint, z along its axis) and carries a constant mass m, centre of mass c
and rotational inertia I about c in that frame. In the world, about the
world origin, its spatial inertia is (m, h = m c_W, K = I_W + m (|c_W|^2 E -
c_W c_W^T)), and these add. Joint j moves the links from j on with the twist
S_j = (a_j, p_j x a_j) (revolute; (0, a_j) prismatic), so

    M_jk = S_j^T I^c_max(j,k) S_k,   I^c_k = sum of the links' inertias from k on,

plus each joint's reflected rotor inertia on the diagonal. This is the
reference of ``core/compiled/mass_kernels.py``; tests hold both to Drake's
``MultibodyPlant.CalcMassMatrix``.
"""

from __future__ import annotations

import numpy as np


def chain_mass_matrix(
    poses: np.ndarray, prismatic: np.ndarray, inertias: np.ndarray, reflected: np.ndarray
) -> np.ndarray:
    """(n, n) M at the configuration whose link frames are ``poses``.

    Args:
        poses: (>= n, 4, 4) world poses of the joint frames M'_0..M'_{n-1}.
        prismatic: (n,) True for a prismatic joint.
        inertias: (n, 13) per link, in its frame: mass, centre of mass (3),
            rotational inertia about it (3 x 3, row-major).
        reflected: (n,) the joints' reflected rotor inertias.
    """
    mass, first, second = _world_inertias(poses, inertias)
    # Composites: link k and everything after it.
    mass_c = np.cumsum(mass[::-1])[::-1]
    first_c = np.cumsum(first[::-1], axis=0)[::-1]
    second_c = np.cumsum(second[::-1], axis=0)[::-1]
    angular, linear = _unit_twists(poses, prismatic)
    # Momentum (linear, then about the origin) of the composite from k on,
    # moving with joint k's unit twist; M_jk for j <= k is S_j . that.
    momentum = mass_c[:, None] * linear - np.cross(first_c, angular)
    spin = np.cross(first_c, linear) + np.einsum("kij,kj->ki", second_c, angular)
    upper = np.triu(angular @ spin.T + linear @ momentum.T)
    return upper + np.triu(upper, 1).T + np.diag(np.asarray(reflected, dtype=float))


def chain_bias_torque(
    poses: np.ndarray,
    prismatic: np.ndarray,
    inertias: np.ndarray,
    v: np.ndarray,
    gravity: np.ndarray,
) -> np.ndarray:
    """(n,) C(q, v) v - tau_g(q): the joint torques that give the chain zero acceleration.

    The recursive Newton-Euler sums with every spatial vector in the world
    frame at its origin (angular part first). The links' twists add up,
    V_i = sum_{j <= i} S_j v_j; their accelerations at zero joint
    acceleration are A_i = A_0 + sum_{j <= i} (V_j x S_j) v_j, with A_0 =
    (0, -gravity) for the weight; each link needs the wrench f_i = I_i A_i +
    V_i x* (I_i V_i), and joint i carries S_i . sum_{k >= i} f_k. It is
    Drake's ``CalcBiasTerm`` minus ``CalcGravityGeneralizedForces`` of the
    chain's joints (tests/test_chain_mass.py).

    Args:
        poses: (>= n, 4, 4) world poses of the joint frames.
        prismatic: (n,) True for a prismatic joint.
        inertias: (n, 13) per link in its frame (see :func:`chain_mass_matrix`).
        v: (n,) joint rates.
        gravity: (3,) the gravity vector in the world [m/s^2].
    """
    mass, first, second = _world_inertias(poses, inertias)
    angular, linear = _unit_twists(poses, prismatic)  # the joints' unit twists S_j
    spin = np.cumsum(angular * v[:, None], axis=0)  # V_i = (w_i, v_i)
    drift = np.cumsum(linear * v[:, None], axis=0)
    # (V_j x S_j) v_j, V_j x S = (w x s, w x s_v + v x s_w)
    spin_rate = np.cumsum(np.cross(spin, angular) * v[:, None], axis=0)
    drift_rate = np.cumsum(
        (np.cross(spin, linear) + np.cross(drift, angular)) * v[:, None], axis=0
    ) - np.asarray(gravity, dtype=float)
    # I V = (K w + h x v, m v - h x w), and I A the same.
    moment = np.einsum("lij,lj->li", second, spin) + np.cross(first, drift)
    momentum = mass[:, None] * drift - np.cross(first, spin)
    torque = np.einsum("lij,lj->li", second, spin_rate) + np.cross(first, drift_rate)
    force = mass[:, None] * drift_rate - np.cross(first, spin_rate)
    # V x* (n, f) = (w x n + v x f, w x f)
    torque += np.cross(spin, moment) + np.cross(drift, momentum)
    force += np.cross(spin, momentum)
    torque = np.cumsum(torque[::-1], axis=0)[::-1]
    force = np.cumsum(force[::-1], axis=0)[::-1]
    return np.einsum("li,li->l", angular, torque) + np.einsum("li,li->l", linear, force)


def _world_inertias(poses: np.ndarray, inertias: np.ndarray):
    """Each link's (m, h = m c_W, K about the world origin): (n,), (n, 3), (n, 3, 3)."""
    n = inertias.shape[0]
    rotations, origins = poses[:n, :3, :3], poses[:n, :3, 3]
    mass = inertias[:, 0]
    com = origins + np.einsum("lij,lj->li", rotations, inertias[:, 1:4])
    about_com = rotations @ inertias[:, 4:].reshape(n, 3, 3) @ rotations.transpose(0, 2, 1)
    squared = np.einsum("li,li->l", com, com)
    second = about_com + mass[:, None, None] * (
        squared[:, None, None] * np.eye(3) - com[:, :, None] * com[:, None, :]
    )
    return mass, mass[:, None] * com, second


def _unit_twists(poses: np.ndarray, prismatic: np.ndarray):
    """The joints' unit twists S_j at the world origin: angular (n, 3), linear (n, 3)."""
    n = prismatic.shape[0]
    origins, axes = poses[:n, :3, 3], poses[:n, :3, 2]
    angular = np.where(prismatic[:, None], 0.0, axes)
    linear = np.where(prismatic[:, None], axes, np.cross(origins, axes))
    return angular, linear
