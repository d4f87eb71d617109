"""Small SE(3) helpers on batches of homogeneous transforms and pose rows."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def quat_to_matrix(quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 4)`` unit quaternions (w, x, y, z) to ``(..., 3, 3)`` rotation matrices."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def poses_to_matrices(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(N, 7)`` rows of position + wxyz quaternion to ``(N, 4, 4)``."""
    T = np.zeros((len(poses), 4, 4))
    T[:, :3, :3] = quat_to_matrix(poses[:, 3:])
    T[:, :3, 3] = poses[:, :3]
    T[:, 3, 3] = 1.0
    return T


def rotation_log(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors of ``(..., 3, 3)`` rotation matrices (axis times angle)."""
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    sin = np.sin(angle)
    small = sin < 1e-6
    scale = np.where(small, 0.5, angle / (2 * np.where(small, 1.0, sin)))
    out = vee * scale[..., None]
    # Near pi the vee part vanishes: recover the axis from the symmetric part.
    near_pi = small & (angle > np.pi / 2)
    if np.any(near_pi):
        Rp = R[near_pi]
        diag = np.clip((np.diagonal(Rp, axis1=-2, axis2=-1) + 1) / 2, 0.0, None)
        axis = np.sqrt(diag)
        k = np.argmax(axis, axis=-1)
        rows = Rp[np.arange(len(Rp)), k]
        axis = (rows + np.eye(3)[k]) / (2 * np.maximum(axis[np.arange(len(Rp)), k], 1e-9))[:, None]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        out[near_pi] = axis * angle[near_pi][:, None]
    return out


def pose_error(
    T_target: NDArray[np.float64], T_current: NDArray[np.float64]
) -> NDArray[np.float64]:
    """World-frame error ``(..., 6)`` (position; rotation vector) taking current to target."""
    e = np.empty((*T_target.shape[:-2], 6))
    e[..., :3] = T_target[..., :3, 3] - T_current[..., :3, 3]
    e[..., 3:] = rotation_log(T_target[..., :3, :3] @ np.swapaxes(T_current[..., :3, :3], -1, -2))
    return e
