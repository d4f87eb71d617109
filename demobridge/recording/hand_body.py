"""A rendered human hand for test recordings, posed every frame by its 21 keypoints.

The hand is what a camera sees of a person's hand and forearm: a palm (the convex hull of the
wrist, the thumb's base and the four knuckles, 2.4 cm thick, rigid in the hand frame), one
tapered capsule per finger bone (the MediaPipe skeleton's 15 finger bones, 8-11 mm radius,
thickest at the thumb), a forearm and a sleeve. All of it is mocap geometry: the keypoints of
each frame place it, so any keypoint track (a synthetic demo, a motion-capture file) drives
it. Skin is a low-contrast mottled texture in a skin tone chosen per seed; the geoms sit in
geom group ``HAND_GROUP`` so a renderer can hide them (the occlusion ground truth renders
each frame with and without the hand).

Hand frame (``demobridge_env.demo_import.estimate_wrist_pose``): origin at the wrist, +z to
the middle knuckle, +x from the index to the pinky knuckle, +y = z × x, the palm's normal.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge_env.demo_import import estimate_wrist_pose
from demobridge_env.pose import Pose
from perception.hands.interface import BONES

HAND_GROUP = 3
# The 15 finger bones (parent, child) of the MediaPipe skeleton; the palm covers the rest.
FINGER_BONES = tuple(b for b in BONES if b[0] != 0)
# Radius (m) at each finger bone's base; the tips taper to 85% of it.
_BASE_RADIUS_M = {1: 0.0125, 5: 0.0100, 9: 0.0102, 13: 0.0096, 17: 0.0086}
_PALM_KP = (0, 1, 5, 9, 13, 17)
PALM_HALF_THICKNESS_M = 0.012
FOREARM_M = 0.20
SKIN_TONES = ((224, 172, 140), (198, 134, 100), (241, 194, 167), (141, 85, 54))  # RGB


def bone_radius_m(parent: int) -> float:
    """The radius of the finger bone starting at keypoint ``parent``."""
    base = max(k for k in _BASE_RADIUS_M if k <= parent)
    step = parent - base  # 0: proximal, 1: middle, 2: distal
    return _BASE_RADIUS_M[base] * (1.0 - 0.075 * step)


def hand_frames(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    """World-from-hand transforms ``(T, 4, 4)`` of keypoint frames ``(T, 21, 3)``."""
    poses, _ = estimate_wrist_pose(keypoints)
    return np.stack([Pose.from_array(p).as_matrix() for p in poses])


@dataclass(frozen=True)
class HandBody:
    """The hand's MJCF pieces and its per-frame mocap poses."""

    palm_mesh: Path
    bone_lengths_m: NDArray[np.float64]  # (15,) in ``FINGER_BONES`` order

    @classmethod
    def build(cls, keypoints: NDArray[np.float64], out: Path) -> HandBody:
        """The hand of a keypoint track ``(T, 21, 3)`` (its bone lengths are the median over
        the track); the palm mesh is written under ``out``."""
        T_world_hand = hand_frames(keypoints)
        local = np.einsum(
            "tji,tkj->tki", T_world_hand[:, :3, :3], keypoints - T_world_hand[:, None, :3, 3]
        )
        palm = np.median(local[:, list(_PALM_KP)], axis=0)
        wrist_width = np.array([[0.026, 0.0, -0.01], [-0.024, 0.0, -0.01]])
        outline = np.vstack([palm, wrist_width])
        offsets = np.array([0.0, PALM_HALF_THICKNESS_M, 0.0])
        hull = trimesh.convex.convex_hull(np.vstack([outline + offsets, outline - offsets]))
        # round the hull's edges a little: a box-like palm does not look like a hand
        hull = trimesh.Trimesh(*trimesh.remesh.subdivide(hull.vertices, hull.faces))
        centre = hull.vertices.mean(axis=0)
        hull.vertices = centre + (hull.vertices - centre) * 0.97
        out.mkdir(parents=True, exist_ok=True)
        path = out / "palm.obj"
        hull.export(path)
        pairs = np.array(FINGER_BONES)
        lengths = np.linalg.norm(keypoints[:, pairs[:, 1]] - keypoints[:, pairs[:, 0]], axis=-1)
        return cls(path, np.median(lengths, axis=0))

    def assets_xml(self, texture: Path) -> str:
        return (
            f'<texture name="skin" type="2d" file="{texture}"/>'
            '<material name="skin" texture="skin" specular="0.15" shininess="0.2"/>'
            '<material name="sleeve" rgba="0.18 0.22 0.35 1" specular="0.05"/>'
            f'<mesh name="palm" file="{self.palm_mesh}"/>'
        )

    def bodies_xml(self) -> str:
        g = f'group="{HAND_GROUP}" contype="0" conaffinity="0"'
        parts = [
            f'<body name="hand" mocap="true"><geom type="mesh" mesh="palm" material="skin" {g}/>'
            f'<geom type="capsule" fromto="0 0 -0.005 0 0 -{FOREARM_M}" size="0.026" '
            f'material="skin" {g}/>'
            f'<geom type="capsule" fromto="0 0 -{FOREARM_M - 0.04} 0 0 -{FOREARM_M + 0.15}" '
            f'size="0.032" material="sleeve" {g}/></body>'
        ]
        for k, ((a, _), length) in enumerate(zip(FINGER_BONES, self.bone_lengths_m, strict=True)):
            r = bone_radius_m(a)
            parts.append(
                f'<body name="bone{k}" mocap="true"><geom type="capsule" size="{r:.4f} '
                f'{max(length / 2, 1e-4):.4f}" material="skin" {g}/></body>'
            )
        return "".join(parts)

    @staticmethod
    def mocap_poses(keypoints: NDArray[np.float64]) -> list[tuple[str, NDArray, NDArray]]:
        """(body, position, wxyz quaternion) of every hand body for one frame ``(21, 3)``."""
        T = hand_frames(keypoints[None])[0]
        out = [("hand", T[:3, 3], Pose.from_matrix(T).quat_wxyz)]
        for k, (a, b) in enumerate(FINGER_BONES):
            d = keypoints[b] - keypoints[a]
            out.append((f"bone{k}", (keypoints[a] + keypoints[b]) / 2, _quat_z_to(d)))
        return out


def _quat_z_to(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """The wxyz quaternion turning +z onto the direction ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    u = d / max(float(np.linalg.norm(d)), 1e-9)
    axis = np.cross(z, u)
    s, c = float(np.linalg.norm(axis)), float(np.dot(z, u))
    if s < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    half = np.arctan2(s, c) / 2
    return np.concatenate([[np.cos(half)], np.sin(half) * axis / s])


def skin_texture(path: Path, seed: int, size: int = 256) -> tuple[int, int, int]:
    """Write a mottled skin texture; returns its base tone (RGB)."""
    rng = np.random.default_rng(seed)
    tone = np.array(SKIN_TONES[int(rng.integers(len(SKIN_TONES)))], np.float32)
    fine = cv2.GaussianBlur(rng.standard_normal((size, size)).astype(np.float32), (0, 0), 1.5)
    coarse = cv2.GaussianBlur(rng.standard_normal((size, size)).astype(np.float32), (0, 0), 12)
    shade = (
        1.0
        + 0.04 * fine / max(float(fine.std()), 1e-6)
        + 0.05 * coarse / max(float(coarse.std()), 1e-6)
    )
    rgb = np.clip(tone[None, None, :] * shade[..., None], 0, 255).astype(np.uint8)
    cv2.imwrite(str(path), rgb[:, :, ::-1])
    return int(tone[0]), int(tone[1]), int(tone[2])
