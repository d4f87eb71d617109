"""The QA overlay video: on each rectified left frame, the hand landmarks and skeleton, each
object's model points at its tracked pose (tinted, red while the track is invalid) and its
axes (x red, y green, z blue, 5 cm)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np
from numpy.typing import NDArray

from perception.hands.interface import BONES

_COLOURS = ((255, 180, 0), (0, 200, 255), (200, 0, 255), (120, 255, 60))


def _project(K: NDArray[np.float64], pts_cam: NDArray[np.float64]) -> NDArray[np.int32]:
    z = np.maximum(pts_cam[:, 2:], 1e-6)
    uv = (pts_cam[:, :2] / z) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return np.round(uv).astype(np.int32)


def draw_frame(
    frame: NDArray[np.uint8],
    K: NDArray[np.float64],
    landmarks: NDArray[np.float64] | None,
    objects: list[tuple[NDArray[np.float64], NDArray[np.float64], bool]],
) -> NDArray[np.uint8]:
    """``objects``: (model points (M, 3), T_cam_object (4, 4), valid) per object."""
    out = frame.copy()
    h, w = out.shape[:2]
    for k, (points, T, valid) in enumerate(objects):
        cam = points @ T[:3, :3].T + T[:3, 3]
        uv = _project(K, cam)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        colour = np.array(_COLOURS[k % len(_COLOURS)] if valid else (255, 0, 0), np.float64)
        sel = uv[ok]
        out[sel[:, 1], sel[:, 0]] = (0.5 * out[sel[:, 1], sel[:, 0]] + 0.5 * colour).astype(
            np.uint8
        )
        axes = np.vstack([np.zeros(3), 0.05 * np.eye(3)]) @ T[:3, :3].T + T[:3, 3]
        a = _project(K, axes)
        for j, c in enumerate(((255, 0, 0), (0, 255, 0), (0, 0, 255))):
            cv2.line(out, tuple(map(int, a[0])), tuple(map(int, a[j + 1])), c, 2)
    if landmarks is not None and np.isfinite(landmarks).all():
        pts = np.round(landmarks).astype(np.int32)
        for i, j in BONES:
            cv2.line(out, tuple(map(int, pts[i])), tuple(map(int, pts[j])), (255, 255, 255), 1)
        for p in pts:
            cv2.circle(out, (int(p[0]), int(p[1])), 3, (255, 60, 60), -1)
    return out


def write_video(frames: Iterable[NDArray[np.uint8]], path: Path, fps: float) -> None:
    """An H.264 MP4, written to a temporary file and renamed into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:32]}.", suffix=".mp4")
    os.close(fd)
    try:
        with imageio.get_writer(
            tmp, fps=fps, codec="libx264", macro_block_size=1, quality=6, ffmpeg_log_level="error"
        ) as writer:
            for frame in frames:
                writer.append_data(frame)  # type: ignore[attr-defined]
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
