"""The adaptive controller against a hand computation, and its safe behaviours."""

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator

from oac_drake.core.adaptive_law import AdaptiveGains, adaptive_forces
from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.jacobians import point_jacobians
from oac_drake.errors import InvalidInputError
from oac_drake.systems.adaptive_controller import (
    AdaptiveController,
    AdaptiveControllerConfig,
)
from oac_drake.systems.adaptive_start import gravity_holding_torque
from oac_drake.systems.controller_status import ControllerStatus

Q0 = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.9, 0.2])


class _Harness:
    """The controller alone in a Simulator, inputs fixed by hand, one update per step."""

    def __init__(self, arm, start=0.0, **config):
        self.controller = AdaptiveController(arm, AdaptiveControllerConfig(**config))
        self.simulator = Simulator(self.controller)
        self.context = self.simulator.get_mutable_context()
        self.context.SetTime(start)
        self.start, self.initialized, self.steps = start, False, 0

    def step(self, state, reference, active=None):
        c, ctx = self.controller, self.context
        c.get_state_input_port().FixValue(ctx, state)
        c.get_ee_reference_input_port().FixValue(ctx, reference)
        if active is not None:
            c.get_active_constraints_input_port().FixValue(ctx, Value[object](active))
        if not self.initialized:
            self.simulator.Initialize()
            self.initialized = True
        self.steps += 1
        # The periodic update at t = start + (steps - 1) dt runs inside this advance.
        self.simulator.AdvanceTo(self.start + (self.steps - 0.5) * 0.001)
        return (
            c.get_actuation_output_port().Eval(ctx).copy(),
            c.get_status_output_port().Eval(ctx).copy(),
        )

    def error(self):
        return self.controller.get_configuration_error_output_port().Eval(self.context).copy()


def _tip(arm, q):
    points, axes = arm.chain_points_at(q)
    J = point_jacobians(points[-1:], np.array([6]), points[:-1], axes)[0]
    return points[-1], J


def test_one_step_matches_equations_9_and_10(arm):
    task = AdaptiveGains(
        d0=1.0,
        kp0=500.0,
        kv0=30.0,
        c0=0.1,
        b0=0.2,
        a0=0.3,
        k=(10.0, 20.0, 30.0, 40.0, 50.0, 60.0),
        h=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
        wp=2.0,
        wv=0.5,
    )
    posture = AdaptiveGains(kp0=7.0, kv0=0.7, k=(3.0, 0, 0, 0, 0, 0), h=(0.5, 0, 0, 0, 0, 0))
    harness = _Harness(arm, task=task, posture=posture, saturate=False, start_torque="zero")
    v = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2, 0.1])
    state = np.concatenate([Q0, v])
    X, J = _tip(arm, Q0)
    Xd = X + np.array([0.01, -0.02, 0.005])
    Xd_dot = np.array([0.05, 0.0, -0.02])
    Xd_ddot = np.array([0.1, 0.2, 0.3])
    reference = np.concatenate([Xd, Xd_dot, Xd_ddot])
    torque, status = harness.step(state, reference)

    # Hand computation, first step: all integrals are zero.
    E = Xd - X
    Edot = Xd_dot - J @ v
    q = 2.0 * E + 0.5 * Edot
    d = 1.0 + 1.0 * q
    Kp = 500.0 + 2.0 * q * E
    Kv = 30.0 + 3.0 * q * Edot
    C = 0.1 + 4.0 * q * Xd
    B = 0.2 + 5.0 * q * Xd_dot
    A = 0.3 + 6.0 * q * Xd_ddot
    F_task = d + Kp * E + Kv * Edot + C * Xd + B * Xd_dot + A * Xd_ddot
    posture_joints = [6, 4, 5, 2]
    Ep = np.zeros(4)
    Edp = -v[posture_joints]
    qp = 1.0 * Ep + 0.0 * Edp
    F_posture = 0.0 + 0.5 * qp + 7.0 * Ep + 0.7 * Edp + 0.0 * Q0[posture_joints]
    expected = J.T @ F_task
    expected[posture_joints] += F_posture
    np.testing.assert_allclose(torque, expected, rtol=1e-10, atol=1e-10)
    assert status[0] == ControllerStatus.OK

    # Second step: integrals advanced by dt * q * signal (eq. 10).
    torque2, _ = harness.step(state, reference)
    dt = 0.001
    d2 = 1.0 + 10.0 * dt * q + 1.0 * q
    Kp2 = 500.0 + 20.0 * dt * q * E + 2.0 * q * E
    Kv2 = 30.0 + 30.0 * dt * q * Edot + 3.0 * q * Edot
    C2 = 0.1 + 40.0 * dt * q * Xd + 4.0 * q * Xd
    B2 = 0.2 + 50.0 * dt * q * Xd_dot + 5.0 * q * Xd_dot
    A2 = 0.3 + 60.0 * dt * q * Xd_ddot + 6.0 * q * Xd_ddot
    F2 = d2 + Kp2 * E + Kv2 * Edot + C2 * Xd + B2 * Xd_dot + A2 * Xd_ddot
    expected2 = J.T @ F2
    expected2[posture_joints] += F_posture + 3.0 * dt * qp
    np.testing.assert_allclose(torque2, expected2, rtol=1e-10, atol=1e-10)


def test_adaptive_forces_vectorized_matches_rowwise():
    rng = np.random.default_rng(3)
    gains = AdaptiveGains(
        d0=0.5,
        kp0=3.0,
        kv0=1.0,
        c0=0.2,
        b0=0.1,
        a0=0.05,
        k=tuple(rng.uniform(0.1, 2.0, 6)),
        h=tuple(rng.uniform(0.0, 1.0, 6)),
        wp=1.5,
        wv=0.2,
    )
    table = gains.as_rows(5)
    E, Ed, ref = rng.normal(size=5), rng.normal(size=5), rng.normal(size=(5, 3))
    integrals = rng.normal(size=(5, 6))
    F, _, integrands = adaptive_forces(E, Ed, ref, integrals, table)
    for i in range(5):
        q = 1.5 * E[i] + 0.2 * Ed[i]
        signals = np.array([1.0, E[i], Ed[i], *ref[i]])
        initial = np.array([0.5, 3.0, 1.0, 0.2, 0.1, 0.05])
        g = initial + np.array(gains.k) * integrals[i] + np.array(gains.h) * q * signals
        assert F[i] == pytest.approx(g @ signals, rel=1e-12)
        np.testing.assert_allclose(integrands[i], q * signals)


def _constraint(n, count, aborted, links=(3,), ids=(0,), error=0.01):
    c = len(links)
    J = np.zeros((c, n))
    J[:, 1] = 0.4
    return ActiveConstraints(
        error=np.full(c, error),
        error_rate=np.zeros(c),
        jacobian=J,
        g=np.full(c, -0.01),
        links=np.array(links),
        obstacle_ids=np.array(ids),
        points=np.zeros((c, 3)),
        normals=np.tile([1.0, 0, 0], (c, 1)),
        count=count,
        overloaded=count > 4,
        aborted=aborted,
    )


def test_constraint_row_displaces_lowest_priority_posture(arm):
    state = np.concatenate([Q0, np.zeros(7)])
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    first = _Harness(arm, saturate=False)
    free, _ = first.step(state, reference, ActiveConstraints.none(7))
    error_free = first.error()
    second = _Harness(arm, saturate=False)
    held, status = second.step(state, reference, _constraint(7, 1, False))
    error_held = second.error()
    # The last redundant row now carries the constraint error E_c.
    assert error_held[-1] == pytest.approx(0.01)
    np.testing.assert_allclose(error_held[:3], error_free[:3])
    # The constraint force J_c^T F_c acts along joint 2 only (our J_c).
    delta = held - free
    assert delta[1] > 0.0
    assert status[1] == 1


def test_abort_holds_and_latches(arm, caplog):
    harness = _Harness(arm)
    state = np.concatenate([Q0, np.zeros(7)])
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X + 0.05, np.zeros(6)])
    harness.step(state, reference, ActiveConstraints.none(7))
    overloaded = _constraint(7, 6, True, links=(1, 2, 3, 4), ids=(0, 1, 2, 3))
    with caplog.at_level("WARNING"):
        torque, status = harness.step(state, reference, overloaded)
    assert status[0] == ControllerStatus.ABORTED
    assert "aborted" in caplog.text
    assert np.isfinite(torque).all()
    # Latched: stays aborted after the overload clears; moving the arm away
    # from the hold configuration is resisted by the hold PD (it does work
    # against the displacement).
    displacement = np.full(7, 0.01)
    moved = np.concatenate([Q0 + displacement, np.zeros(7)])
    torque_moved, status = harness.step(moved, reference, ActiveConstraints.none(7))
    assert status[0] == ControllerStatus.ABORTED
    assert np.dot(torque_moved - torque, displacement) < 0.0


def test_non_finite_input_faults_and_holds(arm):
    harness = _Harness(arm)
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    harness.step(np.concatenate([Q0, np.zeros(7)]), reference)
    bad = np.concatenate([Q0, np.zeros(7)])
    bad[9] = np.nan
    torque, status = harness.step(bad, reference)
    assert status[0] == ControllerStatus.FAULT
    assert np.isfinite(torque).all()


def test_rejects_bad_configuration(arm):
    with pytest.raises(InvalidInputError, match="task_dimension"):
        AdaptiveController(arm, AdaptiveControllerConfig(task_dimension=4))
    with pytest.raises(InvalidInputError, match="posture_joints"):
        AdaptiveController(arm, AdaptiveControllerConfig(posture_joints=(1, 1, 2, 3)))
    with pytest.raises(InvalidInputError, match="k must list 6"):
        AdaptiveGains(k=(1.0, 2.0))
    with pytest.raises(InvalidInputError, match=">= 0"):
        AdaptiveGains(h=(-1.0, 0, 0, 0, 0, 0))


@pytest.mark.parametrize("in_place", [True, False])
def test_returning_posture_row_resumes_where_the_constraint_left_it(arm, in_place):
    harness = _Harness(arm, resume_posture_in_place=in_place)
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    harness.step(np.concatenate([Q0, np.zeros(7)]), reference, ActiveConstraints.none(7))
    # A constraint takes joint 3's row while joint 3 turns by 0.2 rad ...
    moved = Q0.copy()
    moved[2] += 0.2
    harness.step(np.concatenate([moved, np.zeros(7)]), reference, _constraint(7, 1, False))
    # ... then lets go: the row of joint 3 is the last of Y.
    harness.step(np.concatenate([moved, np.zeros(7)]), reference, ActiveConstraints.none(7))
    expected = 0.0 if in_place else -0.2
    assert harness.error()[-1] == pytest.approx(expected, abs=1e-12)


def test_constraint_pairs_keep_their_slot_and_integrals(arm):
    """A pair keeps its row (and learned integrals) while it stays active.

    A pair that leaves frees its row, zeroed, and a pair that comes back starts
    fresh; the same active set twice gives the same rows.
    """
    harness = _Harness(arm, saturate=False)
    # Small errors: no torque reaches its limit, where the anti-windup would
    # freeze the integrals this test follows.
    small = 0.001
    controller = harness.controller
    m, r = 3, 4
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    state = np.concatenate([Q0, np.zeros(7)])

    def integrals():
        packed = harness.context.get_discrete_state(controller._state_index).value()
        return packed[controller._slices["integrals"]].reshape(-1, 6)[m + r :].copy()

    def keys():
        packed = harness.context.get_discrete_state(controller._state_index).value()
        return packed[controller._slices["slot_keys"]].tolist()

    key_a, key_b = 5 * 1024 + 2 + 1, 7 * 1024 + 3 + 1  # pair_keys: id * 1024 + link + 1
    harness.step(state, reference, _constraint(7, 1, False, links=(2,), ids=(5,), error=small))
    assert keys() == [key_a, 0, 0, 0] and np.abs(integrals()[0]).sum() > 0
    learned_a = integrals()[0]
    harness.step(state, reference, _constraint(7, 2, False, links=(3, 2), ids=(7, 5), error=small))
    assert keys() == [key_a, key_b, 0, 0]
    assert np.abs(integrals()[0] - learned_a).sum() > 0  # A went on learning in slot 0
    harness.step(state, reference, _constraint(7, 2, False, links=(3, 2), ids=(7, 5), error=small))
    assert keys() == [key_a, key_b, 0, 0]  # the same set again: the same rows
    harness.step(state, reference, _constraint(7, 1, False, links=(3,), ids=(7,), error=small))
    assert keys() == [0, key_b, 0, 0]
    assert not integrals()[0].any()  # A's row was cleared when A left
    before = integrals()
    harness.step(state, reference, _constraint(7, 2, False, links=(3, 2), ids=(7, 5), error=small))
    assert keys() == [key_a, key_b, 0, 0]
    # A came back into the free slot 0 from zero integrals: one step's worth,
    # the same as its very first step (same row error), and B kept learning.
    assert not before[0].any()
    np.testing.assert_allclose(integrals()[0], learned_a, rtol=1e-12)
    assert np.abs(integrals()[1] - before[1]).sum() > 0


def test_adaptive_forces_refuses_arrays_that_would_broadcast():
    table = AdaptiveGains().as_rows(3)
    with pytest.raises(InvalidInputError, match="integrals"):
        adaptive_forces(np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros(6), table)
    with pytest.raises(InvalidInputError, match="table"):
        adaptive_forces(np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros((3, 6)), table[:1])


def test_a_ragged_gain_is_refused_with_our_error():
    with pytest.raises(InvalidInputError, match="d0"):
        AdaptiveGains(d0=(1.0, (2.0, 3.0)))


def _alone(arm, config=None, active=None, state=None):
    """The adaptive controller alone in a Simulator, its inputs fixed."""
    from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig

    controller = AdaptiveController(arm, config or AdaptiveControllerConfig())
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    q0 = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    X, _ = arm.chain_points_at(q0)
    state = np.concatenate([q0, np.zeros(7)]) if state is None else state
    controller.get_state_input_port().FixValue(context, state)
    m = controller._m
    reference = np.concatenate([X[-1], np.zeros(m - 3), np.zeros(2 * m)])
    controller.get_ee_reference_input_port().FixValue(context, reference)
    if active is not None:
        controller.get_active_constraints_input_port().FixValue(context, Value[object](active))
    return controller, simulator, context


def test_a_joint_unmeasured_at_the_start_gets_a_finite_hold(arm):
    """NaN at initialization latches FAULT; the hold torque is finite once the joint is measured.

    The joint is held where it is first seen, and from then on the hold
    carries the arm's weight there (the model's gravity torque).
    """
    state = np.concatenate([[0.0, np.nan, 0.0, -1.4, 0.0, 0.9, 0.0], np.zeros(7)])
    controller, simulator, context = _alone(arm, state=state)
    simulator.Initialize()
    simulator.AdvanceTo(0.003)
    assert int(controller.get_status_output_port().Eval(context)[0]) == ControllerStatus.FAULT
    assert np.isfinite(controller.get_actuation_output_port().Eval(context)).all()
    state[1] = 0.6
    controller.get_state_input_port().FixValue(context, state)
    simulator.AdvanceTo(0.006)
    torque = controller.get_actuation_output_port().Eval(context)
    assert np.isfinite(torque).all()
    # Held where it was first measured, at rest: no stiffness pull at that
    # very configuration, only its weight.
    weight = gravity_holding_torque(arm, state[:7])
    np.testing.assert_allclose(torque, weight, rtol=1e-9, atol=1e-9)


def _active_beside(arm, links, max_rows, policy="abort", soi=0.15, influence=0.0):
    from oac_drake.core.obstacles import ObstacleSet
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

    q0 = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])
    X, _ = arm.chain_points_at(q0)
    centers = np.array([0.5 * (X[i] + X[i + 1]) + [0.0, 0.12, 0.0] for i in links])
    system = ObstacleConstraintSystem(
        arm, max_rows=max_rows, overload_policy=policy, influence_distance=influence
    )
    context = system.CreateDefaultContext()
    system.get_state_input_port().FixValue(context, np.concatenate([q0, np.zeros(7)]))
    obstacles = ObstacleSet(centers, soi_radii=soi)
    system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
    return system.get_active_constraints_output_port().Eval(context)


@pytest.mark.parametrize(
    "policy, expected", [(None, ControllerStatus.ABORTED), ("closest", ControllerStatus.OVERLOADED)]
)
def test_more_pairs_than_rows_are_never_dropped_silently(arm, policy, expected):
    """More pairs than the controller's r: it aborts, or keeps the closest r if told so.

    A constraint system with more rows than the controller's r passes 5 pairs
    unflagged: the controller aborts (the patent's rule) or, if told "closest",
    keeps the closest r and reports OVERLOADED.
    """
    from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig

    active = _active_beside(arm, range(1, 6), max_rows=7)
    assert active.count > 4 and not active.overloaded  # more than r = 4, unflagged
    config = AdaptiveControllerConfig(overload_policy=policy)
    controller, simulator, context = _alone(arm, config, active)
    simulator.Initialize()
    simulator.AdvanceTo(0.005)
    status = controller.get_status_output_port().Eval(context)
    assert int(status[0]) == expected and int(status[1]) == active.count


@pytest.mark.parametrize(
    "soi, expected", [(0.115, ControllerStatus.OK), (0.125, ControllerStatus.OVERLOADED)]
)
def test_pairs_only_within_the_zone_do_not_overload(arm, soi, expected):
    """Five pairs within the 1 cm activation zone: OVERLOADED only once they are inside their SOIs.

    The centres lie 12 cm from their links: with SOI 11.5 cm every pair is
    5 mm outside its SOI (weighed in, but no constraint of the method is
    active); with 12.5 cm every pair is inside it.
    """
    from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig

    config = AdaptiveControllerConfig(overload_policy="closest")
    active = _active_beside(arm, range(1, 6), 7, "closest", soi, config.activation_zone)
    assert active.count >= 5 and active.violated == (5 if soi > 0.12 else 0)
    controller, simulator, context = _alone(arm, config, active)
    simulator.Initialize()
    simulator.AdvanceTo(0.005)
    status = controller.get_status_output_port().Eval(context)
    assert int(status[0]) == expected and int(status[1]) == active.count


def test_a_misspelt_controller_overload_policy_is_refused(arm):
    from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig

    with pytest.raises(InvalidInputError, match="'sometimes'"):
        AdaptiveController(arm, AdaptiveControllerConfig(overload_policy="sometimes"))


def _approaching(n, g, speed=0.05):
    """One pair at constraint value g, approaching the SOI at ``speed`` [m/s]."""
    row = _constraint(n, 1, False)
    return row._replace(g=np.array([g]), error=np.array([-g]), error_rate=np.array([speed]))


def _torque_jump(arm, zone, before, after, **config):
    """|torque change| when the pair goes from ``before`` to ``after`` in one step.

    The zone alone unless ``config`` says otherwise: no widening by speed,
    no start ramp.
    """
    config = {"zone_lead": 0.0, "start_ramp": 0.0, **config}
    harness = _Harness(arm, saturate=False, activation_zone=zone, **config)
    state = np.concatenate([Q0, np.zeros(7)])
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    harness.step(state, reference, before)
    first, _ = harness.step(state, reference, before)
    second, _ = harness.step(state, reference, after)
    return np.abs(second - first).max()


def test_a_pair_entering_the_activation_zone_changes_the_torque_continuously(arm):
    none = ActiveConstraints.none(7)
    # Entering the zone's outer edge: the row comes in with a weight near 0.
    entering = _torque_jump(arm, 0.01, none, _approaching(7, 0.00999))
    # The patent's switch at the boundary: the approach-rate term steps in.
    switched = _torque_jump(arm, 0.0, none, _approaching(7, -1e-5))
    assert entering < 1e-3
    assert switched > 10.0  # kv0 (2000) x 0.05 m/s on a 0.4 m lever, minus the posture row
    # Across the SOI boundary inside the zone the torque changes as it does
    # between two steps inside: with the state, not with the crossing.
    crossing = _torque_jump(arm, 0.01, _approaching(7, 1e-5), _approaching(7, -1e-5))
    inside = _torque_jump(arm, 0.01, _approaching(7, -3e-5), _approaching(7, -5e-5))
    assert crossing < 0.02 * switched
    assert crossing == pytest.approx(inside, rel=0.5)


def test_a_fast_pair_enters_at_the_edge_of_its_widened_zone_continuously(arm):
    none = ActiveConstraints.none(7)
    lead = {"zone_lead": 0.1}
    # At 0.5 m/s the zone is 1 + 5 cm: a pair at 5.999 cm weighs in near 0 ...
    entering = _torque_jump(arm, 0.01, none, _approaching(7, 0.05999, 0.5), **lead)
    # ... and at 3 cm it already brakes, where the 1 cm zone would not yet.
    braking = _torque_jump(arm, 0.01, none, _approaching(7, 0.03, 0.5), **lead)
    unwidened = _torque_jump(arm, 0.01, none, _approaching(7, 0.03, 0.5))
    assert entering < 1e-3
    assert braking > 1.0 and unwidened < 1e-9


def test_the_start_ramp_brings_a_moving_pairs_damper_in_over_its_time(arm):
    """A pair already approaching in the zone at switch-on: no full damper in the first step."""
    state = np.concatenate([Q0, np.zeros(7)])
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])

    def torques(ramp, active):
        harness = _Harness(arm, saturate=False, zone_lead=0.0, start_ramp=ramp)
        return np.array([harness.step(state, reference, active)[0] for _ in range(80)])

    pair, none = _approaching(7, 0.005, 0.2), ActiveConstraints.none(7)
    for ramp in (0.0, 0.05):
        damper = np.abs(torques(ramp, pair) - torques(ramp, none)).max(axis=1)
        if ramp == 0.0:
            full = damper[0]
            assert full > 5.0  # the damper is all there in the first step
        else:
            assert damper[0] < 0.1 * full  # not at switch-on
            assert np.abs(np.diff(damper)).max() < 0.1 * full  # brought in over the ramp
            assert damper[60] == pytest.approx(full, rel=0.2)  # all of it after 50 ms


def test_the_start_ramp_counts_from_the_controllers_start_not_from_t_0(arm):
    """A diagram whose simulation starts at t = 5 s gets the same ramp as one that starts at 0."""
    state = np.concatenate([Q0, np.zeros(7)])
    X, _ = _tip(arm, Q0)
    reference = np.concatenate([X, np.zeros(6)])
    pair = _approaching(7, 0.005, 0.2)

    def torques(start, ramp=0.05):
        harness = _Harness(arm, start=start, saturate=False, zone_lead=0.0, start_ramp=ramp)
        return np.array([harness.step(state, reference, pair)[0] for _ in range(80)])

    at_zero, later, unramped = torques(0.0), torques(5.0), torques(5.0, ramp=0.0)
    # The periodic updates fall on multiples of the period either way: the
    # same steps, the same torques, to the rounding of t - t_start.
    np.testing.assert_allclose(later, at_zero, rtol=1e-9, atol=1e-9)
    # And the ramp acts at 5 s: the first steps differ from a run without it.
    assert np.abs(later[0] - unramped[0]).max() > 1.0


def test_a_pair_leaving_its_soi_changes_the_torque_continuously(arm):
    """A link pushed out of its SOI crosses g = 0 receding: its damping must not step there."""
    # What the receding rate is worth where it is weighed in fully (a zone deep).
    damping = _torque_jump(arm, 0.01, _approaching(7, -0.02, 0.0), _approaching(7, -0.02, -0.2))
    crossing = _torque_jump(arm, 0.01, _approaching(7, -1e-5, -0.2), _approaching(7, 1e-5, -0.2))
    assert damping > 10.0  # kv0 (2000) x 0.2 m/s on a 0.4 m lever
    assert crossing < 0.01 * damping


@pytest.mark.parametrize(
    "name, penetration_mm, rms_mm",
    [("elbow_sphere", 0.32, 1.40), ("two_spheres", 0.82, 2.20), ("moving_sphere", 1.50, 1.30)],
)
def test_avoidance_is_smooth_on_the_built_in_scenarios(name, penetration_mm, rms_mm):
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    metrics = run_scenario(load_scenario(name), "adaptive").metrics
    assert metrics["collisions"] == 0
    assert metrics["max_soi_penetration_m"] <= penetration_mm * 1e-3
    assert metrics["ee_rms_error_m"] <= rms_mm * 1e-3
    # Each obstacle is met once: at most one entry and one exit per obstacle.
    assert metrics["active_set_changes"] <= 2 * 2
    # Within twice the free move's torque rate (268 N m/s at the 99th percentile).
    assert metrics["torque_rate_p99_Nm_per_s"] <= 550.0
    assert metrics["torque_rate_max_Nm_per_s"] <= 5000.0


def _sliding_past_a_joint(arm, fade: bool) -> float:
    """Largest torque change per 0.5 mm as a sphere slides along link 3 past joint 4."""
    from oac_drake.core.evaluation import evaluate_constraints
    from oac_drake.core.obstacles import ObstacleSet

    zone, soi = 0.03, 0.1
    points, axes = arm.chain_points_at(Q0)
    along = points[4] - points[3]
    along /= np.linalg.norm(along)
    side = np.cross(along, axes[3])
    side /= np.linalg.norm(side)
    harness = _Harness(arm, saturate=False, activation_zone=zone)
    state = np.concatenate([Q0, np.zeros(7)])
    reference = np.concatenate([points[-1], np.zeros(6)])
    torques, rows = [], set()
    for s in np.arange(-0.06, 0.03, 0.0005):  # from inside link 3 to beyond its far end
        center = points[4] + s * along + (soi + 0.015) * side
        active = evaluate_constraints(
            points,
            axes,
            np.zeros(7),
            ObstacleSet(center[None], soi_radii=soi),
            4,
            "closest",
            None,
            zone,
        ).active
        assert active.chain_ends
        rows.update(active.links.tolist())
        torque, _ = harness.step(
            state, reference, active if fade else active._replace(chain_ends=False)
        )
        torques.append(torque)
    assert {3, 4} <= rows  # link 3's pair was there, and left at the joint
    return float(np.abs(np.diff(torques, axis=0)).max())


def test_a_pair_leaving_at_its_links_far_end_fades_out(arm):
    """On the chain's segments a pair at its link's far end leaves the set: its row fades first."""
    faded = _sliding_past_a_joint(arm, fade=True)
    dropped = _sliding_past_a_joint(arm, fade=False)
    assert dropped > 5.0 * faded
