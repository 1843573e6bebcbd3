"""The potential controller's numba step against the numpy reference (core.potential)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled import potential_kernels as kernels
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.jacobians import point_jacobians
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.potential import (
    RepulsionParameters,
    joint_velocity_bounds,
    potential_velocity,
)
from oac_drake.systems.potential_controller import PotentialController, PotentialControllerConfig

#: Absolute agreement [rad/s]. The null-space projector N = I - J^+ J cancels
#: O(1) terms, so its rounding (LAPACK's SVD in numba and in numpy round
#: differently) grows with the condition of J: random chains reach 1e7, where
#: N's entries are 1e-9 of noise on either path. The built-in scenarios'
#: closed-loop figures agree to about 1e-11 relative.
TOLERANCE = 1e-8


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(4, 9),
    c=st.integers(0, 8),
    tight=st.booleans(),
    feedforward=st.booleans(),
)
def test_the_kernel_matches_potential_velocity(seed, n, c, tight, feedforward):
    # Random chains (some joints prismatic, some without limits), rows that
    # may repeat (rank-deficient), and velocity limits tight enough to clamp.
    rng = np.random.default_rng(seed)
    m = 3
    points = rng.normal(scale=0.4, size=(n + 1, 3))
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    prismatic = rng.random(n) < 0.2
    q, v = rng.normal(size=n), rng.normal(size=n)
    q_min = np.where(rng.random(n) < 0.2, -np.inf, q - rng.uniform(0.0, 0.5, n))
    q_max = np.where(rng.random(n) < 0.2, np.inf, q + rng.uniform(0.0, 0.5, n))
    v_max = rng.uniform(0.05, 0.3, n) if tight else rng.uniform(1.0, 3.0, n)
    reference = rng.normal(scale=0.3, size=3 * m)
    J_o = rng.normal(size=(c, n))
    if c > 2:
        J_o[-1] = J_o[0]
    g = rng.uniform(-0.02, 0.1, size=c)
    error_rate = rng.normal(scale=0.1, size=c)
    params = RepulsionParameters(
        0.08, rng.uniform(0.0, 0.04), rng.uniform(0.1, 1.0), rng.uniform(1.0, 3.0),
        rng.uniform(0.05, 0.5),
    )  # fmt: skip
    config = dict(
        task_epsilon=0.05, task_damping=0.05, obstacle_epsilon=0.05, obstacle_damping=0.05,
        limit_gain=5.0, position_margin=0.02, obstacle_feedforward=feedforward,
    )  # fmt: skip
    task_gain = rng.uniform(5.0, 30.0, m)
    centering = rng.uniform(0.5, 2.0, n)
    q_center = q + rng.normal(scale=0.2, size=n)
    max_clamped = int(rng.integers(0, 5))

    J_e = point_jacobians(points[-1:], np.array([n - 1]), points[:-1], axes, prismatic)[0]
    lower, upper = joint_velocity_bounds(q, q_min, q_max, v_max, 5.0, 0.02)
    speed = J_o @ v + error_rate if feedforward else np.zeros(c)
    expected = potential_velocity(
        J_e, reference[:m] - points[-1], reference[m : 2 * m], J_o, g, speed, q, q_center,
        lower, upper, params, task_gain=task_gain, centering_gain=centering,
        max_clamped=max_clamped,
    )  # fmt: skip

    velocity = np.empty(n)
    parts = np.empty((len(kernels.PARTS), n))
    task_velocity, singular_values = np.empty(m), np.empty(m)
    clamped = np.empty(n, dtype=bool)
    gains = np.empty((3, max(c, 1)))
    kernels.potential_step(
        points, axes, prismatic, q, v, reference, J_o, g, error_rate,
        kernels.step_settings(params, **config), max_clamped, task_gain, centering, q_center,
        q_min, q_max, v_max, velocity, parts, task_velocity, singular_values, clamped, gains,
    )  # fmt: skip
    np.testing.assert_array_equal(parts[4], lower)
    np.testing.assert_array_equal(parts[5], upper)
    np.testing.assert_array_equal(clamped, expected.clamped)
    np.testing.assert_allclose(velocity, expected.velocity, rtol=1e-9, atol=TOLERANCE)
    terms = (expected.task_term, expected.centering_term, expected.obstacle_term)
    for row, value in zip(parts[:4], (expected.unclipped, *terms)):
        np.testing.assert_allclose(row, value, rtol=1e-9, atol=TOLERANCE)
    np.testing.assert_allclose(task_velocity, expected.task_velocity, rtol=1e-9, atol=TOLERANCE)
    np.testing.assert_allclose(
        singular_values, expected.task_singular_values, rtol=1e-9, atol=TOLERANCE
    )
    for row, value in zip(gains[:, :c], (expected.alpha_h, expected.alpha_o, expected.target)):
        np.testing.assert_allclose(row, value, rtol=1e-9, atol=TOLERANCE)
    assert np.all(velocity >= lower) and np.all(velocity <= upper)


@pytest.mark.skipif(not use_numba(), reason="the numpy path has no compiled step")
def test_the_controller_takes_the_compiled_step_and_reports_it(arm):
    # The controller's last_step on the compiled path is the numpy command of
    # the same inputs, and it takes that path (one compiled signature).
    controller = PotentialController(arm, PotentialControllerConfig())
    assert controller._compiled is not None
    q = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    v = np.linspace(-0.2, 0.2, 7)
    points, axes = arm.chain_points_at(q)
    middle = 0.5 * (points[3] + points[4])
    obstacles = ObstacleSet(np.array([middle + [0.0, 0.2, 0.0]]), soi_radii=np.array([0.17]))
    active = evaluate_constraints(
        points, axes, v, obstacles, 16, "closest", influence_distance=0.08
    ).active
    assert active.g.size > 0
    reference = np.concatenate([points[-1] + [0.01, 0.0, 0.0], np.zeros(6)])
    x = np.zeros(controller._slices["status"].stop + 10)
    x[controller._slices["q_center"]] = q
    state = np.concatenate([q, v])
    controller._step(x, 0.0, state, reference, active, None)
    step = controller.last_step
    assert step is not None
    tip = points[-1]
    J_e = point_jacobians(points[-1:], np.array([6]), points[:-1], axes)[0]
    config = controller.config
    lower, upper = joint_velocity_bounds(
        q, controller._q_min, controller._q_max, controller._v_max,
        config.limit_gain, config.position_margin,
    )  # fmt: skip
    expected = potential_velocity(
        J_e, reference[:3] - tip, reference[3:6], active.jacobian, active.g,
        active.jacobian @ v + active.error_rate, q, q, lower, upper, config.repulsion,
        task_gain=controller._task_gain, centering_gain=controller._centering,
    )  # fmt: skip
    np.testing.assert_allclose(step.velocity, expected.velocity, rtol=1e-9, atol=TOLERANCE)
    np.testing.assert_allclose(step.alpha_h, expected.alpha_h, rtol=1e-9, atol=TOLERANCE)
    np.testing.assert_allclose(
        x[controller._slices["command"]], expected.velocity, rtol=1e-9, atol=TOLERANCE
    )


@pytest.mark.skipif(not use_numba(), reason="the numpy path has no compiled step")
def test_the_step_compiles_once_whatever_layout_its_inputs_come_in(arm):
    # Chain points as views of the link poses or as arrays of their own, rows
    # fresh or read-only: the kernel loaded at construction serves them all
    # (a new signature would compile inside a control step).
    from oac_drake.core.evaluation import _no_active

    controller = PotentialController(arm, PotentialControllerConfig())
    compiled = controller._compiled
    assert compiled is not None
    signatures = len(kernels.potential_step.signatures)
    q, v = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]), np.zeros(7)
    poses = arm.forward.poses(q)
    views = (poses[:, :3, 3], poses[:-1, :3, 2])
    copies = tuple(np.array(part) for part in views)
    read_only = _no_active(7)
    fresh = controller._no_constraints
    command = np.zeros(7)
    for points, axes in (views, copies):
        for active in (read_only, fresh):
            compiled.step(command, q, v, points, axes, np.zeros(9), active, q)
    assert len(kernels.potential_step.signatures) == signatures
