"""The adaptive controller's posture-row gains, derived from the arm's self-motion.

A posture row drives one self-motion of the arm (the task held), whose
inertia and gravity stiffness change with the pose far more than a joint's
own: near home they can be a fifth of what they are where the arm works. So
the recipe (docs/robots.md, "Gains derived from the arm") takes the worst of
each quantity over the home samples and over the working samples, poses
spread about home as far as a task takes the arm.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.model.arm import ArmKinematics
from oac_drake.systems.arm_gains import (
    POSTURE_ERROR_AT_LIMIT,
    ArmSample,
    rotation_jacobian,
    sample_arm,
)

#: The working samples: how many, their spread about home [rad or m] and
#: the seed that draws them (docs/robots.md).
WORKING_SAMPLES = 24
WORKING_SPREAD = 1.0
WORKING_SEED = 1
#: Samples where the configuration Jacobian J_y is this ill-conditioned are
#: skipped: near a singularity n = J_y^{-1} e_i, and the self-motion inertia
#: and gravity stiffness it gives, grow as the condition number squared,
#: and a row designed for them is too stiff everywhere else (at 100 the
#: Panda's rows asked 17 times their effort at the design error). The
#: registry arms' home samples are below 11.
MAX_CONDITION = 30.0
#: Bandwidth every posture row gets on its self-motion [rad/s].
POSTURE_BANDWIDTH = 10.0
#: Floor of a posture row's stiffness [N m/rad], which light rows take.
POSTURE_KP_FLOOR = 4.0


class PostureGains(NamedTuple):
    """Initial gains of the adaptive controller's posture rows, one per row.

    Attributes:
        kp0, kv0: initial stiffness and damping.
        k_bias: adaptation rate of the row's bias d.
    """

    kp0: tuple[float, ...]
    kv0: tuple[float, ...]
    k_bias: tuple[float, ...]


def working_samples(arm: ArmKinematics) -> list[ArmSample]:
    """:data:`WORKING_SAMPLES` poses within +-:data:`WORKING_SPREAD` of home, within the limits."""
    return sample_arm(arm, WORKING_SAMPLES + 1, WORKING_SPREAD, WORKING_SEED)[1:]


def derived_posture_gains(
    arm: ArmKinematics,
    joints,
    task_dimension: int,
    period: float,
    k_bias: float,
    wv: float,
    samples: list[ArmSample] | None = None,
    working: list[ArmSample] | None = None,
) -> PostureGains:
    """Posture-row gains that keep every row's self-motion stable (docs/robots.md).

    With the task rows holding the tip, posture row i drives the self-motion
    n_i, the row's column of J_y^{-1}, whose inertia is I = n^T M n (not the
    joint's own M_jj) and on which gravity acts as the stiffness
    G = max(0, n^T G n). Linearized, the row is a PID on that motion with
    P = kp0 + k wv, I = k, D = kv0, stable (Routh-Hurwitz) when
    kv0 (P - G) > k I. Over the samples and the working samples (the worst
    of each; M_jj the least), the row gets

    - kp0 = max(floor, 2 G + w^2 I_d), w = :data:`POSTURE_BANDWIDTH`: gravity
      beaten twice over, and a bandwidth of its own on I_d = min(I, M_jj /
      (2 w period)), the heaviest self-motion that critical damping can
      reach within the discrete bound on kv0 below; capped where
      kp0 * :data:`~oac_drake.systems.arm_gains.POSTURE_ERROR_AT_LIMIT` would
      exceed the effort the joint has left after gravity (never below
      1.5 G + floor);
    - kv0 = 2 sqrt((kp0 + k wv - G) I_d): critical damping on the self-motion,
      at most M_jj / period, half the discrete bound 2 M_jj / period of the
      joint's own inertia (the fastest mode a 1-step loop sees); then kp0 at
      most kv0 / period, which keeps the held PD on M_jj stable as the task
      rows' cap does;
    - the bias rate k, lowered to half the Routh bound
      kv0 (kp0 - G) / (I - kv0 wv) where that bound is below it.

    Args:
        arm: the arm.
        joints: chain indices of the posture joints, row order.
        task_dimension: m, 3 or 6.
        period: the control period [s].
        k_bias: the bias adaptation rate of the posture rows.
        wv: their rate weight W_v.
        samples: :func:`~oac_drake.systems.arm_gains.sample_arm` of the arm,
            computed if None.
        working: :func:`working_samples` of the arm, computed if None.
    """
    joints = np.asarray(joints, dtype=int)
    samples = samples or sample_arm(arm)
    every = [*samples, *(working if working is not None else working_samples(arm))]
    n, m, r = arm.num_joints, task_dimension, joints.size
    inertia, stiffness = np.zeros(r), np.zeros(r)
    own = np.min([np.diag(sample.mass)[joints] for sample in every], axis=0)
    gravity = np.max([np.abs(sample.gravity[joints]) for sample in every], axis=0)
    regular = 0
    for sample in every:
        jacobian = np.zeros((n, n))
        jacobian[:3] = sample.task_jacobian
        if m == 6:
            jacobian[3:6] = rotation_jacobian(arm, sample.q)
        jacobian[m + np.arange(r), joints] = 1.0
        if np.linalg.cond(jacobian) > MAX_CONDITION:
            continue
        regular += 1
        motions = np.linalg.inv(jacobian)[:, m:]
        inertia = np.maximum(inertia, np.einsum("ir,ij,jr->r", motions, sample.mass, motions))
        stiffness = np.maximum(
            stiffness, np.einsum("ir,ij,jr->r", motions, sample.gravity_stiffness, motions)
        )
    if not regular:  # every sample singular: the joints' own inertia
        inertia = own
    # The heaviest self-motion that w and critical damping, kv0 = 2 w I, leave
    # within kv0 <= M_jj / period; the Routh bound below still sees the heaviest.
    design = np.minimum(inertia, own / (2.0 * POSTURE_BANDWIDTH * period))
    kp0 = np.maximum(POSTURE_KP_FLOOR, 2.0 * stiffness + POSTURE_BANDWIDTH**2 * design)
    effort = arm.effort_limits()[joints]
    effort_cap = np.maximum(
        (effort - gravity) / POSTURE_ERROR_AT_LIMIT, 1.5 * stiffness + POSTURE_KP_FLOOR
    )
    kp0 = np.minimum(kp0, effort_cap)
    kv0 = 2.0 * np.sqrt(np.maximum(kp0 + k_bias * wv - stiffness, 0.0) * design)
    kv0 = np.minimum(kv0, own / period)
    kp0 = np.minimum(kp0, kv0 / period)
    excess = inertia - kv0 * wv
    routh = np.where(excess > 0.0, kv0 * (kp0 - stiffness) / np.maximum(excess, 1e-12), np.inf)
    k = np.clip(0.5 * routh, 0.0, k_bias)
    return PostureGains(
        tuple(float(v) for v in kp0), tuple(float(v) for v in kv0), tuple(float(v) for v in k)
    )
