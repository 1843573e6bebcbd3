"""Operational-space control with FIRST repulsion (Khatib, 1986): the numpy parts.

O. Khatib, "Real-time obstacle avoidance for manipulators and mobile robots",
IJRR 5(1), 1986. With the joint-space model M(q) qdd + h(q, qdot) = T, the end
effector's position task x = f(q), its Jacobian J (m x n) and M^-1:

    Lambda = (J M^-1 J^T)^-1                   task-space inertia
    J_bar  = M^-1 J^T Lambda                   dynamically consistent inverse
    N^T    = I - J^T J_bar^T                   null-space torque projector
    F      = Lambda (a* - Jdot qdot)           a* = xdd_d + K_v (xd_d - xd) + K_p (x_d - x)
    T      = J^T F + N^T T_null + h            (J^T Lambda J M^-1 h + N^T h = h:
                                                the op-space mu + p and their null-space part)

The FIRST (Force Inducing an Artificial Repulsion from the Surface) potential
of a critical point at distance rho from the obstacle's surface, with
influence distance rho_0 and gain eta, is

    U(rho) = eta / 2 (1 / rho - 1 / rho_0)^2    for rho <= rho_0, 0 beyond,
    f(rho) = -dU/drho = eta (1 / rho - 1 / rho_0) / rho^2,

a force along drho/dx = u, the unit normal from the obstacle to the point.
Here rho is the row's g = d_c - r_o of the obstacle constraint system (eq. 15
in docs/method.md): the distance is measured from the SOI boundary, the level
the other controllers keep out of. f is an acceleration [m/s^2]; it reaches the
joints through the point's own operational-space inertia along u,

    T_o = j^T lambda f,   j = u^T J_x,c (the row's J_c, eqs. 23-24),
    lambda = 1 / (j M^-1 j^T),

so that, alone, it accelerates the point along u by exactly f. The inertia
along u is a scalar, defined wherever j != 0, unlike the 3 x 3 inertia of a
point on the first links, whose Jacobian has rank 2 or less; lambda is capped
(a point near an axis has an inertia along u without bound). Below
``min_distance`` f continues as its tangent there (a bounded stiffness, and a
force that still grows with the depth inside the SOI), and an optional damping
of the approach speed, faded in across the influence distance, is added to it.
docs/khatib.md has the design and the tuning.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.errors import InvalidInputError


class FirstParameters(NamedTuple):
    """Shape of the FIRST repulsion.

    Attributes:
        influence_distance: rho_0 [m]; rows with rho >= rho_0 feel nothing.
        gain: eta [m^4/s^2]: f = eta (1/rho - 1/rho_0) / rho^2 [m/s^2].
        min_distance: rho_min [m]: below it f continues as its tangent.
        approach_damping: k_d [1/s]: an approaching row (rho_dot < 0) also
            gets k_d (-rho_dot) (1 - rho / rho_0) [m/s^2].
    """

    influence_distance: float = 0.08
    gain: float = 1.0e-5
    min_distance: float = 0.0074
    approach_damping: float = 20.0


def check_first(parameters: FirstParameters) -> None:
    """Refuses a repulsion shape the functions below cannot use.

    Raises:
        InvalidInputError: naming the setting, what it must be and its value.
    """
    rho_0, eta, rho_min, k_d = parameters
    if not (np.isfinite(rho_0) and rho_0 > 0):
        raise InvalidInputError(f"influence_distance must be a finite number > 0 [m]; got {rho_0}")
    if not (np.isfinite(rho_min) and 0 < rho_min < rho_0):
        raise InvalidInputError(
            f"min_distance must be in (0, influence_distance = {rho_0}) [m]; got {rho_min}"
        )
    if not (np.isfinite(eta) and eta >= 0):
        raise InvalidInputError(f"repulsion gain must be a finite number >= 0; got {eta}")
    if not (np.isfinite(k_d) and k_d >= 0):
        raise InvalidInputError(f"approach_damping must be a finite number >= 0; got {k_d}")


def stable_min_distance(gain: float, influence_distance: float, period: float) -> float:
    """The rho_min at which the FIRST force's stiffness is (0.1 / period)^2.

    -df/drho < 3 eta / rho^4, so at rho_min = (3 eta (period / 0.1)^2)^(1/4)
    and above, a row's repulsion alone is a spring of natural frequency at
    most 0.1 / period: ten times slower than the control period's own limit,
    so the sampled loop (one period of delay) stays well damped. Below
    rho_min the tangent keeps that stiffness. At most half of rho_0.

    Args:
        gain: eta [m^4/s^2].
        influence_distance: rho_0 [m].
        period: the control period [s].

    Returns:
        rho_min [m].
    """
    return min((3.0 * gain * (period / 0.1) ** 2) ** 0.25, 0.5 * influence_distance)


def _first_parts(rho: np.ndarray, parameters: FirstParameters):
    """(f, U) of the FIRST potential, continued below rho_min as its tangent force."""
    rho_0, eta, rho_min = parameters.influence_distance, parameters.gain, parameters.min_distance
    clipped = np.minimum(np.maximum(rho, rho_min), rho_0)
    inverse = 1.0 / clipped
    excess = inverse - 1.0 / rho_0
    force = eta * excess * inverse * inverse
    potential = 0.5 * eta * excess * excess
    # Below rho_min: f grows linearly with the depth delta at the slope it has at
    # rho_min (-df/drho = eta (3/rho^4 - 2/(rho_0 rho^3)) > 0 there).
    depth = np.maximum(rho_min - rho, 0.0)
    slope = eta * (3.0 / rho_min**4 - 2.0 / (rho_0 * rho_min**3))
    return force + slope * depth, potential + force * depth + 0.5 * slope * depth * depth


def first_potential(rho: np.ndarray, parameters: FirstParameters) -> np.ndarray:
    """U(rho) = eta/2 (1/rho - 1/rho_0)^2 inside the influence distance, 0 beyond.

    Below ``min_distance`` U continues as the integral of the tangent force of
    :func:`first_repulsion` (quadratic in the depth below rho_min).

    Args:
        rho: (c,) distances from the SOI boundary [m] (g; negative inside).
        parameters: the repulsion's shape.

    Returns:
        (c,) the potential per unit inertia [m^2/s^2].
    """
    return _first_parts(np.asarray(rho, float), parameters)[1]


def first_repulsion(
    rho: np.ndarray, rho_dot: np.ndarray, parameters: FirstParameters
) -> np.ndarray:
    """The repulsive acceleration of each row along its normal [m/s^2].

    f = eta (1/rho - 1/rho_0) / rho^2 (= -dU/drho) for rho_min <= rho < rho_0;
    below rho_min (and inside the SOI, rho < 0) its tangent there, so that f
    keeps growing with the depth at a bounded stiffness; plus
    k_d max(-rho_dot, 0) (1 - rho/rho_0). Zero from rho_0 on, non-increasing
    in rho, finite for any finite rho.

    Args:
        rho: (c,) distances from the SOI boundary [m] (g; negative inside).
        rho_dot: (c,) their rates [m/s].
        parameters: the repulsion's shape.

    Returns:
        (c,) f >= 0.
    """
    force = _first_parts(rho, parameters)[0]
    if parameters.approach_damping > 0.0:
        fade = np.clip(1.0 - rho / parameters.influence_distance, 0.0, 1.0)
        force = force + parameters.approach_damping * np.maximum(-rho_dot, 0.0) * fade
    return force


def row_inertias(rows: np.ndarray, mass_inverse: np.ndarray, max_inertia: float) -> np.ndarray:
    """lambda_i = 1 / (j_i M^-1 j_i^T): each row point's inertia along its normal [kg].

    A point the joints can hardly move along its normal (near an axis, or on
    the base link, j -> 0) has an inertia without bound; it is capped at
    ``max_inertia``, so its torque j^T lambda f goes to zero with j, smoothly.

    Args:
        rows: (c, n) the rows j_i = u_i^T J_x,c,i.
        mass_inverse: (n, n) M^-1.
        max_inertia: the cap of lambda [kg], > 0.

    Returns:
        (c,) lambda_i, each in (0, max_inertia].
    """
    mobility = np.einsum("ij,jk,ik->i", rows, mass_inverse, rows)
    return 1.0 / np.maximum(mobility, 1.0 / max_inertia)


def repulsion_torques(rows: np.ndarray, inertias: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """T_o = sum_i j_i^T lambda_i f_i, the joint torques of the rows' repulsions [N m].

    Args:
        rows: (c, n) the rows j_i.
        inertias: (c,) lambda_i.
        forces: (c,) f_i [m/s^2].

    Returns:
        (n,) the torques.
    """
    return (inertias * forces) @ rows


def task_space_inertia(
    jacobian: np.ndarray, mass_inverse: np.ndarray, conditioning: float
) -> np.ndarray:
    """Lambda = (J M^-1 J^T)^-1, bounded near singularities.

    The eigenvalues of J M^-1 J^T below ``conditioning`` times its largest
    are raised to that value before inverting, so Lambda stays bounded where
    J loses rank (the arm stretched out) and is exact elsewhere.

    Args:
        jacobian: (m, n) J.
        mass_inverse: (n, n) M^-1.
        conditioning: the smallest ratio of eigenvalues kept, in (0, 1).

    Returns:
        (m, m) Lambda, symmetric positive-definite [kg].
    """
    mobility = jacobian @ mass_inverse @ jacobian.T
    values, vectors = np.linalg.eigh(0.5 * (mobility + mobility.T))
    values = np.maximum(values, conditioning * values[-1])
    return (vectors / values) @ vectors.T


def null_space_torque_projector(
    jacobian: np.ndarray, mass_inverse: np.ndarray, inertia: np.ndarray
) -> np.ndarray:
    """N^T = I - J^T J_bar^T with J_bar = M^-1 J^T Lambda, the dynamically consistent one.

    A torque N^T T_null causes no end-effector acceleration: J M^-1 N^T = 0
    (exactly when ``inertia`` is the exact Lambda).

    Args:
        jacobian: (m, n) J.
        mass_inverse: (n, n) M^-1.
        inertia: (m, m) Lambda.

    Returns:
        (n, n) N^T.
    """
    n = jacobian.shape[1]
    j_bar_t = inertia @ jacobian @ mass_inverse  # J_bar^T (M^-1 is symmetric)
    return np.eye(n) - jacobian.T @ j_bar_t


def operational_space_torque(
    jacobian: np.ndarray,
    inertia: np.ndarray,
    projector_t: np.ndarray,
    acceleration: np.ndarray,
    jdot_v: np.ndarray,
    null_torque: np.ndarray,
    bias: np.ndarray,
) -> np.ndarray:
    """T = J^T Lambda (a* - Jdot qdot) + N^T T_null + h.

    Args:
        jacobian: (m, n) J.
        inertia: (m, m) Lambda.
        projector_t: (n, n) N^T.
        acceleration: (m,) the commanded task acceleration a* [m/s^2].
        jdot_v: (m,) Jdot qdot [m/s^2].
        null_torque: (n,) T_null [N m].
        bias: (n,) h = C qdot - tau_g (+ joint damping) [N m].

    Returns:
        (n,) the joint torques [N m].
    """
    force = inertia @ (acceleration - jdot_v)
    return jacobian.T @ force + projector_t @ null_torque + bias
