"""A joint-speed governor: each joint's speed bounded below its limit and braked before its stops.

See docs/smooth_avoidance.md, "What meets the bounds". The adaptive law knows
neither the joints' velocity limits nor their position limits. A constraint
row that pushes a light self-motion can drive a joint well past its velocity
limit and into its position stop in the plant, and both end in a torque step.
The governor adds a damping torque on each joint's speed in excess of a
one-sided bound toward each of its two position limits:

    b(d) = min(onset v_max, sqrt(2 a (d - m)^+)) - (m - d)^+ / T_s,  a = v_max / T_b

with d the distance to that limit and m a margin. Far from the limits the
bound is ``onset`` v_max. Nearing a limit it is the speed that a constant
deceleration a still stops at the margin. Inside the margin it turns
negative, so the joint is pushed back out (a spring of time constant T_s).
The torque is -beta I_i / period times the excess (smoothed over ``smoothing``
v_max), I_i = 1 / (M^-1)_ii the joint's inertia with the others free. With
that I_i the correction is stable in one period for beta < 2; beta is small,
so a joint is slowed over several periods and the torque has no step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.core.validation import check_number


@dataclass(frozen=True)
class SpeedGovernor:
    """Settings of the speed governor (see the module docstring).

    Attributes:
        gain: beta, the share of a speed excess taken out per control period
            on the joint's own inertia, in (0, 1].
        onset: the speed bound far from the limits, as a fraction of each
            joint's velocity limit, in (0, 1].
        smoothing: the width, as a fraction of v_max, over which the
            governor's torque comes in (quadratic, then linear), >= 0.
        braking_time: T_b [s], the time in which the bound's deceleration
            would stop a joint from its velocity limit, > 0.
        margin: m as a fraction of each joint's range: where the bound toward
            a limit reaches 0, in [0, 0.5).
        spring_time: T_s [s] of the push back out of the margin, > 0.
    """

    gain: float = 0.1
    onset: float = 0.8
    smoothing: float = 0.2
    braking_time: float = 0.4
    margin: float = 0.005
    spring_time: float = 0.02

    def __post_init__(self):
        check_number(self.gain, "SpeedGovernor.gain", low=0.0, high=1.0, low_open=True)
        check_number(self.onset, "SpeedGovernor.onset", low=0.0, high=1.0, low_open=True)
        check_number(self.smoothing, "SpeedGovernor.smoothing", low=0.0)
        check_number(self.braking_time, "SpeedGovernor.braking_time", low=0.0, low_open=True)
        check_number(self.margin, "SpeedGovernor.margin", low=0.0, high=0.5, high_open=True)
        check_number(self.spring_time, "SpeedGovernor.spring_time", low=0.0, low_open=True)

    def limits(self, lower: np.ndarray, upper: np.ndarray, v_max: np.ndarray) -> np.ndarray:
        """(4, n) the governor's per-joint constants: v_max, lower, upper, margin.

        A joint without a velocity limit (inf, or a model's 0 for none) is
        not governed; a joint without position limits has only the speed bound.
        """
        v_max = velocity_bounds(v_max)
        span = np.where(np.isfinite(upper - lower), upper - lower, 0.0)
        return np.array([v_max, lower, upper, self.margin * span], dtype=float)

    def as_array(self) -> np.ndarray:
        """(5,) gain, onset, smoothing, braking time, spring time: the kernels' settings."""
        return np.array(
            [self.gain, self.onset, self.smoothing, self.braking_time, self.spring_time]
        )


def velocity_bounds(v_max: np.ndarray) -> np.ndarray:
    """Each joint's velocity limit, +inf for one without (a model's inf, or its 0 for none)."""
    v_max = np.asarray(v_max, dtype=float)
    return np.where(v_max > 0.0, v_max, np.inf)


def speed_bound(
    distance: np.ndarray, v_max: np.ndarray, margin: np.ndarray, settings
) -> np.ndarray:
    """The bound b(d) on the speed toward a limit ``distance`` away (module docstring)."""
    _gain, onset, _smoothing, braking_time, spring_time = settings
    room = np.maximum(distance - margin, 0.0)
    with np.errstate(invalid="ignore"):  # inf - inf for a joint without a limit
        braking = np.sqrt(2.0 * (v_max / braking_time) * room)
    braking = np.where(np.isnan(braking), np.inf, braking)
    inside = np.maximum(margin - distance, 0.0)
    return np.minimum(onset * v_max, braking) - inside / spring_time


def smoothed_excess(excess: np.ndarray, width: np.ndarray) -> np.ndarray:
    """0 below 0, excess^2 / (2 w) up to w, then excess - w / 2: continuous in value and slope."""
    quadratic = excess * excess / (2.0 * np.where(width > 0.0, width, 1.0))
    smooth = np.where(excess < width, quadratic, excess - 0.5 * width)
    return np.where(excess > 0.0, smooth, 0.0)


def governor_torque(
    q: np.ndarray,
    v: np.ndarray,
    limits: np.ndarray,
    mass: np.ndarray,
    period: float,
    settings: np.ndarray,
) -> np.ndarray:
    """(n,) the governor's torque at (q, v) (numpy reference of ``governor_kernels``).

    Args:
        q: (n,) joint values, chain order.
        v: (n,) joint rates.
        limits: (4, n) :meth:`SpeedGovernor.limits`.
        mass: (n, n) the arm model's mass matrix at q.
        period: the control period [s].
        settings: :meth:`SpeedGovernor.as_array`.
    """
    v_max, lower, upper, margin = limits
    governed = np.isfinite(v_max)
    v_lim = np.where(governed, v_max, 0.0)
    up = v - speed_bound(upper - q, v_lim, margin, settings)
    down = -v - speed_bound(q - lower, v_lim, margin, settings)
    width = settings[2] * v_lim
    excess = smoothed_excess(up, width) - smoothed_excess(down, width)
    if not np.any(excess[governed]):
        return np.zeros(q.shape[0])
    inertia = 1.0 / np.diag(np.linalg.inv(mass))
    return np.where(governed, -settings[0] * inertia / period * excess, 0.0)


def governor_share(g: np.ndarray, width: float, kinds: np.ndarray | None = None) -> float:
    """The share of the governor's torque at the kept rows' values ``g``: 1 - smoothstep(depth / w).

    Depth is how far the deepest obstacle row (``kinds`` 0, or every row for
    None) is inside its SOI, max(0, -min g); a joint-limit or self row deep in
    its margin keeps the governor, whose braking before the stops it needs.
    Deep inside an SOI the evasion needs the arm's speed more than the speed
    bound does: the governor gives way over w = ``width`` of depth (the activation
    zone's width; 0: it never gives way).
    """
    if kinds is not None:  # the rows' kinds, the first g.shape[0] of them
        g = g[kinds[: g.shape[0]] == 0]
    if g.shape[0] == 0 or width <= 0.0:
        return 1.0
    s = min(max(-float(np.min(g)) / width, 0.0), 1.0)
    return 1.0 - s * s * (3.0 - 2.0 * s)
