"""Stereo recordings: two videos, or two image folders or globs paired in sorted order.

``open_recording`` checks both views before any work: each readable, the same frame count
and the same image size. Frames come out as HxWx3 uint8 RGB.
"""

from __future__ import annotations

import glob
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.errors import RecordingError

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")


def image_paths(spec: str) -> list[Path]:
    """The images a folder or a glob names, in sorted order."""
    path = Path(spec)
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS)
    else:
        found = sorted(
            Path(p) for p in glob.glob(spec) if Path(p).suffix.lower() in IMAGE_EXTENSIONS
        )
    if not found:
        raise RecordingError(f"{spec}: no images ({', '.join(IMAGE_EXTENSIONS)}) found")
    return found


def read_image(path: Path) -> NDArray[np.uint8]:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RecordingError(f"{path}: not a readable image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


PREFETCH = 8  # images decoded ahead (OpenCV decodes with the GIL released)


def prefetched[T](read: Callable[[Path], T], paths: Sequence[Path]) -> Iterator[T]:
    """``read(p)`` of each path in order, decoded by two threads at most ``PREFETCH`` ahead."""
    with ThreadPoolExecutor(2) as pool:
        pending: deque[Future[T]] = deque()
        for p in paths:
            pending.append(pool.submit(read, p))
            if len(pending) >= PREFETCH:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


@dataclass(frozen=True)
class View:
    """One camera's frames: a video file or a list of image files."""

    source: str
    video: Path | None
    images: tuple[Path, ...]
    num_frames: int
    size: tuple[int, int]  # (width, height)
    fps: float

    def frames(self) -> Iterator[NDArray[np.uint8]]:
        if self.video is None:
            yield from prefetched(read_image, self.images)
            return
        cap = cv2.VideoCapture(str(self.video))
        try:
            for i in range(self.num_frames):
                ok, bgr = cap.read()
                if not ok:
                    raise RecordingError(f"{self.video}: frame {i} cannot be decoded (corrupt?)")
                yield np.ascontiguousarray(bgr[:, :, ::-1])
        finally:
            cap.release()


def _open_video(path: Path) -> View:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise RecordingError(f"{path}: not a readable video (corrupt or unknown codec)")
        ok, first = cap.read()
        if not ok or first is None:
            raise RecordingError(f"{path}: no decodable frame (corrupt video?)")
        count = 1
        while cap.grab():
            count += 1
        fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    finally:
        cap.release()
    h, w = first.shape[:2]
    return View(str(path), path, (), count, (w, h), float(fps if fps > 0 else 30.0))


def open_view(spec: str, fps: float = 30.0) -> View:
    path = Path(spec)
    if path.is_file() and path.suffix.lower() in VIDEO_EXTENSIONS:
        return _open_video(path)
    if path.is_file() and path.suffix.lower() not in IMAGE_EXTENSIONS:
        raise RecordingError(
            f"{spec}: not a video ({', '.join(VIDEO_EXTENSIONS)}) nor an image folder or glob"
        )
    if not path.exists() and not glob.has_magic(spec):
        raise RecordingError(
            f"{spec}: no such file or folder (give a video, an image folder or a glob)"
        )
    paths = image_paths(spec)
    first = read_image(paths[0])
    h, w = first.shape[:2]
    return View(spec, None, tuple(paths), len(paths), (w, h), fps)


@dataclass(frozen=True)
class StereoRecording:
    left: View
    right: View

    @property
    def num_frames(self) -> int:
        return self.left.num_frames

    @property
    def size(self) -> tuple[int, int]:
        return self.left.size

    @property
    def fps(self) -> float:
        return self.left.fps

    def pairs(self) -> Iterator[tuple[NDArray[np.uint8], NDArray[np.uint8]]]:
        for i, (a, b) in enumerate(zip(self.left.frames(), self.right.frames(), strict=True)):
            if a.shape != b.shape:
                raise RecordingError(f"frame {i}: left is {a.shape}, right is {b.shape}")
            yield a, b


def open_recording(left: str, right: str, fps: float = 30.0) -> StereoRecording:
    """Open and cross-check both views; ``RecordingError`` names every mismatch."""
    lv, rv = open_view(left, fps), open_view(right, fps)
    problems = []
    if lv.num_frames != rv.num_frames:
        problems.append(f"left has {lv.num_frames} frames, right has {rv.num_frames}")
    if lv.size != rv.size:
        problems.append(
            f"left frames are {lv.size[0]}x{lv.size[1]} px, right are {rv.size[0]}x{rv.size[1]}"
        )
    if lv.num_frames < 2:
        problems.append(f"a recording needs at least 2 frames, got {lv.num_frames}")
    if problems:
        raise RecordingError(f"stereo recording {left} / {right}: " + "; ".join(problems))
    return StereoRecording(lv, rv)
