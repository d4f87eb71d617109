"""Per-frame rigid transforms of world frame tracks, and blending between two transforms.

A track of transforms is a pair ``(quat (T, 4) wxyz, trans (T, 3))``: frame ``f`` maps a
world point ``x`` to ``R(quat[f]) x + trans[f]``. Every operation works on NaN rows too (a
tracking gap stays a gap), which ``Pose`` would refuse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose, quat_mul
from retarget.planner import quat_to_matrix

IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Rigid:
    """One transform ``x -> R(quat) x + trans`` (world to world)."""

    quat: NDArray[np.float64]  # (4,) wxyz
    trans: NDArray[np.float64]  # (3,)

    @classmethod
    def identity(cls) -> Rigid:
        return cls(IDENTITY_QUAT.copy(), np.zeros(3))

    @classmethod
    def between(cls, T_world_old: Pose, T_world_new: Pose) -> Rigid:
        """The transform taking a body at ``T_world_old`` to ``T_world_new``."""
        T = T_world_new @ T_world_old.inverse()
        return cls(T.quat_wxyz, T.position)

    def apply_pose(self, pose: Pose) -> Pose:
        return Pose(self.trans, self.quat) @ pose


@dataclass(frozen=True)
class RigidTrack:
    quat: NDArray[np.float64]  # (T, 4)
    trans: NDArray[np.float64]  # (T, 3)

    @classmethod
    def constant(cls, rigid: Rigid, n: int) -> RigidTrack:
        return cls(np.tile(rigid.quat, (n, 1)), np.tile(rigid.trans, (n, 1)))

    def apply_points(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """``points (T, 3)`` or ``(T, K, 3)``, frame by frame."""
        R = quat_to_matrix(self.quat)
        if points.ndim == 2:
            return np.einsum("fij,fj->fi", R, points) + self.trans
        return np.einsum("fij,fkj->fki", R, points) + self.trans[:, None, :]

    def apply_poses(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """``poses (T, 7)`` (position + wxyz), frame by frame."""
        out = np.empty_like(poses)
        out[:, :3] = self.apply_points(poses[:, :3])
        out[:, 3:] = quat_mul(self.quat, poses[:, 3:])
        return out


def slerp(a: NDArray[np.float64], b: NDArray[np.float64], w: NDArray[np.float64]
          ) -> NDArray[np.float64]:  # fmt: skip
    """Spherical interpolation from quaternion ``a (4,)`` to ``b (4,)`` at weights ``w (N,)``."""
    b = -b if a @ b < 0 else b
    angle = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
    w = np.asarray(w, dtype=np.float64)[:, None]
    if angle < 1e-9:
        return np.tile(a, (len(w), 1))
    return np.asarray((np.sin((1 - w) * angle) * a + np.sin(w * angle) * b) / np.sin(angle))


def blend(
    A: Rigid, B: Rigid, w: NDArray[np.float64], pivots: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Transforms part way from ``A`` (``w = 0``) to ``B`` (``w = 1``), one per weight.

    Each turns by the slerp of the two rotations about its pivot ``(N, 3)`` and moves that
    pivot along the straight line between where ``A`` and where ``B`` put it, so a body near
    its pivot turns in place instead of swinging about the world origin."""
    quat = slerp(A.quat, B.quat, w)
    R = quat_to_matrix(quat)
    RA, RB = quat_to_matrix(A.quat), quat_to_matrix(B.quat)
    target = (1 - w[:, None]) * (pivots @ RA.T + A.trans) + w[:, None] * (pivots @ RB.T + B.trans)
    return quat, target - np.einsum("fij,fj->fi", R, pivots)


def smoothstep(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 to 1 with zero slope at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s * s * (3.0 - 2.0 * s))
