"""numba kernels of the braked joint-limit values (``JointLimitRows`` with ``braking``).

:func:`limit_values` is ``JointLimitRows.values`` and :func:`brake` its
``_braked``, the numpy functions their reference; a property test holds
them to 1e-12.
"""

from __future__ import annotations

from numba import njit

#: Larger than any g of a joint with limits: a joint without one has g = inf.
FAR = 1e300


@njit(cache=True)
def _braked(g, rate, to_limit, zone, start, full):
    """One value of ``JointLimitRows._braked``."""
    approach = max(-rate, 0.0)
    left = max(g + to_limit, 0.0)
    timed = zone * (left - full * approach)
    spread = (start - full) * approach
    value = timed / spread if timed < min(g, FAR) * spread else g
    return min(g, max(value, 0.0))


@njit(cache=True)
def limit_values(theta, theta_dot, slope, offset, to_limit, braking, out):
    """(n, 2) g of every joint's lower and upper limit into ``out``, braked by ``braking``.

    Args:
        theta: (n,) joint positions.
        theta_dot: (n,) joint rates.
        slope: (n, 2) dg/dtheta of each limit.
        offset: (n, 2) g at theta = 0.
        to_limit: (n,) what g lacks of the distance to the limit itself.
        braking: (zone, start, full).
        out: (n, 2).
    """
    zone, start, full = braking[0], braking[1], braking[2]
    for i in range(theta.shape[0]):
        for side in range(2):
            g = theta[i] * slope[i, side] + offset[i, side]
            rate = theta_dot[i] * slope[i, side]
            out[i, side] = _braked(g, rate, to_limit[i], zone, start, full)


@njit(cache=True)
def brake(g, rate, to_limit, braking):
    """``JointLimitRows._braked`` of (c,) rows, in place on ``g``."""
    zone, start, full = braking[0], braking[1], braking[2]
    for j in range(g.shape[0]):
        g[j] = _braked(g[j], rate[j], to_limit[j], zone, start, full)
