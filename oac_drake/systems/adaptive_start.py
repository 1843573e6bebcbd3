"""The adaptive controller's start: the bias d(0) that takes over the torque holding the arm.

A controller switched on with d(0) = 0 (the patent's start) outputs no
torque in its first period, so the arm sags under gravity until the bias has
learnt it back: on the shipped arm some 40 ms of torque rates above
1,000 N m/s. Seeding the rows' bias integrals so that J_y^T d(0) equals the
torque that was holding the arm (a bumpless transfer, the way a drive hands
over from its brake or from the previous controller) removes that transient;
the adaptation then learns only what the holding torque got wrong (a payload,
a model error). This runs once, at initialization: the control step itself
stays model-free.
"""

from __future__ import annotations

import numpy as np

from oac_drake.core.activation_zone import constraint_weights, displaced_shares
from oac_drake.core.jacobians import point_jacobians
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.adaptive_orientation import angular_jacobian
from oac_drake.systems.arm_gains import chain_gravity

#: A posture row weighed less than this in the first step gets no bias: its
#: share would be scaled up by 1 / weight and come back that large when the
#: pair leaves. At this bound the scale is at most 10, and what a lighter row
#: leaves out is at most a tenth of its share.
MIN_SEEDED_WEIGHT = 0.1

#: The choices of ``AdaptiveControllerConfig.start_torque`` besides n numbers.
START_TORQUES = ("gravity", "zero")


def check_start_torque(value, n: int) -> np.ndarray | str:
    """``value`` as "gravity", "zero", or n finite torques (chain order).

    Raises:
        InvalidInputError: anything else.
    """
    if isinstance(value, str):
        if value not in START_TORQUES:
            raise InvalidInputError(
                f"start_torque must be one of {START_TORQUES} or {n} joint torques; got {value!r}"
            )
        return value
    try:
        torque = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        torque = np.empty(0)
    if torque.shape != (n,) or not np.isfinite(torque).all():
        raise InvalidInputError(
            f"start_torque must be one of {START_TORQUES} or {n} finite joint torques "
            f"[N m] in chain order; got {value!r}"
        )
    return torque


def gravity_holding_torque(arm: ArmKinematics, q: np.ndarray) -> np.ndarray:
    """The joint torques (chain order) that hold ``arm`` at rest at ``q`` (chain order)."""
    return -chain_gravity(arm, arm.plant.CreateDefaultContext(), q)


def start_posture_weights(
    active, r: int, zone: float, chain_points: np.ndarray, lead: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """(r,) the weights of the posture rows in the first step, given its rows ``active``.

    As in the step: each pair kept (at most r) displaces a posture row from
    the last one up, which keeps 1 minus the pair's zone weight in decreasing
    order (:mod:`~oac_drake.core.activation_zone`), or nothing with no zone.
    The pairs' own rows start with fresh integrals and no error, so they add
    no bias. A weight below :data:`MIN_SEEDED_WEIGHT` counts as 0. Rows that
    are not finite displace nothing: the step refuses them.
    """
    weights = np.ones(r)
    c = min(len(active.error), r)
    if c == 0:
        return weights
    shares = np.ones(c)
    if zone > 0.0:
        shares = displaced_shares(constraint_weights(active, c, chain_points, zone, lead))
    if np.isfinite(shares).all():
        weights[r - 1 - np.arange(c)] = 1.0 - shares
    return np.where(weights < MIN_SEEDED_WEIGHT, 0.0, weights)


def start_bias_integrals(
    arm: ArmKinematics,
    q: np.ndarray,
    torque: np.ndarray,
    posture_jacobian: np.ndarray,
    table: np.ndarray,
    m: int,
    active=None,
    zone: float = 0.0,
    lead: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """The bias integrals of the m + r rows of Y that put J_y^T W d(0) = ``torque`` at ``q``.

    The rows are the task rows, then the posture rows with their weights W in
    the first step, which the pairs in ``active`` (an ActiveConstraints, None:
    no pair) displace (:func:`start_posture_weights`).
    A row whose bias does not adapt (k1 = 0) keeps its d0 and the others take
    up the rest (least squares, so a singular J_y at the start, or a posture
    row fully displaced, still gets the closest bias).

    Args:
        arm: the arm whose chain J_y is taken on.
        q: (n,) the start configuration, chain order.
        torque: (n,) the torque to take over, chain order.
        posture_jacobian: (r, n) the posture rows of J_y.
        table: (rows, 20) the controller's gain table (column 0: d0, 6: k1).
        m: the task dimension.
        active: the first step's rows, or None.
        zone: the controller's activation zone [m].
        lead: its zones' widening by approach speed (T, widest).

    Returns:
        (m + r,) the integrals of the d term, to go in column 0 of the state.
    """
    points, axes = arm.forward.chain_points(q)
    tip = np.array([arm.num_joints - 1])
    rows = [point_jacobians(points[-1:], tip, points[:-1], axes, arm.prismatic)[0]]
    if m == 6:
        rows.append(angular_jacobian(arm, axes))
    if active is not None:
        weights = start_posture_weights(active, posture_jacobian.shape[0], zone, points, lead)
        posture_jacobian = posture_jacobian * weights[:, None]
    jacobian = np.vstack([*rows, posture_jacobian])
    used = len(jacobian)
    d0, k1 = table[:used, 0], table[:used, 6]
    adaptive = k1 > 0.0
    integrals = np.zeros(used)
    if not adaptive.any():
        return integrals
    residual = torque - jacobian.T @ d0
    solution = np.linalg.lstsq(jacobian[adaptive].T, residual, rcond=None)[0]
    integrals[adaptive] = solution / k1[adaptive]
    return integrals
