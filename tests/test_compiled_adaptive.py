"""The adaptive controller's numba kernels against the numpy reference (to 1e-12)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator

from oac_drake.core.activation_zone import (
    displaced_shares,
    end_fades,
    lead_zones,
    row_steps,
    zone_rows,
    zone_weights,
)
from oac_drake.core.adaptive_law import GainTable, adaptive_forces_of_signals
from oac_drake.core.anti_windup import without_windup
from oac_drake.core.compiled import adaptive_kernels as kernels
from oac_drake.core.compiled import law_kernels, slot_kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet, pair_keys
from oac_drake.core.swap_transfer import swapped
from oac_drake.systems.adaptive_controller import AdaptiveController, AdaptiveControllerConfig
from oac_drake.systems.constraint_slots import assign_slots

TOLERANCE = 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(1, 12), with_h=st.booleans())
def test_law_update_matches_adaptive_forces_of_signals(seed, rows, with_h):
    rng = np.random.default_rng(seed)
    signals = rng.normal(size=(rows, 6))
    signals[:, 0] = 1.0
    integrals = rng.normal(size=(rows, 6))
    table = rng.uniform(0, 2, size=(rows, 20))
    if not with_h:
        table[:, 12:18] = 0.0
    gains = GainTable.of(table)
    forces, current, integrands = adaptive_forces_of_signals(signals, integrals, gains)
    got = np.empty(rows), np.empty((rows, 6)), np.empty((rows, 6))
    h = np.zeros((rows, 6)) if gains.h is None else gains.h
    law_kernels.law_update(
        signals, integrals, gains.initial, gains.k, h, gains.h is not None, gains.weights, *got
    )
    for expected, value in zip((forces, current, integrands), got):
        np.testing.assert_allclose(value, expected, rtol=1e-13, atol=TOLERANCE)


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    c=st.integers(1, 4),
    zone=st.sampled_from([0.02, 0.1]),
    with_kinds=st.booleans(),
    lead=st.sampled_from([(0.0, 0.0), (0.1, 0.09), (0.05, 0.3)]),
    rate_scale=st.sampled_from([1.0, 0.0, 0.37]),
)
def test_zone_blend_matches_the_activation_zone(seed, c, zone, with_kinds, lead, rate_scale):
    rng = np.random.default_rng(seed)
    m, r = 3, 4
    rows = m + 2 * r
    g = rng.uniform(-0.05, 0.15, size=c)
    act_error, act_rate = -g, rng.normal(size=c)
    kinds = rng.integers(0, 3, size=c) if with_kinds else np.zeros(0, dtype=np.int64)
    slot_rows = m + r + rng.permutation(r)[:c]
    error, rate = np.zeros(rows), np.zeros(rows)
    weight = (np.arange(rows) < m + r - c).astype(float)
    steps = weight.copy()
    fades, shares = rng.uniform(0.0, 1.0, size=c), np.zeros(c)
    kernels.zone_blend(
        g,
        act_error,
        act_rate,
        kinds,
        zone,
        slot_rows,
        m + r - 1,
        error,
        rate,
        weight,
        steps,
        fades,
        shares,
        *lead,
        rate_scale,
    )
    zones = lead_zones(act_rate, kinds if with_kinds else None, zone, lead)
    w = zone_weights(g, zones) * fades
    expected_error, expected_rate = zone_rows(g, act_error, act_rate, zone, rate_scale)
    np.testing.assert_allclose(weight[slot_rows], w, atol=TOLERANCE)
    np.testing.assert_array_equal(shares, displaced_shares(w))
    np.testing.assert_allclose(
        weight[m + r - 1 - np.arange(c)], 1.0 - displaced_shares(w), atol=TOLERANCE
    )
    np.testing.assert_array_equal(error[slot_rows], expected_error)
    np.testing.assert_allclose(rate[slot_rows], expected_rate, rtol=0.0, atol=TOLERANCE)
    expected_steps = row_steps(w, kinds if with_kinds else None, g, zone)
    np.testing.assert_allclose(steps[slot_rows], expected_steps, rtol=0.0, atol=TOLERANCE)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), c=st.integers(1, 6), with_kinds=st.booleans())
def test_end_fades_match_the_numpy_fades(seed, c, with_kinds):
    rng = np.random.default_rng(seed)
    n, zone = 7, 0.03
    chain_points = rng.normal(size=(n + 1, 3))
    links = rng.integers(0, n, size=c)
    ids = rng.integers(0, 2, size=c)  # two obstacles: some rows have their successor's
    # Points on their links, some within the zone of the far end, some at it.
    along = rng.choice([0.0, 0.2, 0.97, 0.999, 1.0], size=c)
    points = chain_points[links] + along[:, None] * (chain_points[links + 1] - chain_points[links])
    kinds = rng.integers(0, 3, size=c) if with_kinds else np.zeros(0, dtype=np.int64)
    fades = np.empty(c)
    kernels.end_fades(chain_points, points, links, ids, kinds, zone, fades)
    obstacle_rows = kinds == 0 if with_kinds else np.ones(c, dtype=bool)
    expected = end_fades(
        chain_points, points, links, ids, obstacle_rows if with_kinds else None, zone
    )
    np.testing.assert_allclose(fades, expected, rtol=0.0, atol=TOLERANCE)
    successor = (links[:, None] + 1 == links[None, :]) & (ids[:, None] == ids[None, :])
    has_successor = (successor & obstacle_rows[None, :]).any(axis=1)
    at_end = (along == 1.0) & (links < n - 1) & obstacle_rows & has_successor
    assert np.all(fades[at_end] < 1e-20)  # gone at the end, to rounding
    # A row whose successor pair has no row keeps its weight.
    assert np.all(fades[obstacle_rows & ~has_successor] == 1.0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(1, 11), n=st.sampled_from([6, 7, 8]))
def test_windup_steps_and_torque_match_numpy(seed, rows, n):
    rng = np.random.default_rng(seed)
    jacobian = rng.normal(size=(rows, n))
    forces, weight = rng.normal(size=rows), rng.uniform(0, 1, size=rows)
    gains = rng.normal(size=(rows, 6))
    torque, bias = np.empty(n), np.empty(n)
    law_kernels.joint_torque(forces, gains, weight, jacobian, torque, bias)
    both = (forces * weight, gains[:, 0] * weight) @ jacobian
    np.testing.assert_allclose(torque, both[0], atol=TOLERANCE)
    np.testing.assert_allclose(bias, both[1], atol=TOLERANCE)
    limits = np.abs(torque) * rng.uniform(0.5, 1.5, size=n)
    integrands = rng.normal(size=(rows, 6))
    steps = rng.uniform(0, 1e-3, size=rows)
    clipped = np.abs(torque) >= limits
    expected = steps[:, None]
    if clipped.any():
        expected = without_windup(steps[:, None], jacobian, integrands[:, 0], torque, clipped)
    law_kernels.windup_steps(steps, jacobian, integrands, torque, limits)
    np.testing.assert_array_equal(steps, expected[:, 0])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.integers(1, 6))
def test_assign_slot_rows_matches_assign_slots(seed, r):
    """Steps of pairs coming and going: the same slots, rows and cleared integrals."""
    rng = np.random.default_rng(seed)
    m, first = 3, 3 + r
    x, slots = np.zeros(r), [0.0] * r
    integrals = rng.normal(size=(m + 2 * r, 6))
    reference = integrals.copy()
    rows_out = np.zeros(r, dtype=np.int64)
    for _ in range(12):
        c = int(rng.integers(0, r + 1))
        pairs = rng.choice(3 * 8, size=c, replace=False)  # (link, obstacle) pairs, distinct
        links, ids = pairs % 3, pairs // 3 + 100
        before = list(slots)
        expected = assign_slots(slots, pair_keys(links, ids).tolist(), reference, first)
        swap = slot_kernels.assign_slot_rows(links, ids, c, x, 0, r, integrals, first, rows_out)
        assert swap is swapped(before, slots)
        np.testing.assert_array_equal(x, slots)
        np.testing.assert_array_equal(rows_out[:c], expected)
        np.testing.assert_array_equal(integrals, reference)


def _controller_pair(arm, **config):
    """The compiled controller and the same one on the numpy path."""
    compiled = AdaptiveController(arm, AdaptiveControllerConfig(**config))
    reference = AdaptiveController(arm, AdaptiveControllerConfig(**config))
    reference._kernel = None  # and the base's checks with it, as the numpy path's constructor has
    reference.checks_in_step = reference.checks_speed_in_step = False
    return compiled, reference


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
@pytest.mark.parametrize("zone", [0.0, 0.05])
@pytest.mark.parametrize("resume", [True, False])
def test_compiled_step_matches_the_numpy_step(arm, zone, resume):
    """Many steps with constraints coming and going: the packed states agree to 1e-12."""
    _compare_steps(arm, np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2]), zone, resume)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
@pytest.mark.parametrize("zone", [0.0, 0.05])
def test_the_compiled_step_transfers_at_row_swaps_as_the_numpy_step(arm, zone):
    """One row for two obstacles: the closest pair changes; a swap outside the SOIs transfers.

    Without a zone every active pair is inside its SOI, and no transfer starts.
    """
    q = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])
    swaps, transfers = _compare_steps(arm, q, zone, True, cap=1)
    assert swaps >= 2
    assert (transfers >= 1) if zone > 0.0 else (transfers == 0)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
@pytest.mark.parametrize("zone", [0.0, 0.05])
def test_the_compiled_step_governs_fast_joints_as_the_numpy_step(arm, zone):
    """Joint rates well past 0.8 of their limits, with rows inside their SOIs: the governor acts."""
    controller = AdaptiveController(arm, AdaptiveControllerConfig())
    limits, _ = controller._governor_limits, controller._governor_settings
    assert np.isfinite(limits[0]).all() and limits[0].max() < 2.5  # 2 rad/s rates pass 0.8 v_max
    _compare_steps(arm, np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2]), zone, True, speed=2.0)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
def test_the_compiled_step_bounds_the_posture_dampers_as_the_numpy_step(arm):
    """About a straight elbow, where the bound scales the posture rows' damping."""
    from drake_mass import DrakeMassMatrix

    from oac_drake.core.discrete_damping import damping_scale

    q = np.array([0.177, 1.145, 0.426, -0.105, 0.323, 2.09, 0.291])
    controller = AdaptiveController(arm, AdaptiveControllerConfig())
    kv = controller._table[3:7, 2]
    assert damping_scale(DrakeMassMatrix(arm)(q), controller._posture, kv, 0.001, 1.5) < 0.8
    _compare_steps(arm, q, 0.05, True)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
@pytest.mark.parametrize("zone", [0.0, 0.05])
def test_the_compiled_step_bounds_every_rows_dampers_as_the_numpy_step(arm, zone):
    """``damping_step_rows="all"`` at a straight elbow, at 2 rad/s: the packed states agree."""
    q = np.array([0.177, 1.145, 0.426, -0.105, 0.323, 2.09, 0.291])
    _compare_steps(arm, q, zone, True, speed=2.0, damping_step_rows="all")


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
@pytest.mark.parametrize("n", [6, 8])
def test_a_users_arm_of_other_joint_counts_takes_the_compiled_step(tmp_path, n):
    from pydrake.multibody.plant import MultibodyPlant
    from serial_arm import write_serial_arm

    from oac_drake.model.arm import add_arm

    _, arm = add_arm(MultibodyPlant(0.001), write_serial_arm(tmp_path, n))
    q0 = np.resize([0.2, 0.5, -0.3, -0.9, 0.4], n) * np.resize([1, 1, -1], n)
    _compare_steps(arm, q0, 0.05, True)


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
@pytest.mark.parametrize("zone", [0.0, 0.05])
def test_the_compiled_full_pose_step_matches_the_numpy_step(arm, zone):
    """The full pose: orientation rows from the tip's rotation, with a constraint row."""
    _compare_steps(arm, np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2]), zone, True, m=6)


def _compare_steps(arm, q, zone, resume, m=3, speed=0.3, cap=None, **config):
    """Steps both controllers on the same inputs; the numpy one's swaps and transfers.

    ``cap``: the rows the constraints keep (the redundancy r if None).
    """
    n = q.shape[0]
    rng = np.random.default_rng(7)
    runs = []
    pair = _controller_pair(
        arm, activation_zone=zone, resume_posture_in_place=resume, task_dimension=m, **config
    )
    assert pair[0]._kernel is not None and pair[1]._kernel is None
    for controller in pair:
        simulator = Simulator(controller)
        context = simulator.get_mutable_context()
        runs.append((controller, simulator, context))
    counts, swaps, transfers, previous_end = [], 0, 0, 0.0
    end = pair[1]._slices["transfer_end"].start
    for step in range(120):
        q = q + 0.01 * rng.normal(size=n)
        v = rng.normal(scale=speed, size=n)
        points, axes = arm.chain_points_at(q)
        # Obstacles near two links, moving in and out of the SOIs and the zone.
        centers = points[[n // 2, n - 2]] + 0.35 * np.sin(0.1 * step + np.array([[0.0], [1.0]]))
        obstacles = ObstacleSet(centers, rng.normal(size=(2, 3)), 0.12)
        r = n - m
        # Out to the widest zone, as the wiring asks: weights from the widening too.
        influence = pair[0].activation_zone
        active = evaluate_constraints(
            points, axes, v, obstacles, r if cap is None else cap, "closest", None, influence
        ).active
        counts.append(active.count)
        if m == 3:
            reference = np.concatenate([points[-1] + 0.02, rng.normal(size=6)])
        else:  # an orientation about the tip's, turning
            pose = np.concatenate([points[-1] + 0.02, rng.normal(scale=1.0, size=3)])
            reference = np.concatenate([pose, rng.normal(size=12)])
        states = []
        for controller, simulator, context in runs:
            state = np.zeros(2 * n)
            state[arm.position_indices], state[n + arm.velocity_indices] = q, v
            controller.get_state_input_port().FixValue(context, state)
            controller.get_ee_reference_input_port().FixValue(context, reference)
            controller.get_active_constraints_input_port().FixValue(context, Value[object](active))
            if step == 0:
                simulator.Initialize()
            simulator.AdvanceTo((step + 0.5) * 0.001)
            states.append(context.get_discrete_state(controller._state_index).CopyToVector())
        np.testing.assert_allclose(states[0], states[1], rtol=1e-12, atol=TOLERANCE)
        swaps += pair[1]._slot_assignment.swapped
        transfers += states[1][end] != previous_end
        previous_end = states[1][end]
    assert 0 in counts and max(counts) >= 2  # pairs came and went
    return swaps, transfers


@pytest.mark.skipif(not use_numba(), reason="OAC_DRAKE_KERNELS=numpy: no compiled step")
def test_every_kind_of_input_takes_the_one_compiled_signature(arm):
    """A contiguous chain, read-only rows and rows with kinds: no signature beyond the warm-up's.

    Each further argument type would be a compile of ten seconds or more
    with an empty cache; the step copies such inputs into the one type.
    """
    from oac_drake.core.compiled import adaptive_kernels
    from oac_drake.core.evaluation import ActiveConstraints, _no_active

    controller = AdaptiveController(arm, AdaptiveControllerConfig())
    step = controller._kernel
    n = arm.num_joints
    q0 = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])
    points, axes = arm.chain_points_at(q0)
    poses = np.zeros((n + 1, 4, 4))
    poses[:, :3, 3], poses[:-1, :3, 2] = points, axes
    strided = (poses[:, :3, 3], poses[:-1, :3, 2])
    contiguous = (np.ascontiguousarray(points), np.ascontiguousarray(axes))
    assert contiguous[0].flags.c_contiguous and not strided[0].flags.c_contiguous
    kinds = ActiveConstraints.none(n)._replace(kinds=np.zeros(0, dtype=np.int64))
    read_only_kinds = ActiveConstraints.none(n)._replace(kinds=np.zeros(0, dtype=np.int64))
    read_only_kinds.kinds.setflags(write=False)
    state = np.concatenate([q0, np.zeros(n)])
    reference = np.concatenate([points[-1], np.zeros(6)])
    before = set(adaptive_kernels.controller_step.signatures)
    results = []
    for chain in (strided, contiguous, (strided[0], contiguous[1])):
        for active in (ActiveConstraints.none(n), _no_active(n), kinds, read_only_kinds):
            x = np.zeros(controller._state_size)
            step.step(x, 0.0, state, reference, active, chain)
            results.append(x)
    assert set(adaptive_kernels.controller_step.signatures) == before
    for x in results[1:]:  # and the same step from each
        np.testing.assert_array_equal(x, results[0])
