"""Panda forward kinematics from Franka's modified (Craig) DH parameters, vectorised in numpy.

Every function takes joint angles ``q`` of shape ``(7,)`` or ``(N, 7)`` (any leading batch
shape works) and returns homogeneous transforms with the same leading shape. All frames are
expressed in the base frame, i.e. the frame of body ``link0``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from demobridge_env.robot.panda_constants import (
    DH_A,
    DH_ALPHA,
    DH_D,
    FLANGE_TO_TCP_M,
    HAND_YAW_RAD,
    NUM_JOINTS,
)

NUM_DH_FRAMES = len(DH_A)  # link1..link7 and the flange


def _rot_z_trans_z(angle_rad: float, dz_m: float) -> NDArray[np.float64]:
    T = np.eye(4)
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    T[:2, :2] = [[c, -s], [s, c]]
    T[2, 3] = dz_m
    return T


# The TCP in the flange frame: the hand's yaw about the flange z-axis, then along the approach.
T_FLANGE_TCP = _rot_z_trans_z(HAND_YAW_RAD, FLANGE_TO_TCP_M)


def _as_joint_array(q: ArrayLike) -> NDArray[np.float64]:
    q_arr = np.asarray(q, dtype=np.float64)
    if q_arr.ndim == 0 or q_arr.shape[-1] != NUM_JOINTS:
        raise ValueError(f"q must have shape (..., {NUM_JOINTS}), got {q_arr.shape}")
    return q_arr


def dh_row_transforms(q: ArrayLike) -> NDArray[np.float64]:
    """Each frame relative to the one before: ``T_{i-1,i}``, shape ``(..., 8, 4, 4)``.

    Row i is ``RotX(alpha_{i-1}) * TransX(a_{i-1}) * RotZ(theta_i) * TransZ(d_i)``; the last
    row (the flange) has no joint, so its theta is zero.
    """
    q_arr = _as_joint_array(q)
    batch = q_arr.shape[:-1]
    theta = np.concatenate([q_arr, np.zeros((*batch, 1))], axis=-1)  # (..., 8)
    ct, st = np.cos(theta), np.sin(theta)
    ca = np.broadcast_to(np.cos(DH_ALPHA), theta.shape)
    sa = np.broadcast_to(np.sin(DH_ALPHA), theta.shape)
    a = np.broadcast_to(DH_A, theta.shape)
    d = np.broadcast_to(DH_D, theta.shape)

    T = np.zeros((*theta.shape, 4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st
    T[..., 0, 3] = a
    T[..., 1, 0] = st * ca
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -sa
    T[..., 1, 3] = -sa * d
    T[..., 2, 0] = st * sa
    T[..., 2, 1] = ct * sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = ca * d
    T[..., 3, 3] = 1.0
    return T


def dh_link_frames(q: ArrayLike) -> NDArray[np.float64]:
    """``T_base_link1`` .. ``T_base_link7`` then ``T_base_flange``, shape ``(..., 8, 4, 4)``."""
    T_rows = dh_row_transforms(q)  # (..., 8, 4, 4)
    frames = np.empty_like(T_rows)
    frames[..., 0, :, :] = T_rows[..., 0, :, :]
    for i in range(1, NUM_DH_FRAMES):
        frames[..., i, :, :] = frames[..., i - 1, :, :] @ T_rows[..., i, :, :]
    return frames


def flange_pose(q: ArrayLike) -> NDArray[np.float64]:
    """``T_base_flange``, shape ``(..., 4, 4)``."""
    return dh_link_frames(q)[..., -1, :, :]


def tcp_transform(q: ArrayLike) -> NDArray[np.float64]:
    """``T_base_tcp``, shape ``(..., 4, 4)``: the flange, then ``T_FLANGE_TCP``.

    ``T_FLANGE_TCP = RotZ(HAND_YAW_RAD) * TransZ(FLANGE_TO_TCP_M)``.
    The TCP's z-axis is the approach direction and the fingers close along its y-axis.
    """
    return flange_pose(q) @ T_FLANGE_TCP
