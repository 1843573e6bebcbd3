"""Forward kinematics of a serial chain of revolute and prismatic joints, in numpy.

The per-step path needs only the chain points X_1..X_{n+1} and the world joint
axes (eq. 17 in docs/method.md). Asking a MultibodyPlant for them costs a SetPositions and one
pybind call per body, about twice this module's cost; this computes them from
the chain's constant transforms with a handful of batched array operations.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from oac_drake.core.obstacles import MAX_LINKS
from oac_drake.core.validation import as_array
from oac_drake.errors import InvalidInputError


class SerialChainKinematics:
    """Chain points and world joint axes of a serial chain as functions of q.

    Joint i connects frame F_i (fixed on the previous link) to frame M_i (fixed
    on link i): X_{F_i M_i}(q_i) is a rotation by q_i about ``axes[i]`` for a
    revolute joint, a translation by q_i along it for a prismatic one (the axis
    is the same in F_i and M_i). ``fixed[i]`` is the constant pose of F_i in
    M_{i-1} (in the world for i = 0), so

        X_W M_i = X_W M_{i-1} · fixed[i] · X_{F_i M_i}(q_i).

    The chain point X_i is the origin of M_i and the tip is ``tip`` in M_{n-1}.

    Args:
        fixed: (n, 4, 4) homogeneous transforms.
        axes: (n, 3) unit joint axes in their joint frames.
        prismatic: (n,) True for prismatic joints.
        tip: (3,) the tip's position in M_{n-1}.

    Raises:
        InvalidInputError: for wrong shapes, non-finite entries or axes that are
            not unit vectors.
    """

    def __init__(self, fixed: ArrayLike, axes: ArrayLike, prismatic: ArrayLike, tip: ArrayLike):
        axes = as_array(axes, "joint axes", (None, 3))
        n = axes.shape[0]
        if not 0 < n < MAX_LINKS:
            raise InvalidInputError(f"a chain needs 1 to {MAX_LINKS - 1} joints; got {n}")
        fixed = np.asarray(fixed, dtype=float)
        if fixed.shape != (n, 4, 4) or not np.isfinite(fixed).all():
            raise InvalidInputError(
                f"fixed transforms must be a finite ({n}, 4, 4) array; got shape {fixed.shape}"
            )
        if not np.allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-9):
            raise InvalidInputError(f"joint axes must be unit vectors; got {axes.tolist()}")
        prismatic = np.asarray(prismatic, dtype=bool).reshape(-1)
        if prismatic.shape != (n,):
            raise InvalidInputError(f"prismatic must hold {n} flags; got {prismatic.shape}")
        tip = as_array(tip, "tip position", (3,))
        self.num_joints = n
        self._q_shape = (n,)
        self._prismatic = bool(prismatic.any())
        # Re-express each M_i as M'_i = M_i A_i with A_i e_z = axis_i: the joint
        # then turns about (slides along) z', and the world axis is column 2 of
        # the pose, free. X_{F M}(q) A = A Z(q), with Z a rotation about (a
        # translation along) z, so X_W M'_i = X_W M'_{i-1} fixed'_i Z(q_i) with
        # fixed'_i = A_{i-1}^T fixed_i A_i.
        align = np.zeros((n, 4, 4))
        align[:, :3, :3] = _frames_with_z_along(axes)
        align[:, 3, 3] = 1.0
        unalign = align.transpose(0, 2, 1)
        primed = fixed @ align
        primed[1:] = unalign[:-1] @ primed[1:]
        # fixed' Z(q) is linear in (1, sin q, cos q, q); terms[i, j] is the 4x4
        # coefficient of the j-th.
        terms = np.zeros((n, 4, 4, 4))
        revolute = ~prismatic
        constant, sine, cosine = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
        constant[2, 2] = constant[3, 3] = 1.0
        cosine[0, 0] = cosine[1, 1] = 1.0
        sine[1, 0], sine[0, 1] = 1.0, -1.0
        slide = np.zeros((4, 4))
        slide[2, 3] = 1.0
        terms[revolute, 0] = primed[revolute] @ constant
        terms[revolute, 1] = primed[revolute] @ sine
        terms[revolute, 2] = primed[revolute] @ cosine
        terms[prismatic, 0] = primed[prismatic]
        terms[prismatic, 3] = primed[prismatic] @ slide
        # One more, constant, "joint" carries the tip, so the chain points are
        # the translations of one array of poses.
        tip_term = np.zeros((1, 4, 16))
        tip_term[0, 0] = np.eye(4).ravel()
        tip_term[0, 0, 3:12:4] = align[-1, :3, :3].T @ tip
        self._terms = np.concatenate((terms.reshape(n, 4, 16), tip_term))
        # (1, sin q, cos q, q) per joint; each call fills a copy, so that
        # calls from several threads or contexts never share scratch.
        self._coefficients = np.ones((n + 1, 1, 4))
        self._coefficients.setflags(write=False)
        # Steps of the prefix product (Hillis-Steele): log2(n + 1) batched matmuls.
        self._strides = tuple(1 << s for s in range(int(np.ceil(np.log2(n + 1)))))

    @property
    def terms(self) -> np.ndarray:
        """(n + 1, 4, 16) read-only coefficients of the joint poses, for compiled kernels.

        Joint i's pose in its parent is the sum over j of (1, sin q_i, cos q_i,
        q_i)_j terms[i, j] (a row-major 4x4); the last row is the tip's, constant.
        """
        view = self._terms.view()
        view.setflags(write=False)
        return view

    def poses(self, q: np.ndarray) -> np.ndarray:
        """(n + 1, 4, 4) world poses of the joint frames M'_i at joint values q.

        q is in chain order. Each frame has its z axis along the joint axis;
        the last is the tip's frame (the last joint frame moved to the tip).
        """
        q = np.asarray(q)
        if q.shape != self._q_shape:  # numpy would broadcast a short q silently
            raise InvalidInputError(
                f"q must hold the chain's {self.num_joints} joint values; got shape {q.shape}"
            )
        coefficients = self._coefficients.copy()
        np.sin(q, out=coefficients[:-1, 0, 1])
        np.cos(q, out=coefficients[:-1, 0, 2])
        if self._prismatic:  # the q coefficient multiplies zeros otherwise
            coefficients[:-1, 0, 3] = q
        poses = np.matmul(coefficients, self._terms).reshape(-1, 4, 4)
        for stride in self._strides:
            # numpy sees the overlap of out with the inputs and buffers it.
            np.matmul(poses[:-stride], poses[stride:], out=poses[stride:])
        return poses

    def chain_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chain points X (n+1, 3) and world joint axes (n, 3) at q (chain order).

        Both are views of one array of poses computed for this call.
        """
        poses = self.poses(q)
        return poses[:, :3, 3], poses[:-1, :3, 2]


def _frames_with_z_along(axes: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations whose third column is each unit axis."""
    z = axes
    helper = np.where(np.abs(z[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = helper - np.sum(helper * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack((x, y, z), axis=2)
