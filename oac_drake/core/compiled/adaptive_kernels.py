"""numba kernels of the adaptive controller's step: the law, the zone blend, the torque.

Each piece is its own small function, the loop form of its numpy reference
(named in its docstring): ``law_kernels``' ``law_update`` (eqs. 9-10),
``joint_torque`` (T = J_y^T F and the bias torque) and ``windup_steps``
(conditional integration), ``zone_kernels``' ``zone_blend`` and
``end_fades`` (the activation zone), with ``damping_kernels``' bound on the
posture dampers.
:func:`adaptive_step` composes them with the row assembly of
``AdaptiveController._step`` (a position task, m = 3, or the full pose,
m = 6: ``task_row_kernels``), writing into the
controller's packed state; :func:`controller_step` puts the slot assignment
(``slot_kernels.assign_slot_rows``) and the model's mass matrix
(``mass_kernels``) in front of it, for one call per step.
The property tests hold them to the numpy path.
"""

from __future__ import annotations

from numba import njit

from oac_drake.core.compiled.damping_kernels import bound_damping, bound_row_damping
from oac_drake.core.compiled.finite_kernels import (
    NONFINITE_INPUT,
    NONFINITE_OUTPUT,
    STEPPED,
    inputs_finite,
    spans_finite,
)
from oac_drake.core.compiled.governor_kernels import govern, governor_share
from oac_drake.core.compiled.law_kernels import joint_torque, law_update, windup_steps
from oac_drake.core.compiled.mass_kernels import chain_mass_matrix_into
from oac_drake.core.compiled.packed import view_1d, view_2d, view_3d
from oac_drake.core.compiled.slot_kernels import assign_slot_rows
from oac_drake.core.compiled.task_row_kernels import orientation_rows, task_rows
from oac_drake.core.compiled.zone_kernels import end_fades, zone_blend

#: Offsets of the packed state's slices that the kernels write, in this order
#: (:func:`adaptive_step` all but the slot keys).
LAYOUT = (
    "torque",
    "error",
    "gains",
    "integrals",
    "posture_ref",
    "posture_displaced",
    "status",
    "hold_q",
    "hold_bias",
    "slot_keys",
    "start_time",
    "transfer",
    "transfer_end",
)

#: :func:`controller_step`'s codes beyond ``finite_kernels``' (nothing written for
#: either): the task was aborted before (the hold goes on), or these rows abort it.
LATCHED, ABORTS = 3, 4
_ABORTED = 2.0  # ControllerStatus.ABORTED
_OK, _OVERLOADED = 0.0, 1.0  # ControllerStatus.OK and OVERLOADED


@njit(cache=True)
def adaptive_step(
    points,
    axes,
    prismatic,
    q,
    v,
    reference,
    rotation,
    rotation_work,
    posture,
    posture_state,
    slot_rows,
    act_g,
    act_error,
    act_rate,
    act_jacobian,
    act_points,
    act_links,
    act_obstacle_ids,
    act_kinds,
    settings,
    table,
    limits,
    jacobian,
    signals,
    work,
    law_work,
    mass,
    damping_work,
    governor_limits,
    governor_settings,
    governor_work,
    x,
    layout,
):
    """One regular step of the adaptive controller, written into ``x``.

    Args:
        points: (n+1, 3) chain points.
        axes: (n, 3) world joint axes.
        prismatic: (n,) prismatic-joint mask.
        q: (n,) joint values, chain order.
        v: (n,) joint rates, chain order.
        reference: (3m,) [X_d; dX_d; ddX_d], m = 3 (position) or 6 (pose).
        rotation: (3, 3) the tip's rotation in the world (read for m = 6).
        rotation_work: (3, 3, 3) scratch (for m = 6).
        posture: (r,) the posture rows' joints.
        posture_state: (2r,) those joints' angles, then rates.
        slot_rows: (c,) the slot row of each kept constraint.
        act_g: (>= c,) g of the active constraints (the first c are kept).
        act_error: (>= c,) their E_c.
        act_rate: (>= c,) their dE_c/dt.
        act_jacobian: (>= c, n) their J_c.
        act_points: (>= c, 3) their critical points.
        act_links: (>= c,) their links.
        act_obstacle_ids: (>= c,) their obstacles' ids.
        act_kinds: (>= c,) their row kinds, or empty for obstacle rows only.
        settings: (dt, zone, resume in place, has h, status code, count,
            whether the rows fade at their links' far ends, the posture
            dampers' bound, 0 for none, the zones' lead time, the widest
            zone, this step's rate scale (the start ramp), whether the
            speed governor acts, the status code written in place of 0 (OK)
            when a joint's rate is over its limit, 0 for no such check,
            whether the dampers' bound holds every row's dampers together
            rather than the posture rows', the overload policy's code, the
            start ramp [s], the swap transfer time [s], whether a transfer
            starts at this step, what is left of the transfer (0 to 1):
            ``core.swap_transfer``).
        table: (rows, 20) the gains (``AdaptiveGains.as_rows``): initial
            values, k, h, W_p and W_v.
        limits: (2, n) the effort limits the anti-windup watches, then the
            clip of the output torque.
        jacobian: (rows, n) scratch, the posture rows' constant entries set.
        signals: (rows, 6) scratch.
        work: (>= 5, rows) scratch.
        law_work: (2, rows, 6) scratch.
        mass: (n, n) the arm model's mass matrix at q (read when the
            dampers' bound is set).
        damping_work: (n + 3 rows + 1, n) scratch.
        governor_limits: (4, n) ``SpeedGovernor.limits``.
        governor_settings: (5,) ``SpeedGovernor.as_array``.
        governor_work: (n + 3, n) scratch.
        x: the packed state, written in place.
        layout: offsets of :data:`LAYOUT` in ``x``.
    """
    rows, n = jacobian.shape
    m = reference.shape[0] // 3
    r = posture.shape[0]
    c = slot_rows.shape[0]
    dt, zone = settings[0], settings[1]
    resume, has_h = settings[2] > 0.0, settings[3] > 0.0
    (o_torque, o_error, o_gains, o_integrals) = layout[0], layout[1], layout[2], layout[3]
    o_ref, o_displaced, o_status = layout[4], layout[5], layout[6]
    o_hold_q, o_bias = layout[7], layout[8]
    for i in range(rows):  # the template: constraint rows zero, the posture rows' ones kept
        signals[i, 0] = 1.0
        for t in range(1, 6):
            signals[i, t] = 0.0
        if i >= m + r:
            for j in range(n):
                jacobian[i, j] = 0.0
    task_rows(points, axes, prismatic, v, reference, jacobian, signals)
    if m == 6:
        orientation_rows(axes, prismatic, v, reference, rotation, rotation_work, jacobian, signals)
    if resume and zone == 0.0 and c < r and x[o_displaced + r - c - 1] > 0.0:
        for i in range(r - c):  # displaced rows that are kept again take the joint's angle
            if x[o_displaced + i] > 0.0:
                x[o_ref + i] = q[posture[i]]
    for i in range(r):
        x[o_displaced + i] = 1.0 if i >= r - c else 0.0
        signals[m + i, 1] = x[o_ref + i] - posture_state[i]
        signals[m + i, 2] = -posture_state[r + i]
        signals[m + i, 3] = x[o_ref + i]
    weight, steps, forces = work[0], work[1], work[2]
    for i in range(rows):
        weight[i] = 1.0 if i < m + r - c else 0.0
        steps[i] = weight[i]
    for j in range(c):
        for col in range(n):
            jacobian[slot_rows[j], col] = act_jacobian[j, col]
    if c and zone > 0.0:
        fades, shares = work[3, :c], work[4, :c]
        if settings[6] > 0.0:
            end_fades(points, act_points, act_links, act_obstacle_ids, act_kinds, zone, fades)
        else:
            fades[:] = 1.0
        zone_blend(
            act_g[:c],
            act_error,
            act_rate,
            act_kinds,
            zone,
            slot_rows,
            m + r - 1,
            signals[:, 1],
            signals[:, 2],
            weight,
            steps,
            fades,
            shares,
            settings[8],
            settings[9],
            settings[10],
        )
        if resume:
            for j in range(c):
                follow = r - 1 - j
                x[o_ref + follow] += shares[j] * (q[posture[follow]] - x[o_ref + follow])
    elif c:
        for j in range(c):
            row = slot_rows[j]
            signals[row, 1] = act_error[j]
            signals[row, 2] = act_rate[j]
            weight[row] = 1.0
            steps[row] = 1.0
    integrals = x[o_integrals : o_integrals + 6 * rows].reshape(rows, 6)
    gains, integrands = law_work[0], law_work[1]
    initial, k, h, weights = table[:, 0:6], table[:, 6:12], table[:, 12:18], table[:, 18:20]
    law_update(signals, integrals, initial, k, h, has_h, weights, forces, gains, integrands)
    if settings[7] > 0.0 and settings[13] > 0.0:  # every row's dampers together
        bound_row_damping(
            forces, gains[:, 2], signals[:, 2], weight, mass, jacobian, dt, settings[7],
            work[3], damping_work,
        )  # fmt: skip
    elif settings[7] > 0.0:  # the posture dampers within the discrete bound
        posture_rows = slice(m, m + r)
        bound_damping(
            forces[posture_rows], gains[posture_rows, 2], signals[posture_rows, 2],
            weight[posture_rows], mass, posture, dt, settings[7], work[3, :r], damping_work,
        )  # fmt: skip
    torque, transfer = x[o_torque : o_torque + n], x[layout[11] : layout[11] + n]
    if settings[17] > 0.0:  # a swap: the transfer starts from the torque put out last
        transfer[:] = torque
    joint_torque(forces, gains, weight, jacobian, torque, x[o_bias : o_bias + n])
    windup_steps(steps, jacobian, integrands, torque, limits[0])
    for i in range(rows):
        for t in range(6):
            integrals[i, t] += (dt * steps[i]) * integrands[i, t]
    if settings[11] > 0.0:  # the speed governor, after the law (its integrals do not see it)
        share = governor_share(act_g, act_kinds, c, zone)  # it gives way deep in an SOI
        if share > 0.0:
            govern(q, v, governor_limits, mass, dt, governor_settings, governor_work, share, torque)
    if settings[17] > 0.0:  # against the law's torque as clipped (swap_transfer)
        for j in range(n):
            transfer[j] -= min(max(torque[j], -limits[1, j]), limits[1, j])
    if settings[18] > 0.0:  # after the law, as the governor: its integrals do not see it
        for j in range(n):
            torque[j] = torque[j] + settings[18] * transfer[j]
    for j in range(n):
        torque[j] = min(max(torque[j], -limits[1, j]), limits[1, j])
        x[o_hold_q + j] = q[j]
    x[o_status] = settings[4]
    x[o_status + 1] = settings[5]
    if settings[4] == 0.0 and settings[12] > 0.0:  # OK, but is a joint too fast?
        for j in range(n):
            if abs(v[j]) > governor_limits[0, j]:
                x[o_status] = settings[12]
                break
    for y in range(m + r):  # report rows in Y order: the slots take the displaced rows' places
        row = y if y < m + r - c else slot_rows[y - (m + r - c)]
        x[o_error + y] = signals[row, 1]
        for t in range(3):
            x[o_gains + 3 * y + t] = gains[row, t]


#: The float arrays :func:`controller_step` takes packed (``packed.PackedArrays``),
#: in this order, then the integer ones.
PACKED_FLOATS = (
    *("settings", "table", "limits", "jacobian", "signals", "work", "law_work"),
    *("rotation_work", "terms", "inertias", "reflected", "poses", "links", "mass"),
    *("damping_work", "governor_limits", "governor_settings", "governor_work", "joints"),
)
PACKED_INTS = ("posture", "posture_state", "layout", "slot_rows", "spans", "selectors")
# Each array's place in the packed table (numba reads module integers as constants).
_PLACE = {name: i for i, name in enumerate(PACKED_FLOATS + PACKED_INTS)}
_SETTINGS, _TABLE, _LIMITS, _JACOBIAN = (
    _PLACE[k] for k in ("settings", "table", "limits", "jacobian")
)
_SIGNALS, _WORK, _LAW_WORK = (_PLACE[k] for k in ("signals", "work", "law_work"))
_ROTATION_WORK, _TERMS, _INERTIAS = (_PLACE[k] for k in ("rotation_work", "terms", "inertias"))
_REFLECTED, _POSES, _LINKS, _MASS = (_PLACE[k] for k in ("reflected", "poses", "links", "mass"))
_DAMPING_WORK, _GOVERNOR_LIMITS = _PLACE["damping_work"], _PLACE["governor_limits"]
_GOVERNOR_SETTINGS, _GOVERNOR_WORK = _PLACE["governor_settings"], _PLACE["governor_work"]
_JOINTS, _POSTURE, _POSTURE_STATE = _PLACE["joints"], _PLACE["posture"], _PLACE["posture_state"]
_LAYOUT, _SLOT_ROWS, _SPANS, _SELECTORS = (
    _PLACE[k] for k in ("layout", "slot_rows", "spans", "selectors")
)


@njit(cache=True)
def controller_step(
    points,
    axes,
    prismatic,
    reference,
    rotation,
    state,
    act_links,
    act_obstacle_ids,
    act_g,
    act_error,
    act_rate,
    act_jacobian,
    act_points,
    act_kinds,
    count,
    violated,
    aborted,
    overloaded,
    chain_ends,
    t,
    x,
    floats,
    ints,
    places,
):
    """The controller's decisions, the slot assignment, the mass matrix and :func:`adaptive_step`.

    One call per step. ``state`` (2n) is the arm's [q; v] in plant order; the
    kernel gathers q and v from it. ``count``, ``violated``, ``aborted``,
    ``overloaded`` and ``chain_ends`` are the rows' fields of those names;
    ``t`` the step's time. The constant and scratch arrays come packed
    (``floats``, ``ints``, their ``places``: ``packed.PackedArrays``) in the
    order of :data:`PACKED_FLOATS` and :data:`PACKED_INTS`:
    :func:`adaptive_step`'s, ``posture_state`` the posture joints' indices in
    ``state``, ``slot_rows`` (>= r) scratch, ``work`` (6, rows) with its last
    row for the gather, ``selectors`` (2, n) where the chain's q and v are in
    ``state`` and ``joints`` (2, n) the gathered values. With the dampers'
    bound set, ``mass`` is computed here at q from ``terms``, ``inertias``
    and ``reflected`` (``ChainMassMatrix.model_arrays``), ``poses`` and
    ``links`` scratch.

    In the order ``AdaptiveController._step`` takes them, it returns:
    ``NONFINITE_INPUT`` (the state, the reference or a row is not finite),
    :data:`LATCHED` (the task was aborted at an earlier step), :data:`ABORTS`
    (these rows abort it under the overload policy, ``settings[14]``: 0 the
    rows' own verdict, 1 "abort", 2 "closest"), writing nothing for those;
    else the step's ``STEPPED`` or ``NONFINITE_OUTPUT`` (an output ``spans``
    (s, 2) of ``x`` is not finite). The start ramp (``settings[15]`` [s],
    from the packed state's start time) scales the constraint rows' rates.
    Where the slot assignment swaps pairs, a transfer of ``settings[16]``
    [s] starts, its end kept in the packed state.
    """
    if not inputs_finite(state, reference, act_g, act_rate, act_jacobian):
        return NONFINITE_INPUT
    settings = view_1d(floats, places, _SETTINGS)
    layout = view_1d(ints, places, _LAYOUT)
    posture = view_1d(ints, places, _POSTURE)
    r = posture.shape[0]
    if x[layout[6]] == _ABORTED:
        return LATCHED
    zone = settings[1]
    inside = violated if zone > 0.0 else count  # zone-only pairs break no promise
    policy = settings[14]
    if (policy == 1.0 and inside > r) or (
        policy == 0.0 and (aborted or (inside > r and not overloaded))
    ):
        return ABORTS
    c = min(act_error.shape[0], r)  # constraints displace posture tasks from the end
    settings[4] = _OVERLOADED if inside > c else _OK
    settings[5] = count
    settings[6] = 1.0 if chain_ends else 0.0
    ramp, t_on = settings[15], t - x[layout[10]]
    if ramp <= 0.0 or t_on >= ramp:
        settings[10] = 1.0
    else:  # zones.start_ramp
        s = min(max(t_on / ramp, 0.0), 1.0)
        settings[10] = s * s * (3.0 - 2.0 * s)
    selectors = view_2d(ints, places, _SELECTORS)
    joints = view_2d(floats, places, _JOINTS)
    q, v = joints[0], joints[1]
    for j in range(q.shape[0]):
        q[j] = state[selectors[0, j]]
        v[j] = state[selectors[1, j]]
    table = view_2d(floats, places, _TABLE)
    limits = view_2d(floats, places, _LIMITS)
    jacobian = view_2d(floats, places, _JACOBIAN)
    signals = view_2d(floats, places, _SIGNALS)
    work = view_2d(floats, places, _WORK)
    law_work = view_3d(floats, places, _LAW_WORK)
    rotation_work = view_3d(floats, places, _ROTATION_WORK)
    mass = view_2d(floats, places, _MASS)
    damping_work = view_2d(floats, places, _DAMPING_WORK)
    governor_limits = view_2d(floats, places, _GOVERNOR_LIMITS)
    governor_settings = view_1d(floats, places, _GOVERNOR_SETTINGS)
    governor_work = view_2d(floats, places, _GOVERNOR_WORK)
    posture_state = view_1d(ints, places, _POSTURE_STATE)
    slot_rows = view_1d(ints, places, _SLOT_ROWS)
    if settings[7] > 0.0 or settings[11] > 0.0:
        terms, inertias = view_3d(floats, places, _TERMS), view_2d(floats, places, _INERTIAS)
        reflected, poses = view_1d(floats, places, _REFLECTED), view_3d(floats, places, _POSES)
        links = view_2d(floats, places, _LINKS)
        chain_mass_matrix_into(terms, q, prismatic, inertias, reflected, poses, links, mass)
    m = reference.shape[0] // 3
    rows = jacobian.shape[0]
    o_integrals = layout[3]
    integrals = x[o_integrals : o_integrals + 6 * rows].reshape(rows, 6)
    swap = assign_slot_rows(
        act_links, act_obstacle_ids, c, x, layout[9], r, integrals, m + r, slot_rows
    )
    duration, settings[17], settings[18], end = settings[16], 0.0, 0.0, layout[12]
    if duration > 0.0:  # the swap transfer: core.swap_transfer.transferred_torque
        if swap and violated == 0:  # none inside an SOI: no row's answer is held back
            settings[17], x[end] = 1.0, t + duration
        left = x[end] - t
        if left > 0.0:
            settings[18] = min(left / duration, 1.0)
    gathered = work[5, : posture_state.shape[0]]
    for i in range(posture_state.shape[0]):
        gathered[i] = state[posture_state[i]]
    adaptive_step(
        points,
        axes,
        prismatic,
        q,
        v,
        reference,
        rotation,
        rotation_work,
        posture,
        gathered,
        slot_rows[:c],
        act_g,
        act_error,
        act_rate,
        act_jacobian,
        act_points,
        act_links,
        act_obstacle_ids,
        act_kinds,
        settings,
        table,
        limits,
        jacobian,
        signals,
        work,
        law_work,
        mass,
        damping_work,
        governor_limits,
        governor_settings,
        governor_work,
        x,
        layout,
    )
    return STEPPED if spans_finite(x, view_2d(ints, places, _SPANS)) else NONFINITE_OUTPUT
