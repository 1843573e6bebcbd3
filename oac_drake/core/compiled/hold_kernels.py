"""numba kernel of the joint-space hold, :func:`oac_drake.core.joint_hold.hold_torque`.

The same arithmetic in one loop over the joints, so that a held arm's step
costs a kernel call rather than some fifteen numpy calls; the property
tests hold it to the numpy function.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def hold_torque_into(
    holding,
    hold_q,
    hold_bias,
    q,
    v,
    mass,
    stiffness,
    damping,
    integral_step,
    braking_steps,
    effort,
    rest_speed,
    work,
    out,
):
    """``hold_torque`` into ``out`` (n,), with ``work`` (2, n) scratch; same in-place updates."""
    n = q.shape[0]
    error, command = work[0], work[1]
    at_rest = True
    for j in range(n):
        if not math.isfinite(hold_q[j]):
            hold_q[j] = q[j]
        qj = q[j] if math.isfinite(q[j]) else hold_q[j]
        vj = v[j] if math.isfinite(v[j]) else 0.0
        error[j] = hold_q[j] - qj if math.isfinite(hold_q[j]) else 0.0
        command[j] = stiffness[j] * error[j] - damping[j] * vj
        if not abs(vj) < rest_speed:
            at_rest = False
    if holding[0] <= braking_steps:
        holding[0] = braking_steps + 1.0 if at_rest else holding[0] + 1.0
    integrating = holding[0] > braking_steps
    for i in range(n):
        torque = 0.0
        increment = 0.0
        for j in range(n):
            torque += mass[i, j] * command[j]
            increment += mass[i, j] * (integral_step[j] * error[j])
        torque += hold_bias[i]
        if not math.isfinite(torque):
            torque = 0.0
        if integrating:
            if not abs(torque) >= effort[i]:
                hold_bias[i] += increment
            hold_bias[i] = min(max(hold_bias[i], -effort[i]), effort[i])
        out[i] = min(max(torque, -effort[i]), effort[i])
