"""Default joint-space gains of the controllers, for any arm.

The tables were tuned on the shipped 7-joint arm and serve every 7-joint
chain. Another chain gets gains from its own inertia (the typical diagonal
of its mass matrix, :meth:`ArmKinematics.joint_inertias`): a joint-space PD
of about 10 rad/s, critically damped, on each joint's own inertia, plus the
floor the shipped arm's wrist uses, so that light distal joints are held too.
These are starting points that run safely, not tuning: a user's arm deserves
its own.
"""

from __future__ import annotations

import numpy as np

from oac_drake.model.arm import ArmKinematics

#: Hold after an abort (adaptive) and damped stop (QP), shipped 7-joint arm.
SHIPPED_HOLD_KP = (200.0, 200.0, 100.0, 100.0, 20.0, 20.0, 5.0)
SHIPPED_HOLD_KD = (40.0, 40.0, 20.0, 20.0, 2.0, 2.0, 0.5)
#: Initial posture gains (kp0, kv0) of the adaptive controller, by joint.
SHIPPED_POSTURE = {6: (4.0, 0.4), 4: (20.0, 1.5), 5: (20.0, 1.5), 2: (60.0, 8.0)}

_SHIPPED_JOINTS = len(SHIPPED_HOLD_KP)


def hold_gains(arm: ArmKinematics) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per joint (chain order) of a joint-space hold or stop."""
    if arm.num_joints == _SHIPPED_JOINTS:
        return np.array(SHIPPED_HOLD_KP), np.array(SHIPPED_HOLD_KD)
    inertia = arm.joint_inertias()
    return 100.0 * inertia + 5.0, 20.0 * inertia + 0.5


def posture_gains(arm: ArmKinematics, joints) -> tuple[tuple, tuple]:
    """Initial (kp0, kv0) of the adaptive controller's posture rows, one per joint."""
    if arm.num_joints == _SHIPPED_JOINTS and all(j in SHIPPED_POSTURE for j in joints):
        gains = [SHIPPED_POSTURE[j] for j in joints]
    else:
        inertia = arm.joint_inertias()
        gains = [(100.0 * inertia[j] + 4.0, 10.0 * inertia[j] + 0.4) for j in joints]
    return tuple(float(g[0]) for g in gains), tuple(float(g[1]) for g in gains)
