"""SE(3) poses: position in metres and unit quaternion in MuJoCo's (w, x, y, z) order."""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

QUAT_UNIT_TOL = 1e-3


def _as_vec(values: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have {size} elements, got shape {np.shape(values)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Pose:
    """A rigid transform. Name instances after their frames: ``T_world_ee``, ``T_ee_object``."""

    position: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    quat_wxyz: NDArray[np.float64] = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))

    def __post_init__(self) -> None:
        pos = _as_vec(self.position, 3, "position")
        quat = _as_vec(self.quat_wxyz, 4, "quat_wxyz")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > QUAT_UNIT_TOL:
            raise ValueError(f"quat_wxyz must be a unit quaternion, got norm {norm:.6f}")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "quat_wxyz", quat / norm)

    @classmethod
    def from_array(cls, pose7: ArrayLike) -> Pose:
        """From a 7-vector ``(x, y, z, qw, qx, qy, qz)``."""
        arr = _as_vec(pose7, 7, "pose")
        return cls(arr[:3], arr[3:])

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> Pose:
        mat = np.asarray(T, dtype=np.float64)
        if mat.shape != (4, 4):
            raise ValueError(f"homogeneous transform must be 4x4, got {mat.shape}")
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat[:3, :3]).reshape(-1))
        return cls(mat[:3, 3], quat)

    def as_array(self) -> NDArray[np.float64]:
        return np.concatenate([self.position, self.quat_wxyz])

    def rotation_matrix(self) -> NDArray[np.float64]:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.quat_wxyz)
        return mat.reshape(3, 3)

    def as_matrix(self) -> NDArray[np.float64]:
        T = np.eye(4)
        T[:3, :3] = self.rotation_matrix()
        T[:3, 3] = self.position
        return T

    def __matmul__(self, other: Pose) -> Pose:
        """Compose: ``T_a_c = T_a_b @ T_b_c``."""
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, self.quat_wxyz, other.quat_wxyz)
        return Pose(self.position + self.rotation_matrix() @ other.position, quat)

    def inverse(self) -> Pose:
        quat = np.zeros(4)
        mujoco.mju_negQuat(quat, self.quat_wxyz)
        R_T = self.rotation_matrix().T
        return Pose(-R_T @ self.position, quat)

    def interpolate(self, other: Pose, s: float) -> Pose:
        """Linear in position, spherical-linear in rotation; ``s = 0`` is self, 1 is other."""
        qa, qb = self.quat_wxyz, other.quat_wxyz
        if qa @ qb < 0:
            qb = -qb
        angle = float(np.arccos(np.clip(qa @ qb, -1.0, 1.0)))
        if angle < 1e-9:
            quat = qa.copy()
        else:
            quat = (np.sin((1 - s) * angle) * qa + np.sin(s * angle) * qb) / np.sin(angle)
        return Pose(self.position + s * (other.position - self.position), quat)

    def transform_points(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map ``(N, 3)`` points from this pose's child frame to its parent frame."""
        pts = np.asarray(points, dtype=np.float64)
        return pts @ self.rotation_matrix().T + self.position


def quat_mul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton products of ``(..., 4)`` wxyz quaternions."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )
