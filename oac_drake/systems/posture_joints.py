"""Which joints hold the adaptive controller's posture rows, by joint count and by the arm."""

from __future__ import annotations

import itertools
import math

import numpy as np

from oac_drake.model.arm import ArmKinematics, is_shipped_arm
from oac_drake.systems.arm_gains import sample_arm

#: A default set of posture joints is kept while its score reaches this
#: share of the best set's; below it the best set replaces it.
KEEP_DEFAULT_SHARE = 0.5
#: A sample whose whole task Jacobian has a smallest singular value below this
#: share of its largest is singular for every choice, and is left out.
SINGULAR = 1e-6
#: Past this many candidate sets the search is skipped and the default kept.
MAX_CANDIDATE_SETS = 5000


def default_posture_joints(n: int, m: int) -> tuple[int, ...]:
    """Redundant-row joints, highest priority first, for an n-joint arm.

    For the 7-joint arm with m = 3: wrist roll, wrist yaw, wrist pitch, then
    the upper-arm rotation (joint 3). The upper-arm rotation drives the
    elbow's self-motion, the redundancy obstacles need most, so it is the
    first to give its row to a constraint. With m = 6 only joint 3 remains.
    Other joint counts: distal joints first, proximal ones displaced first.
    :func:`arm_posture_joints` checks this choice against an arm.
    """
    r = n - m
    if n == 7:
        order = (6, 4, 5, 2) if m == 3 else (2,)
        return order[-r:] if r <= len(order) else order
    return tuple(range(n - 1, n - 1 - r, -1))


def arm_posture_joints(arm: ArmKinematics, m: int, samples=None) -> tuple[int, ...]:
    """:func:`default_posture_joints` for ``arm``, unless they leave the task a singular chain.

    The task rows move what the posture rows leave: J_y = [J_e; posture rows]
    is singular exactly where the task's m columns of J_e (the joints without
    a posture row) are, and a self-motion along its null space then has no
    row to hold it. On a chain of alternating z and y axes the distal default
    leaves a spherical shoulder (z-y-z) for the position, singular whenever
    its middle joint is straight. The candidates are scored by the smallest
    singular value of the task columns over that of the whole J_e (no choice
    does better than 1), the median over the arm's samples (its home and
    perturbations, :func:`~oac_drake.systems.arm_gains.sample_arm`; poses
    singular for every choice left out); the default is kept while it
    scores at least :data:`KEEP_DEFAULT_SHARE` of the best, else the best
    set is taken, distal joints first. The shipped arm keeps its tuned
    default. ``samples`` are the arm's (``sample_arm``), taken if None.
    """
    n = arm.num_joints
    default = default_posture_joints(n, m)
    if is_shipped_arm(arm) or math.comb(n, m) > MAX_CANDIDATE_SETS:
        return default
    jacobians, full = [], []
    for sample in samples or sample_arm(arm):
        J = _task_jacobian(arm, sample.q, sample.task_jacobian, m)
        values = np.linalg.svd(J, compute_uv=False)
        if values[-1] > SINGULAR * values[0]:  # a pose singular for every choice says nothing
            jacobians.append(J)
            full.append(values[-1])
    if not jacobians:
        return default

    def score(task_joints) -> float:
        columns = list(task_joints)
        shares = [
            np.linalg.svd(J[:, columns], compute_uv=False)[-1] / best
            for J, best in zip(jacobians, full)
        ]
        return float(np.median(shares))

    every = range(n)
    scores = {task: score(task) for task in itertools.combinations(every, m)}
    best = max(scores, key=scores.__getitem__)  # the first of equals, as combinations order them
    if score(j for j in every if j not in default) >= KEEP_DEFAULT_SHARE * scores[best]:
        return default
    return tuple(j for j in reversed(every) if j not in best)


def _task_jacobian(arm: ArmKinematics, q: np.ndarray, position: np.ndarray, m: int) -> np.ndarray:
    """(m, n) the task's Jacobian at q: the tip's position, and for m = 6 its rotation."""
    if m == 3:
        return position
    axes = arm.forward.chain_points(q)[1]
    rotation = np.where(arm.prismatic[:, None], 0.0, axes).T
    return np.vstack([position, rotation])
