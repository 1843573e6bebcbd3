"""The posture dampers' discrete bound: the scale, its kernel, the closed loop it keeps stable."""

from __future__ import annotations

import numpy as np
import pytest
from drake_mass import DrakeMassMatrix
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled import damping_kernels as kernels
from oac_drake.core.discrete_damping import damping_scale
from oac_drake.errors import InvalidInputError
from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig

PERIOD = 0.001
#: A configuration of the shipped arm with its elbow nearly straight (joint 3 at
#: -0.105 rad): joints 2 and 4 line up and their counter-rotation is light.
STRETCHED = np.array([0.177, 1.145, 0.426, -0.105, 0.323, 2.09, 0.291])
BENT = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])
#: The shipped arm's posture joints and their posture damping [N m s/rad].
POSTURE = np.array([6, 4, 5, 2])
POSTURE_KV = np.array([0.78, 6.0, 6.0, 32.0])


def _largest_step(mass, joints, damping):
    """Period * lambda_max(M^-1 D) from the whole n x n product (no block reduction)."""
    full = np.zeros(mass.shape[0])
    full[joints] = damping
    return PERIOD * np.max(np.linalg.eigvals(np.linalg.solve(mass, np.diag(full))).real)


def _random_mass(rng, n):
    """An SPD matrix with one light mode, like an arm with two axes lined up."""
    basis = np.linalg.qr(rng.normal(size=(n, n)))[0]
    inertias = rng.uniform(0.05, 2.0, size=n)
    inertias[0] = rng.uniform(1e-3, 1e-2)
    return basis @ np.diag(inertias) @ basis.T


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 8), bound=st.sampled_from([0.5, 1.5]))
def test_the_scaled_damping_meets_the_bound_and_the_kernel_agrees(seed, n, bound):
    rng = np.random.default_rng(seed)
    mass = _random_mass(rng, n)
    joints = rng.permutation(n)[: rng.integers(1, n + 1)]
    damping = rng.uniform(0.0, 40.0, size=joints.size)
    scale = damping_scale(mass, joints, damping, PERIOD, bound)
    before = _largest_step(mass, joints, damping)
    after = _largest_step(mass, joints, scale * damping)
    if before <= bound:
        assert scale == 1.0
    else:
        assert after == pytest.approx(bound, rel=1e-9)
    assert after <= bound * (1 + 1e-9)
    work = np.full((n + 3 * joints.size + 1, n), np.nan)  # the kernel writes before it reads
    compiled = kernels.damping_scale(
        np.asfortranarray(mass), joints.astype(np.int64), damping, PERIOD, bound, work
    )
    assert compiled == pytest.approx(scale, rel=1e-12, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.integers(1, 8))
def test_the_jacobi_eigenvalue_is_numpys_largest(seed, r):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(r, r))
    a = a @ a.T if seed % 2 else a + a.T  # positive semi-definite or indefinite
    if seed % 3 == 0 and r > 1:
        a[0, 1:] = a[1:, 0] = 0.0  # a block already diagonal
    expected = np.linalg.eigvalsh(a)[-1]
    got = kernels.largest_eigenvalue(a.copy())
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-12 * np.abs(a).max())


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.integers(1, 8), margin=st.sampled_from([-1e-6, 1e-6]))
def test_the_cholesky_test_says_whether_every_eigenvalue_is_below_the_limit(seed, r, margin):
    """Limits just above and just below the largest eigenvalue, of PSD and indefinite blocks."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(r, r))
    a = a @ a.T if seed % 2 else a + a.T
    largest = np.linalg.eigvalsh(a)[-1]
    limit = largest + margin * max(1.0, abs(largest))
    work = np.full((r, r), np.nan)
    assert kernels.below(a, limit, work) == (margin > 0)


def test_no_damped_joint_and_no_damping_leave_the_scale_at_one():
    mass = np.diag([1.0, 2.0, 3.0])
    assert damping_scale(mass, np.zeros(0, dtype=int), np.zeros(0), PERIOD, 1.5) == 1.0
    assert damping_scale(mass, np.array([0, 2]), np.array([-5.0, 0.0]), PERIOD, 1.5) == 1.0


def test_an_explicit_damper_past_the_bound_diverges_and_the_scaled_one_settles():
    """v+ = v - dt M^-1 D v on a light mode: growing each period, then dying out."""
    rng = np.random.default_rng(3)
    mass = _random_mass(rng, 4)
    joints, damping = np.arange(4), np.full(4, 30.0)
    assert _largest_step(mass, joints, damping) > 2.0
    scale = damping_scale(mass, joints, damping, PERIOD, 1.5)
    for factor, grows in ((1.0, True), (scale, False)):
        step = np.eye(4) - PERIOD * np.linalg.solve(mass, np.diag(factor * damping))
        v = rng.normal(size=4)
        for _ in range(50):
            v = step @ v
        assert bool(np.linalg.norm(v) > 1e3) == grows


def test_the_shipped_posture_damping_passes_the_bound_where_the_elbow_is_straight(arm):
    mass_at = DrakeMassMatrix(arm)
    assert _largest_step(mass_at(BENT), POSTURE, POSTURE_KV) < 1.5
    assert damping_scale(mass_at(BENT), POSTURE, POSTURE_KV, PERIOD, 1.5) == 1.0
    assert _largest_step(mass_at(STRETCHED), POSTURE, POSTURE_KV) > 2.0
    scale = damping_scale(mass_at(STRETCHED), POSTURE, POSTURE_KV, PERIOD, 1.5)
    assert 0.5 < scale < 0.75


@pytest.mark.parametrize("bad", [-0.1, 2.0, 3.0, float("nan"), float("inf"), True, "1"])
def test_a_bound_outside_0_to_2_is_refused(bad):
    with pytest.raises(InvalidInputError, match="posture_damping_step"):
        AdaptiveControllerConfig(posture_damping_step=bad)


def _torque_rate_p99(scenario, controller) -> float:
    """The run's torque rate p99 over joints and periods [N m/s], from its logged actuation."""
    from pydrake.systems.analysis import Simulator

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram

    built = build_scenario_diagram(scenario, controller)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_state(context)
    simulator.AdvanceTo(scenario.duration)
    log = built.loggers["actuation"].FindLog(context)
    rates = np.abs(np.diff(log.data(), axis=1)) / np.diff(log.sample_times())
    return float(np.percentile(rates, 99))


def test_the_bound_stops_a_stretched_elbow_from_chattering_in_closed_loop():
    """Sweep trial 67 (seed 1, no fault) reaches far: the elbow straightens at 2.3 s.

    Without the bound its posture dampers pass the discrete limit there and
    joint 2 swings between its effort limits each period from 3.57 s on.
    """
    from oac_drake.analysis.sweep import random_scenario

    scenario = random_scenario(67, 1, "none")
    # The speed governor alone keeps this elbow from chattering: the bound is
    # measured without it.
    unbounded = AdaptiveControllerConfig(posture_damping_step=0.0, speed_governor=None)
    bounded = AdaptiveControllerConfig(speed_governor=None)
    assert _torque_rate_p99(scenario, unbounded) > 100_000
    assert _torque_rate_p99(scenario, bounded) < 10_000


def test_a_damper_a_period_late_settles_within_the_default_bound():
    """v+ = v - dt M^-1 D v-: a damper whose torque acts a period late.

    Its limit is 1, not 2: the damping that passes 2 grows, one scaled to
    1.5 (within the limit of a loop without delay) grows too, and one scaled
    to the default bound stays bounded (at the limit, its light mode neither
    grows nor decays; the plant's own damping is left out here).
    """
    rng = np.random.default_rng(3)
    mass = _random_mass(rng, 4)
    joints, damping = np.arange(4), np.full(4, 30.0)
    bound = AdaptiveControllerConfig().posture_damping_step
    for step_bound, grows in ((None, True), (1.5, True), (bound, False)):
        factor = (
            1.0 if step_bound is None else damping_scale(mass, joints, damping, PERIOD, step_bound)
        )
        late = PERIOD * np.linalg.solve(mass, np.diag(factor * damping))
        previous = v = rng.normal(size=4)
        for _ in range(300):
            previous, v = v, v - late @ previous
            if np.linalg.norm(v) > 1e6:  # grown: stop before it overflows
                break
        assert bool(np.linalg.norm(v) > 1e3) == grows


def test_the_default_bound_keeps_the_loop_quiet_with_a_period_of_delay():
    """elbow_sphere with the torque applied a period late: quiet at the default bound.

    At the start pose the shipped arm's posture dampers take 1.0-1.1 of a
    joint velocity a period, within the limit 2 of a loop without delay but
    past the 1 of a delayed one: bounded at 1.5 the loop chatters.
    """
    from oac_drake.scenarios.scenario import load_scenario

    scenario = load_scenario("elbow_sphere").replace(actuation_delay_steps=1, duration=2.0)
    assert _torque_rate_p99(scenario, AdaptiveControllerConfig()) < 550
    assert _torque_rate_p99(scenario, AdaptiveControllerConfig(posture_damping_step=1.5)) > 10_000


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 8), bound=st.sampled_from([0.5, 1.0]))
def test_every_rows_damping_meets_the_bound_and_the_kernel_agrees(seed, n, bound):
    """D = J^T diag(s d) J against M: scaled to the bound, and the kernel's scale is numpy's."""
    from oac_drake.core.discrete_damping import bound_dampers, row_damping_scale

    rng = np.random.default_rng(seed)
    mass = _random_mass(rng, n)
    rows = int(rng.integers(1, n + 1))
    jacobian = rng.normal(size=(rows, n))
    damping = rng.uniform(-1.0, 40.0, size=rows)
    scale = row_damping_scale(mass, jacobian, damping, PERIOD, bound)
    full = jacobian.T @ np.diag(scale * np.maximum(damping, 0.0)) @ jacobian
    largest = PERIOD * np.max(np.linalg.eigvals(np.linalg.solve(mass, full)).real)
    assert largest <= bound * (1 + 1e-9)
    if scale < 1.0:
        assert largest == pytest.approx(bound, rel=1e-9)
    work = np.zeros((n + 3 * rows + 1, n))
    assert kernels.row_damping_scale(mass, jacobian, damping, PERIOD, bound, work) == (
        pytest.approx(scale, rel=1e-12, abs=1e-15)
    )
    forces, rate, weight = rng.normal(size=rows), rng.normal(size=rows), rng.uniform(size=rows)
    expected = forces.copy()
    no_posture = (np.zeros(0, dtype=int), slice(0, 0), True)
    bound_dampers(expected, damping, rate, weight, mass, jacobian, *no_posture, PERIOD, bound)
    kernels.bound_row_damping(
        forces, damping, rate, weight, mass, jacobian, PERIOD, bound, np.zeros(rows), work
    )
    np.testing.assert_allclose(forces, expected, rtol=1e-12, atol=1e-12)


def test_every_rows_dampers_keep_z1_quiet_with_a_period_of_delay():
    """z1_elbow with a period of delay: its rows' dampers together pass the limit 1 from 1.8 s.

    Bounding the posture rows' alone leaves the loop chattering; bounding
    every row's keeps it quiet.
    """
    import importlib.metadata

    from oac_drake.scenarios.scenario import load_scenario

    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    scenario = load_scenario("z1_elbow").replace(actuation_delay_steps=1)
    posture = _torque_rate_p99(scenario, AdaptiveControllerConfig())
    every = _torque_rate_p99(scenario, AdaptiveControllerConfig(damping_step_rows="all"))
    assert posture > 5_000 and every < 550


def test_unknown_damping_rows_are_refused():
    with pytest.raises(InvalidInputError, match=r"damping_step_rows.*posture.*all"):
        AdaptiveControllerConfig(damping_step_rows="task")
