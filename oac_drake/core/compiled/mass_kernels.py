"""numba kernels of a serial chain's dynamics (:mod:`oac_drake.core.chain_mass`), allocation-free.

The chain's poses by ``chain_kernels.chain_poses``, the links' inertias in
the world, then the composite-rigid-body sums of the mass matrix and the
recursive Newton-Euler sums of the bias torque, in scalar loops: about a
microsecond each for seven joints, where the same through Drake's Python
binding costs three to four a quantity, setting the state included.
"""

from __future__ import annotations

from numba import njit

from oac_drake.core.compiled.chain_kernels import chain_poses


@njit(cache=True, inline="always")
def joint_twist(poses, prismatic, k):
    """Joint k's unit twist S_k at the world origin: (a_k, p_k x a_k), or (0, a_k) prismatic."""
    ax, ay, az = poses[k, 0, 2], poses[k, 1, 2], poses[k, 2, 2]
    if prismatic[k]:
        return 0.0, 0.0, 0.0, ax, ay, az
    px, py, pz = poses[k, 0, 3], poses[k, 1, 3], poses[k, 2, 3]
    return ax, ay, az, py * az - pz * ay, pz * ax - px * az, px * ay - py * ax


@njit(cache=True)
def world_link_inertias(poses, inertias, links):
    """Each link's (m, h = m c, K about the world origin) in the world, into ``links`` (n, 13)."""
    n = links.shape[0]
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


@njit(cache=True)
def mass_from_links(poses, prismatic, links, reflected, out):
    """The mass matrix from the links' world inertias; ``links`` left holding their composites."""
    n = links.shape[0]
    for link in range(n - 2, -1, -1):
        for e in range(13):
            links[link, e] += links[link + 1, e]
    for k in range(n):
        wx, wy, wz, vx, vy, vz = joint_twist(poses, prismatic, k)
        mass, hx, hy, hz = links[k, 0], links[k, 1], links[k, 2], links[k, 3]
        # momentum = m v - h x w; spin = h x v + K w
        lx = mass * vx - (hy * wz - hz * wy)
        ly = mass * vy - (hz * wx - hx * wz)
        lz = mass * vz - (hx * wy - hy * wx)
        sx = hy * vz - hz * vy + links[k, 4] * wx + links[k, 5] * wy + links[k, 6] * wz
        sy = hz * vx - hx * vz + links[k, 7] * wx + links[k, 8] * wy + links[k, 9] * wz
        sz = hx * vy - hy * vx + links[k, 10] * wx + links[k, 11] * wy + links[k, 12] * wz
        for j in range(k + 1):
            bx, by, bz, ux, uy, uz = joint_twist(poses, prismatic, j)
            value = bx * sx + by * sy + bz * sz + ux * lx + uy * ly + uz * lz
            out[j, k] = value
            out[k, j] = value
        out[k, k] += reflected[k]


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
    chain_poses(terms, q, poses)
    world_link_inertias(poses, inertias, links)
    mass_from_links(poses, prismatic, links, reflected, out)


@njit(cache=True)
def bias_from_links(poses, prismatic, links, v, gravity, work, out):
    """:func:`~oac_drake.core.chain_mass.chain_bias_torque` from the links' world inertias.

    ``links`` holds each link's own (m, h, K) (not the composites); ``work``
    (n, 6) is scratch for the links' wrenches.
    """
    n = links.shape[0]
    wx = wy = wz = 0.0  # the link's twist (w, u) and its acceleration (a, b)
    ux = uy = uz = 0.0
    ax = ay = az = 0.0
    bx, by, bz = -gravity[0], -gravity[1], -gravity[2]
    for i in range(n):
        sx, sy, sz, tx, ty, tz = joint_twist(poses, prismatic, i)
        rate = v[i]
        wx, wy, wz = wx + sx * rate, wy + sy * rate, wz + sz * rate
        ux, uy, uz = ux + tx * rate, uy + ty * rate, uz + tz * rate
        # (V x S) v = (w x s, w x t + u x s) v
        ax += (wy * sz - wz * sy) * rate
        ay += (wz * sx - wx * sz) * rate
        az += (wx * sy - wy * sx) * rate
        bx += (wy * tz - wz * ty + uy * sz - uz * sy) * rate
        by += (wz * tx - wx * tz + uz * sx - ux * sz) * rate
        bz += (wx * ty - wy * tx + ux * sy - uy * sx) * rate
        m, hx, hy, hz = links[i, 0], links[i, 1], links[i, 2], links[i, 3]
        k = links[i, 4:13]
        # I V = (K w + h x u, m u - h x w); I A the same with (a, b)
        nx = k[0] * wx + k[1] * wy + k[2] * wz + hy * uz - hz * uy
        ny = k[3] * wx + k[4] * wy + k[5] * wz + hz * ux - hx * uz
        nz = k[6] * wx + k[7] * wy + k[8] * wz + hx * uy - hy * ux
        fx = m * ux - (hy * wz - hz * wy)
        fy = m * uy - (hz * wx - hx * wz)
        fz = m * uz - (hx * wy - hy * wx)
        # f = I A + V x* I V, V x* (n, f) = (w x n + u x f, w x f)
        work[i, 0] = k[0] * ax + k[1] * ay + k[2] * az + hy * bz - hz * by
        work[i, 0] += wy * nz - wz * ny + uy * fz - uz * fy
        work[i, 1] = k[3] * ax + k[4] * ay + k[5] * az + hz * bx - hx * bz
        work[i, 1] += wz * nx - wx * nz + uz * fx - ux * fz
        work[i, 2] = k[6] * ax + k[7] * ay + k[8] * az + hx * by - hy * bx
        work[i, 2] += wx * ny - wy * nx + ux * fy - uy * fx
        work[i, 3] = m * bx - (hy * az - hz * ay) + wy * fz - wz * fy
        work[i, 4] = m * by - (hz * ax - hx * az) + wz * fx - wx * fz
        work[i, 5] = m * bz - (hx * ay - hy * ax) + wx * fy - wy * fx
    for i in range(n - 1, -1, -1):
        if i < n - 1:
            for e in range(6):
                work[i, e] += work[i + 1, e]
        sx, sy, sz, tx, ty, tz = joint_twist(poses, prismatic, i)
        out[i] = sx * work[i, 0] + sy * work[i, 1] + sz * work[i, 2]
        out[i] += tx * work[i, 3] + ty * work[i, 4] + tz * work[i, 5]


@njit(cache=True)
def chain_dynamics_into(
    terms, q, v, prismatic, inertias, reflected, gravity, poses, links, work, mass, bias
):
    """The mass matrix and the bias torque at (q, v) in one pass, into ``mass`` and ``bias``.

    :func:`chain_mass_matrix_into`'s arguments, and: ``v`` (n,) the joint
    rates, ``gravity`` (3,) the world's gravity vector, ``work`` (n, 6)
    scratch, ``bias`` (n,) C(q, v) v - tau_g(q).
    """
    chain_poses(terms, q, poses)
    world_link_inertias(poses, inertias, links)
    bias_from_links(poses, prismatic, links, v, gravity, work, bias)
    mass_from_links(poses, prismatic, links, reflected, mass)
