"""The chain's mass matrix and bias torque (numpy references and kernels) against Drake's."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest
from drake_mass import DrakeBiasTorque, DrakeMassMatrix
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.core.chain_mass import chain_bias_torque, chain_mass_matrix
from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.mass_kernels import chain_dynamics_into, chain_mass_matrix_into
from oac_drake.model.arm import add_arm
from oac_drake.model.link_inertias import chain_link_inertias
from oac_drake.systems.chain_mass_matrix import ChainDynamics

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOT_DATA = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOT_DATA = False


def _agree_with_drake(arm, samples=40):
    """Both forms against the plant at random configurations within the limits."""
    inertias, reflected = chain_link_inertias(arm)
    drake = DrakeMassMatrix(arm)
    terms = CompiledChain(arm.forward).terms
    n = arm.num_joints
    poses, links, out = np.zeros((n + 1, 4, 4)), np.zeros((n, 13)), np.zeros((n, n))
    lower = np.maximum(arm.lower_position_limits(), -np.pi)
    upper = np.minimum(arm.upper_position_limits(), np.pi)
    prismatic = np.array(arm.prismatic, dtype=bool)
    for q in np.random.default_rng(4).uniform(lower, upper, (samples, n)):
        expected = drake(q)
        scale = np.abs(expected).max()
        reference = chain_mass_matrix(arm.forward.poses(q), prismatic, inertias, reflected)
        np.testing.assert_allclose(reference, expected, rtol=0, atol=1e-12 * scale)
        chain_mass_matrix_into(terms, q, prismatic, inertias, reflected, poses, links, out)
        np.testing.assert_allclose(out, reference, rtol=0, atol=1e-13 * scale)
    _bias_agrees_with_drake(arm, inertias, reflected, terms, lower, upper, samples)


def _bias_agrees_with_drake(arm, inertias, reflected, terms, lower, upper, samples):
    """C v - tau_g at random states, and M with it from the one-pass kernel and ChainDynamics."""
    drake_mass, drake_bias = DrakeMassMatrix(arm), DrakeBiasTorque(arm)
    gravity = arm.plant.gravity_field().gravity_vector()
    n = arm.num_joints
    prismatic = np.array(arm.prismatic, dtype=bool)
    poses, links, work = np.zeros((n + 1, 4, 4)), np.zeros((n, 13)), np.zeros((n, 6))
    mass, bias = np.zeros((n, n)), np.zeros(n)
    dynamics = ChainDynamics(arm)
    rng = np.random.default_rng(5)
    for i in range(samples):
        q = rng.uniform(lower, upper)
        v = np.zeros(n) if i == 0 else rng.uniform(-3.0, 3.0, n)  # at rest: gravity alone
        expected = drake_bias.bias(q, v)
        scale = np.abs(expected).max()
        reference = chain_bias_torque(arm.forward.poses(q), prismatic, inertias, v, gravity)
        np.testing.assert_allclose(reference, expected, rtol=0, atol=1e-12 * scale)
        chain_dynamics_into(
            terms, q, v, prismatic, inertias, reflected, gravity, poses, links, work, mass, bias
        )
        np.testing.assert_allclose(bias, reference, rtol=0, atol=1e-13 * scale)
        expected_mass = drake_mass(q)
        mass_scale = np.abs(expected_mass).max()
        np.testing.assert_allclose(mass, expected_mass, rtol=0, atol=1e-12 * mass_scale)
        both = dynamics.mass_and_bias(q, v)
        np.testing.assert_allclose(both[0], expected_mass, rtol=0, atol=1e-12 * mass_scale)
        np.testing.assert_allclose(both[1], expected, rtol=0, atol=1e-12 * scale)


def test_the_shipped_arm(arm):
    _agree_with_drake(arm)


def test_a_prismatic_joint_reflected_inertia_and_a_welded_tool(tmp_path):
    from serial_arm import serial_arm_urdf

    text = serial_arm_urdf(6)
    # joint 3 slides; joint 2's actuator has a geared rotor; a tool hangs off the tip.
    text = text.replace(
        '<joint name="joint3" type="revolute">', '<joint name="joint3" type="prismatic">'
    )
    text = text.replace(
        '<actuator name="joint2_motor">',
        '<actuator name="joint2_motor"><drake:rotor_inertia value="2e-4"/>'
        '<drake:gear_ratio value="100"/>',
    )
    text = text.replace(
        "</robot>",
        '<link name="tool"><inertial><origin xyz="0.05 0.02 0.1"/><mass value="1.5"/>'
        '<inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0.002" izz="0.005"/>'
        '</inertial></link><joint name="tool_joint" type="fixed"><parent link="ee"/>'
        '<child link="tool"/><origin xyz="0 0 0.02" rpy="0.3 0.2 0.1"/></joint></robot>',
    )
    path = tmp_path / "slide_arm.urdf"
    path.write_text(text)
    arm = add_arm(MultibodyPlant(0.001), path)[1]
    assert arm.prismatic[2]
    inertias, reflected = chain_link_inertias(arm)
    assert reflected[1] == pytest.approx(2e-4 * 100**2)
    _agree_with_drake(arm)


@pytest.mark.skipif(not HAVE_ROBOT_DATA, reason="example-robot-data is not installed")
@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "z1"])
def test_the_registry_arms(name):
    _agree_with_drake(add_arm(MultibodyPlant(0.001), name)[1])
