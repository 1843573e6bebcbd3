"""Braking through the mass matrix: every mode of the arm at the joints' own rates."""

from __future__ import annotations

import numpy as np
from drake_mass import DrakeMassMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia

from oac_drake.core.joint_hold import MAX_DAMPING_STEP, damped_stop_torque
from oac_drake.model.arm import add_arm
from oac_drake.systems.chain_mass_matrix import ChainMassMatrix
from oac_drake.systems.joint_stop import damping_rates
from oac_drake.systems.qp_controller import QpController, QpControllerConfig

DT = 0.001
#: Two joints whose counter-rotation has 1 % of either one's inertia.
LIGHT_MODE = np.array([[1.0, 0.99], [0.99, 1.0]])


def _brake(mass_seen_by_stop, seconds=0.5):
    """Brakes LIGHT_MODE from a counter-rotation at 1 rad/s, the torque a period late.

    Returns the largest speed over the last 0.1 s.
    """
    rates = np.full(2, 20.0)
    v, applied, speeds = np.array([1.0, -1.0]), np.zeros(2), []
    for _ in range(int(seconds / DT)):
        torque = damped_stop_torque(np.zeros(2), mass_seen_by_stop, rates, v, np.full(2, 1e3))
        v = v + DT * np.linalg.solve(LIGHT_MODE, applied)
        applied = torque
        speeds.append(np.abs(v).max())
    return max(speeds[-100:])


def test_a_light_mode_brakes_through_the_mass_matrix():
    assert _brake(LIGHT_MODE) < 1e-3
    # The same rates on a diagonal (kd = D M_jj): 2 on the light mode, which grows.
    assert _brake(np.diag(np.diag(LIGHT_MODE))) > 1.0


def test_stop_torque_is_finite_and_clipped():
    torque = damped_stop_torque(
        np.array([1.0, np.nan]), np.eye(2), np.ones(2), np.array([-100.0, 0.0]), np.full(2, 50.0)
    )
    np.testing.assert_array_equal(torque, [50.0, 0.0])


def test_damping_rates_are_per_joint_inertia_and_capped(arm):
    kd = np.array([40.0, 40.0, 20.0, 20.0, 2.0, 2.0, 1e6])
    inertia = arm.joint_inertias()
    rates = damping_rates(kd, inertia, DT)
    np.testing.assert_allclose(rates[:6], kd[:6] / inertia[:6])
    assert rates[6] == MAX_DAMPING_STEP / DT


def test_qp_stop_uses_the_rates_of_its_kd(arm):
    controller = QpController(arm, QpControllerConfig(stop_kd=3.0))
    np.testing.assert_allclose(
        controller._stop_rates, np.minimum(3.0 / arm.joint_inertias(), MAX_DAMPING_STEP / DT)
    )


def test_mass_matrix_of_an_arm_in_a_larger_plant():
    # A free body in the plant as well: the arm's block of the plant's mass
    # matrix, whichever columns its joints have.
    plant = MultibodyPlant(0.001)
    plant.AddRigidBody("crate", SpatialInertia.SolidBoxWithMass(2.0, 0.3, 0.3, 0.3))
    _, arm = add_arm(plant)
    q = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])
    context = plant.CreateDefaultContext()
    positions = plant.GetPositions(context, arm.model_instance)
    positions[arm.position_indices] = q
    plant.SetPositions(context, arm.model_instance, positions)
    columns = [joint.velocity_start() for joint in arm.joints]
    expected = plant.CalcMassMatrix(context)[np.ix_(columns, columns)]
    assert plant.num_velocities() == 13
    np.testing.assert_allclose(DrakeMassMatrix(arm)(q), expected, rtol=1e-14, atol=0)
    # the controllers' own, from the chain: the same matrix to rounding
    scale = np.abs(expected).max()
    np.testing.assert_allclose(ChainMassMatrix(arm)(q), expected, rtol=0, atol=1e-13 * scale)
