"""The tip's Jacobian and bias acceleration from the chain: against Drake, differences, numba."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.multibody.tree import JacobianWrtVariable

from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.chain_kernels import tip_motion as tip_kernel
from oac_drake.core.forward_kinematics import SerialChainKinematics
from oac_drake.core.jacobians import tip_motion
from oac_drake.errors import InvalidInputError
from oac_drake.systems.tip_motion import TipMotion


def _random_chain(rng: np.random.Generator, n: int) -> tuple[SerialChainKinematics, np.ndarray]:
    """A chain of random frames and axes, about a third of its joints prismatic, and that mask."""
    fixed = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        rotation = q * np.sign(np.diag(r))
        rotation[:, 0] *= np.linalg.det(rotation)  # a rotation, not a reflection
        fixed[i, :3, :3] = rotation
        fixed[i, :3, 3] = rng.normal(scale=0.15, size=3)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    prismatic = rng.random(n) < 0.3
    tip = rng.normal(scale=0.1, size=3)
    return SerialChainKinematics(fixed, axes, prismatic, tip), prismatic


def test_the_shipped_arm_gives_drakes_jacobian_and_bias_acceleration(shipped_arm):
    plant, _, arm = shipped_arm
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, v = rng.uniform(-2.5, 2.5, 7), rng.uniform(-3.0, 3.0, 7)
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        expected_J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, arm.tip_frame, np.zeros(3), world, world
        )
        expected_bias = plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, arm.tip_frame, np.zeros((3, 1)), world, world
        )[:, 0]
        tip = plant.CalcPointsPositions(context, arm.tip_frame, np.zeros((3, 1)), world)[:, 0]
        points, axes = arm.forward.chain_points(q)
        J, bias = tip_motion(points, axes, arm.prismatic, v)
        np.testing.assert_allclose(points[-1], tip, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, expected_J, rtol=0, atol=1e-12)
        np.testing.assert_allclose(bias, expected_bias, rtol=0, atol=1e-11)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([1, 2, 5, 7, 9]))
def test_jacobian_and_bias_acceleration_match_finite_differences(seed, n):
    """Revolute and prismatic joints: J = dX/dq, and dJ/dt v = d(J v)/dt at fixed v."""
    rng = np.random.default_rng(seed)
    chain, prismatic = _random_chain(rng, n)
    q, v = rng.uniform(-2.0, 2.0, n), rng.uniform(-2.0, 2.0, n)
    J, bias = tip_motion(*chain.chain_points(q), prismatic, v)
    h = 1e-6
    for i in range(n):
        step = np.zeros(n)
        step[i] = h
        forward = chain.chain_points(q + step)[0][-1]
        backward = chain.chain_points(q - step)[0][-1]
        np.testing.assert_allclose(J[:, i], (forward - backward) / (2 * h), rtol=0, atol=1e-6)
    ahead = tip_motion(*chain.chain_points(q + h * v), prismatic, v)[0] @ v
    behind = tip_motion(*chain.chain_points(q - h * v), prismatic, v)[0] @ v
    np.testing.assert_allclose(bias, (ahead - behind) / (2 * h), rtol=0, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([1, 3, 6, 7, 8]))
def test_the_kernel_gives_the_numpy_reference(seed, n):
    rng = np.random.default_rng(seed)
    chain, prismatic = _random_chain(rng, n)
    q, v = rng.uniform(-3.0, 3.0, n), rng.uniform(-3.0, 3.0, n)
    poses = CompiledChain(chain).poses(q)
    points, axes = poses[:, :3, 3], poses[:-1, :3, 2]  # strided views, as the rows carry
    J, bias = np.full((3, n), np.nan), np.full(3, np.nan)
    tip_kernel(points, axes, prismatic, v, J, bias)
    expected_J, expected_bias = tip_motion(points, axes, prismatic, v)
    np.testing.assert_allclose(J, expected_J, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bias, expected_bias, rtol=0, atol=1e-12)


def test_tip_motion_from_the_chain_and_from_the_plant_agree(shipped_arm):
    """What the QP and Khatib controllers take: the rows' chain, or the plant at the same state."""
    plant, _, arm = shipped_arm
    motion = TipMotion(arm, slice(0, 7))
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, v = rng.uniform(-2.5, 2.5, 7), rng.uniform(-3.0, 3.0, 7)
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        expected = [np.array(a) for a in motion.from_plant(context)]
        poses = CompiledChain(arm.forward).poses(q)
        got = motion.from_chain((poses[:, :3, 3], poses[:-1, :3, 2]), v)
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)


@pytest.mark.parametrize("name", ["adaptive", "qp", "potential", "khatib"])
def test_a_chain_of_another_arm_is_refused(shipped_arm, name):
    """A controller takes the chain it is given only if it puts the tip where its own arm does."""
    from pydrake.common.value import Value

    from oac_drake.systems.adaptive_controller import AdaptiveController
    from oac_drake.systems.khatib_controller import KhatibController
    from oac_drake.systems.potential_controller import PotentialController
    from oac_drake.systems.qp_controller import QpController

    systems = {
        "adaptive": AdaptiveController,
        "qp": QpController,
        "potential": PotentialController,
        "khatib": KhatibController,
    }
    _, _, arm = shipped_arm
    q = np.linspace(-0.6, 0.6, 7)
    points, axes = arm.forward.chain_points(q)
    longer = points.copy()
    longer[-1] += (0.0, 0.0, 0.01)  # a tool 1 cm longer than this arm's
    for chain, refused in (((points, axes), False), ((longer, axes), True)):
        controller = systems[name](arm)
        context = controller.CreateDefaultContext()
        controller.get_state_input_port().FixValue(context, np.concatenate([q, np.zeros(7)]))
        reference = np.concatenate([points[-1], np.zeros(6)])
        controller.get_ee_reference_input_port().FixValue(context, reference)
        controller.get_chain_kinematics_input_port().FixValue(context, Value[object](chain))
        if refused:
            with pytest.raises(InvalidInputError, match="same arm"):
                controller.ExecuteInitializationEvents(context)
                context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
        else:
            controller.ExecuteInitializationEvents(context)
            context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
