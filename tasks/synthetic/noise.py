"""A seeded single-view tracking noise model for clean demos.

Seen from one camera at ``Demo.T_world_camera``, a hand tracker's error is small across the
image and large along the viewing ray (depth), drifts slowly, puts joints hidden behind an
object (e.g. the fingers on the far side of a held mug) onto the object's visible face, i.e.
pulled towards the camera, jumps now and then, and drops frames. An object tracker adds small
pose noise and, for objects symmetric about their z axis, now and then reports the pose turned
180 deg about that axis. Dropped runs and flips last as long at any frame rate (their lengths
are given in frames at 30 fps); jitter and spikes are per frame. ``apply_noise_with_events``
also returns where the rare events were.

The wrist pose of the noisy demo is re-estimated from the noisy keypoints with
``estimate_wrist_pose``, as a real importer would; a dropped frame marks the hand and every
object invalid and writes NaN into all their values, and so does a frame where the clean
demo's hand is invalid (out of view) for the hand.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.demo_import import estimate_wrist_pose
from demobridge_env.pose import Pose


@dataclass(frozen=True)
class NoiseModel:
    """Noise parameters; lengths in metres, angles in degrees, rates per second."""

    lateral_std_m: float = 0.003  # keypoint jitter across the viewing ray, per axis
    ray_std_m: float = 0.010  # keypoint jitter along the viewing ray
    drift_amplitude_m: float = 0.01  # slow sinusoidal drift of the whole hand, per axis (std)
    drift_freq_hz: tuple[float, float] = (0.05, 0.25)  # drift frequency, uniform in this range
    occluder_radius_m: float = 0.045  # a carried object hides joints whose ray passes this close
    occluder_center_m: float = 0.045  # to this point on its z axis (and that lie behind it)
    occlusion_pull_m: float = 0.03  # hidden joints are pulled this far towards the camera
    spike_prob: float = 0.01  # chance per frame of a whole-hand jump
    spike_m: tuple[float, float] = (0.05, 0.10)  # jump size, uniform in this range
    gap_rate_per_s: float = 0.2  # dropped-frame runs per second (Poisson)
    gap_frames: tuple[int, int] = (3, 15)  # run length in frames at 30 fps, uniform inclusive
    object_position_std_m: float = 0.003
    object_rotation_std_deg: float = 2.0
    flip_rate_per_s: float = 0.1  # symmetric flips (180 deg about object z) per object per second
    flip_frames: tuple[int, int] = (3, 12)  # frames at 30 fps a flip lasts, uniform inclusive

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if any(v < 0 for v in values):
                problems.append(f"{f.name} must be >= 0, got {value}")
            if isinstance(value, tuple) and value[0] > value[1]:
                problems.append(f"{f.name} must be (low, high) with low <= high, got {value}")
        if self.spike_prob > 1.0:
            problems.append(f"spike_prob must be in [0, 1], got {self.spike_prob}")
        if self.gap_frames[0] < 1:
            problems.append(f"gap_frames must start at 1 or more, got {self.gap_frames}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class NoiseEvents:
    """Where the rare events of one ``apply_noise_with_events`` call fell (frame indices)."""

    spike_frames: NDArray[np.int64]
    gap_frames: NDArray[np.int64]  # every dropped frame
    flip_frames: dict[str, NDArray[np.int64]]
    occluded: NDArray[np.bool_]  # (T, 21) joints pulled towards the camera


def _runs(n: int, rate_per_frame: float, lengths: tuple[int, int], rng: np.random.Generator,
          fps: float) -> NDArray[np.bool_]:  # fmt: skip
    """Random runs of True; ``lengths`` are frames at 30 fps, scaled to last as long at ``fps``."""
    mask = np.zeros(n, dtype=bool)
    for _ in range(rng.poisson(rate_per_frame * n)):
        start, length = rng.integers(0, n), rng.integers(lengths[0], lengths[1] + 1)
        mask[start : start + max(1, round(int(length) * fps / 30.0))] = True
    return mask


def _rotvec_quat(rotvec: NDArray[np.float64]) -> NDArray[np.float64]:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * rotvec / angle)])


def _occluded(demo: Demo, model: NoiseModel, camera: NDArray[np.float64]) -> NDArray[np.bool_]:
    """``(T, 21)``: joints behind a carried object's centre as seen from the camera.

    An object counts as carried in the frames where it is over 5 mm away from both its first
    and its last pose (the hand is holding it).
    """
    kp = demo.hand_keypoints
    hidden = np.zeros(kp.shape[:2], dtype=bool)
    for poses in demo.object_poses.values():
        xyz = poses[:, :3]
        away = np.minimum(
            np.linalg.norm(xyz - xyz[0], axis=1), np.linalg.norm(xyz - xyz[-1], axis=1)
        )
        for k in np.flatnonzero(away > 0.005):
            pose7 = poses[k]
            p = Pose.from_array(pose7)
            center = p.transform_points(np.array([[0.0, 0.0, model.occluder_center_m]]))[0]
            ray = kp[k] - camera
            depth = np.linalg.norm(ray, axis=1)
            along = ray @ (center - camera) / depth  # centre's distance along each joint's ray
            off = np.linalg.norm(camera + along[:, None] * ray / depth[:, None] - center, axis=1)
            hidden[k] |= (off < model.occluder_radius_m) & (along < depth)
    return hidden


def apply_noise_with_events(
    demo: Demo, model: NoiseModel, rng: np.random.Generator
) -> tuple[Demo, NoiseEvents]:
    """The noisy demo and where its spikes, gaps, flips and occlusions are."""
    n, dt = demo.num_frames, 1.0 / demo.fps
    camera = demo.T_world_camera.position
    kp = demo.hand_keypoints.copy()
    ray = kp - camera
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    e1 = np.cross(ray, demo.T_world_camera.rotation_matrix()[:, 1])
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(ray, e1)
    g = rng.standard_normal((n, 21, 3))
    kp += model.lateral_std_m * (g[..., :1] * e1 + g[..., 1:2] * e2)
    kp += model.ray_std_m * g[..., 2:] * ray
    freq = rng.uniform(*model.drift_freq_hz, size=3)
    phase = rng.uniform(0.0, 2 * np.pi, size=3)
    amplitude = model.drift_amplitude_m * rng.standard_normal(3)
    kp += (amplitude * np.sin(2 * np.pi * freq * demo.t[:, None] + phase))[:, None, :]
    occluded = _occluded(demo, model, camera)
    kp -= model.occlusion_pull_m * occluded[..., None] * ray
    spikes = np.flatnonzero(rng.random(n) < model.spike_prob)
    for spike in spikes:
        direction = rng.standard_normal(3)
        kp[spike] += rng.uniform(*model.spike_m) * direction / np.linalg.norm(direction)
    gaps = _runs(n, model.gap_rate_per_s * dt, model.gap_frames, rng, demo.fps)
    if gaps.all():
        gaps[0] = False
    wrist, hand_valid = estimate_wrist_pose(kp)
    hand_valid &= ~gaps & demo.hand_valid  # a hand out of view stays unseen
    objects, object_valid, flips = {}, {}, {}
    for name, poses in demo.object_poses.items():
        noisy = poses.copy()
        noisy[:, :3] += model.object_position_std_m * rng.standard_normal((n, 3))
        rotvecs = np.deg2rad(model.object_rotation_std_deg) * rng.standard_normal((n, 3))
        flipped = _runs(n, model.flip_rate_per_s * dt, model.flip_frames, rng, demo.fps)
        for k in range(n):
            q = Pose(quat_wxyz=_rotvec_quat(rotvecs[k])) @ Pose(quat_wxyz=poses[k, 3:])
            if flipped[k]:
                q = q @ Pose(quat_wxyz=np.array([0.0, 0.0, 0.0, 1.0]))
            noisy[k, 3:] = q.quat_wxyz
        noisy[gaps] = np.nan
        objects[name], object_valid[name], flips[name] = noisy, ~gaps, np.flatnonzero(flipped)
    unseen = gaps | ~demo.hand_valid
    kp[unseen], wrist[unseen] = np.nan, np.nan
    noisy_demo = replace(
        demo, hand_keypoints=kp, wrist_pose=wrist, hand_valid=hand_valid,
        object_poses=objects, object_valid=object_valid, source=f"{demo.source}+noise",
    )  # fmt: skip
    events = NoiseEvents(spikes.astype(np.int64), np.flatnonzero(gaps), flips, occluded)
    return noisy_demo, events


def apply_noise(demo: Demo, model: NoiseModel, rng: np.random.Generator) -> Demo:
    """``demo`` as a single-view tracker would have seen it; see the module docstring."""
    return apply_noise_with_events(demo, model, rng)[0]
