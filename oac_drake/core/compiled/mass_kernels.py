"""numba kernel of a serial chain's mass matrix (:mod:`oac_drake.core.chain_mass`), allocation-free.

The chain's poses by ``chain_kernels.chain_poses``, then the composite-rigid-
body sums in scalar loops: about a microsecond for seven joints, where the
same matrix through Drake's Python binding costs three to four.
"""

from __future__ import annotations

from numba import njit

from oac_drake.core.compiled.chain_kernels import chain_poses


@njit(cache=True)
def chain_mass_matrix_into(terms, q, prismatic, inertias, reflected, poses, links, out):
    """:func:`~oac_drake.core.chain_mass.chain_mass_matrix` at ``q``, into ``out`` (n, n).

    Args:
        terms: the chain's pose coefficients (``CompiledChain.terms``).
        q: (n,) joint values, chain order.
        prismatic: (n,) prismatic-joint mask.
        inertias: (n, 13) per link in its frame: mass, centre of mass,
            rotational inertia about it (row-major).
        reflected: (n,) the joints' reflected rotor inertias.
        poses: (n + 1, 4, 4) scratch, left holding the chain's poses at q.
        links: (n, 13) scratch: each link's (m, m c, K) in the world, then
            their composites.
        out: (n, n) the mass matrix.
    """
    n = q.shape[0]
    chain_poses(terms, q, poses)
    for link in range(n):
        mass = inertias[link, 0]
        com = links[link, 1:4]  # the world centre of mass first, m c below
        for r in range(3):
            com[r] = poses[link, r, 3]
            for k in range(3):
                com[r] += poses[link, r, k] * inertias[link, 1 + k]
        squared = com[0] * com[0] + com[1] * com[1] + com[2] * com[2]
        for r in range(3):
            for col in range(3):
                value = 0.0  # (R I R^T)[r, col]
                for a in range(3):
                    row_a = 0.0
                    for b in range(3):
                        row_a += inertias[link, 4 + 3 * a + b] * poses[link, col, b]
                    value += poses[link, r, a] * row_a
                value -= mass * com[r] * com[col]
                if r == col:
                    value += mass * squared
                links[link, 4 + 3 * r + col] = value
        links[link, 0] = mass
        for r in range(3):
            com[r] *= mass
    for link in range(n - 2, -1, -1):
        for e in range(13):
            links[link, e] += links[link + 1, e]
    for k in range(n):
        ax, ay, az = poses[k, 0, 2], poses[k, 1, 2], poses[k, 2, 2]
        if prismatic[k]:
            wx, wy, wz, vx, vy, vz = 0.0, 0.0, 0.0, ax, ay, az
        else:
            px, py, pz = poses[k, 0, 3], poses[k, 1, 3], poses[k, 2, 3]
            wx, wy, wz = ax, ay, az
            vx, vy, vz = py * az - pz * ay, pz * ax - px * az, px * ay - py * ax
        mass, hx, hy, hz = links[k, 0], links[k, 1], links[k, 2], links[k, 3]
        # momentum = m v - h x w; spin = h x v + K w
        lx = mass * vx - (hy * wz - hz * wy)
        ly = mass * vy - (hz * wx - hx * wz)
        lz = mass * vz - (hx * wy - hy * wx)
        sx = hy * vz - hz * vy + links[k, 4] * wx + links[k, 5] * wy + links[k, 6] * wz
        sy = hz * vx - hx * vz + links[k, 7] * wx + links[k, 8] * wy + links[k, 9] * wz
        sz = hx * vy - hy * vx + links[k, 10] * wx + links[k, 11] * wy + links[k, 12] * wz
        for j in range(k + 1):
            bx, by, bz = poses[j, 0, 2], poses[j, 1, 2], poses[j, 2, 2]
            if prismatic[j]:
                value = bx * lx + by * ly + bz * lz
            else:
                px, py, pz = poses[j, 0, 3], poses[j, 1, 3], poses[j, 2, 3]
                ux, uy, uz = py * bz - pz * by, pz * bx - px * bz, px * by - py * bx
                value = bx * sx + by * sy + bz * sz + ux * lx + uy * ly + uz * lz
            out[j, k] = value
            out[k, j] = value
        out[k, k] += reflected[k]
