"""The Khatib controller's numba step against the numpy reference (core.operational_space)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled import khatib_kernels as kernels
from oac_drake.core.joint_limit_repulsion import joint_limit_torques
from oac_drake.core.operational_space import (
    FirstParameters,
    first_repulsion,
    null_space_torque_projector,
    operational_space_torque,
    repulsion_torques,
    row_inertias,
    task_space_inertia,
)

#: Relative agreement: M^-1 and the eigen-decomposition of J M^-1 J^T come
#: from LAPACK in numba and in numpy, which round differently.
RTOL = 1e-9


def _reference(M, bias, J, jdot_v, X, q, v, reference, q_ref, kp, kd, task, rows, g, rate,
               k, limits, effort, repulsion, limit_repulsion, max_inertia, project):  # fmt: skip
    """The numpy path of KhatibController._step, from the core functions."""
    task_kp, task_kd, conditioning = task
    M_inv = np.linalg.inv(M)
    inertia = task_space_inertia(J, M_inv, conditioning)
    projector = null_space_torque_projector(J, M_inv, inertia)
    acceleration = (
        reference[6:9] + task_kd * (reference[3:6] - J @ v) + task_kp * (reference[0:3] - X)
    )
    torque = operational_space_torque(
        J, inertia, projector, acceleration, jdot_v, M @ (kp * (q_ref - q) - kd * v), bias
    )
    forces = first_repulsion(g[:k], -rate[:k], repulsion)
    inertias = row_inertias(rows[:k], M_inv, max_inertia)
    push = repulsion_torques(rows[:k], inertias, forces)
    if project:
        push = projector @ push
    if limit_repulsion is not None:
        push = push + joint_limit_torques(q, v, limits, M_inv, limit_repulsion)
    return np.clip(torque + push, -effort, effort), push, forces, inertias


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(4, 9),
    c=st.integers(0, 8),
    project=st.booleans(),
    limits_on=st.booleans(),
)
def test_the_kernel_matches_the_operational_space_functions(seed, n, c, project, limits_on):
    # Random well-posed models (M positive-definite), rows inside and outside
    # the influence distance (some below rho_min, some approaching), joints
    # near their limits or without one, and an effort clip that binds.
    rng = np.random.default_rng(seed)
    m = 3
    A = rng.normal(size=(n, n))
    M = A @ A.T + rng.uniform(0.1, 1.0) * np.eye(n)
    bias = rng.normal(scale=5.0, size=n)
    J = rng.normal(scale=0.5, size=(m, n))
    jdot_v, X = rng.normal(size=m), rng.normal(size=m)
    q, v = rng.normal(size=n), rng.normal(size=n)
    reference = rng.normal(size=3 * m)
    q_ref = q + rng.normal(scale=0.2, size=n)
    kp, kd = rng.uniform(0.0, 50.0, n), rng.uniform(0.0, 15.0, n)
    task = (rng.uniform(50.0, 400.0), rng.uniform(5.0, 40.0), 1e-4)
    rows = rng.normal(scale=0.5, size=(c, n))
    g = rng.uniform(-0.02, 0.1, size=c)
    rate = rng.normal(scale=0.2, size=c)
    k = int(rng.integers(0, c + 1))
    limits = np.stack([q - rng.uniform(0.0, 0.3, n), q + rng.uniform(0.0, 0.3, n)])
    limits[0, rng.random(n) < 0.2] = -np.inf
    limits[1, rng.random(n) < 0.2] = np.inf
    effort = rng.uniform(5.0, 200.0, n)
    repulsion = FirstParameters(0.08, 1e-5, 0.0074, rng.uniform(0.0, 30.0))
    limit_repulsion = FirstParameters(0.1, 1e-4, 0.02, 20.0) if limits_on else None
    max_inertia = rng.uniform(1.0, 20.0)

    expected = _reference(M, bias, J, jdot_v, X, q, v, reference, q_ref, kp, kd, task, rows,
                          g, rate, k, limits, effort, repulsion, limit_repulsion, max_inertia,
                          project)  # fmt: skip
    settings_array = kernels.step_settings(*task, max_inertia, project, repulsion, limit_repulsion)
    torque, push = np.empty(n), np.empty(n)
    forces, inertias = np.empty(max(c, 1)), np.empty(max(c, 1))
    kernels.khatib_step(
        M, bias, J, jdot_v, X, q, v, reference, q_ref, kp, kd, settings_array,
        rows, g, rate, k, limits, effort, torque, push, forces, inertias,
    )  # fmt: skip
    scale = 1.0 + np.abs(expected[0]).max()
    np.testing.assert_allclose(torque, expected[0], rtol=RTOL, atol=RTOL * scale)
    np.testing.assert_allclose(push, expected[1], rtol=RTOL, atol=RTOL * scale)
    np.testing.assert_allclose(forces[:k], expected[2], rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(inertias[:k], expected[3], rtol=RTOL, atol=1e-12)
    assert np.all(np.abs(torque) <= effort)


def test_the_controller_step_compiles_once_for_fresh_and_read_only_rows(arm):
    # Read-only rows (the numpy evaluation's shared empty ones) would be a new
    # numba signature, compiled inside a control step.
    import pytest

    from oac_drake.core.compiled.switch import use_numba
    from oac_drake.core.evaluation import _no_active
    from oac_drake.systems.khatib_controller import KhatibController

    if not use_numba():
        pytest.skip("the numpy path has no compiled step")
    controller = KhatibController(arm)
    compiled = controller._compiled
    assert compiled is not None
    signatures = len(kernels.khatib_step.signatures)
    n = 7
    for active in (_no_active(n), controller._no_constraints):
        compiled.step(
            np.zeros(n), 0.0, np.eye(n), np.zeros(n), np.ones((3, n)), np.zeros(3),
            np.zeros(3), np.zeros(n), np.zeros(n), np.zeros(9), np.zeros(n), active, 0,
        )  # fmt: skip
    assert len(kernels.khatib_step.signatures) == signatures
