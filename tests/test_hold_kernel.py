"""The hold's kernel against the numpy hold it compiles, state updates included."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled.hold_kernels import hold_torque_into
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.joint_hold import HOLD_REST_SPEED, HoldGains, hold_torque
from oac_drake.systems.adaptive_controller import AdaptiveController
from oac_drake.systems.controller_status import ControllerStatus
from tests.test_adaptive_controller import Q0, _constraint, _Harness, _tip

N = 4


def _values(data, scale, non_finite):
    """(N,) values within +-scale, some of them NaN or inf when ``non_finite``."""
    values = np.array(data.draw(st.lists(st.floats(-scale, scale), min_size=N, max_size=N)))
    if non_finite:
        holes = data.draw(st.lists(st.sampled_from([0.0, np.nan, np.inf]), min_size=N, max_size=N))
        values = np.where(np.array(holes) == 0.0, values, np.array(holes))
    return values


@settings(max_examples=400, deadline=None)
@given(
    data=st.data(),
    non_finite=st.booleans(),
    count=st.sampled_from([1.0, 2.0, 3.0, 4.0]),
    slow=st.booleans(),
)
def test_the_hold_kernel_is_the_numpy_hold(data, non_finite, count, slow):
    root = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=N * N, max_size=N * N)))
    mass = root.reshape(N, N) @ root.reshape(N, N).T + 0.1 * np.eye(N)
    gains = HoldGains(
        _values(data, 500.0, False) ** 2 / 500.0,
        np.abs(_values(data, 300.0, False)),
        np.abs(_values(data, 1.0, False)),
        3,
    )
    effort = np.array([50.0, 20.0, np.inf, 5.0])
    hold_q = _values(data, 2.0, non_finite)
    bias = _values(data, 10.0, False)
    q = _values(data, 2.0, non_finite)
    v = _values(data, HOLD_REST_SPEED if slow else 3.0, non_finite)
    holding = np.array([count])
    expected_state = (holding.copy(), hold_q.copy(), bias.copy())
    expected = hold_torque(*expected_state, q, v, mass, gains, effort)
    out, work = np.empty(N), np.empty((2, N))
    hold_torque_into(holding, hold_q, bias, q, v, mass, *gains, effort, HOLD_REST_SPEED, work, out)
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(holding, expected_state[0])
    np.testing.assert_array_equal(hold_q, expected_state[1])
    np.testing.assert_allclose(bias, expected_state[2], rtol=1e-12, atol=1e-12)


_FRESH_PROCESS = """
from pydrake.multibody.plant import MultibodyPlant
from oac_drake.core.compiled.hold_kernels import hold_torque_into
from oac_drake.model.arm import add_arm
from oac_drake.systems.adaptive_controller import AdaptiveController
plant = MultibodyPlant(0.001)
AdaptiveController(add_arm(plant)[1])
print(len(hold_torque_into.signatures))
"""


@pytest.mark.skipif(not use_numba(), reason="the kernel path only")
def test_the_controller_loads_the_hold_kernel_when_built():
    # In a new process, so that no other test has loaded it: the kernel for
    # the step's argument types is there before any step holds the arm.
    run = subprocess.run(
        [sys.executable, "-c", _FRESH_PROCESS], capture_output=True, text=True, check=True
    )
    assert run.stdout.split()[-1] == "1"


@pytest.mark.skipif(not use_numba(), reason="the kernel path only")
def test_a_held_step_compiles_nothing(arm):
    AdaptiveController(arm)
    signatures = len(hold_torque_into.signatures)
    harness = _Harness(arm)
    state = np.concatenate([Q0, np.zeros(7)])
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    overloaded = _constraint(7, 6, True, links=(1, 2, 3, 4), ids=(0, 1, 2, 3))
    _, status = harness.step(state, reference, overloaded)
    harness.step(state, reference, overloaded)
    assert status[0] == ControllerStatus.ABORTED
    assert len(hold_torque_into.signatures) == signatures
