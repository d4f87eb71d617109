"""Stereo recordings: two videos, or two image folders or globs paired in sorted order.

``open_recording`` checks both views before any work: each readable, the same frame count
and the same image size. Frames come out as HxWx3 uint8 RGB.

An image folder holds PNG, JPEG, BMP or TIFF files (any of ``IMAGE_EXTENSIONS``; other files
and subfolders are ignored). Before anything is decoded, every frame's header is read: each
must be a regular file of one of those formats whose declared size is within
``max_camera_pixels`` (a decompression bomb is refused unread), and a folder holds at most
``max_frames`` frames. Each decoded frame must have the first frame's size.
"""

from __future__ import annotations

import glob
import os
import stat
import struct
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import ResourceLimitError
from demobridge_env.limits import limit_hint, limits
from perception.errors import RecordingError

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")


IMAGE_FORMATS = "a PNG, JPEG, BMP or TIFF image"
_VALID = f"each frame must be {IMAGE_FORMATS} file"
_TIFF_INTS = {3: "H", 4: "I", 16: "Q"}  # SHORT, LONG, LONG8
_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # JPEG frame headers
_MAX_JPEG_SEGMENTS = 4096  # segments before the frame header (real files have a few dozen)


def image_paths(spec: str) -> list[Path]:
    """The images a folder or a glob names, in sorted order (at most ``max_frames``)."""
    path = Path(spec)
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS)
    else:
        found = sorted(
            Path(p) for p in glob.glob(spec) if Path(p).suffix.lower() in IMAGE_EXTENSIONS
        )
    if not found:
        raise RecordingError(f"{spec}: no images ({', '.join(IMAGE_EXTENSIONS)}) found")
    if len(found) > limits().max_frames:
        raise ResourceLimitError(
            f"{spec}: {len(found):,} images, over the limit of {limits().max_frames:,} frames "
            f"({limit_hint('max_frames')})"
        )
    return found


def check_regular_file(path: Path) -> None:
    """``RecordingError`` unless ``path`` is (or links to) a regular file: never a folder,
    a broken link, a device or a pipe (that would block the reader)."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise RecordingError(f"{path}: not a regular file ({exc.strerror}); {_VALID}") from None
    if not stat.S_ISREG(mode):
        raise RecordingError(f"{path}: not a regular file (a folder, pipe or device); {_VALID}")


def _jpeg_size(f: BinaryIO, path: Path) -> tuple[int, int]:
    """(width, height) from a JPEG's frame header, skipping the segments before it."""
    pos = 2
    for _ in range(_MAX_JPEG_SEGMENTS):
        f.seek(pos)
        head = f.read(4)
        if len(head) < 4 or head[0] != 0xFF:
            break
        if head[1] == 0xFF:  # a fill byte
            pos += 1
        elif 0xD0 <= head[1] <= 0xD7 or head[1] == 0x01:  # markers without a length
            pos += 2
        elif head[1] in _SOF_MARKERS:
            body = f.read(5)  # precision, height, width
            if len(body) == 5:
                height, width = struct.unpack(">HH", body[1:5])
                return width, height
            break
        elif head[1] in (0xD9, 0xDA) or struct.unpack(">H", head[2:4])[0] < 2:
            break  # the end, or a scan, before any frame header
        else:
            pos += 2 + struct.unpack(">H", head[2:4])[0]
    raise RecordingError(f"{path}: a JPEG without a readable frame header (corrupt?)")


def _tiff_size(f: BinaryIO, head: bytes, path: Path) -> tuple[int, int]:
    """(width, height) from the first IFD of a TIFF or BigTIFF."""
    e = "<" if head[:2] == b"II" else ">"
    big = struct.unpack(e + "H", head[2:4])[0] == 43
    entry, field = (20, 8) if big else (12, 4)  # bytes of an IFD entry, of its value field
    f.seek(struct.unpack(e + "Q", head[8:16])[0] if big else struct.unpack(e + "I", head[4:8])[0])
    raw = f.read(8 if big else 2)
    count = struct.unpack(e + ("Q" if big else "H"), raw)[0] if len(raw) == (8 if big else 2) else 0
    table = f.read(min(count, 4096) * entry)
    size: dict[int, int] = {}
    for at in range(0, len(table) - entry + 1, entry):
        tag, kind = struct.unpack(e + "HH", table[at : at + 4])
        if tag in (256, 257) and kind in _TIFF_INTS:  # ImageWidth, ImageLength
            value = table[at + entry - field :][: struct.calcsize(_TIFF_INTS[kind])]
            size[tag] = struct.unpack(e + _TIFF_INTS[kind], value)[0]
    if len(size) < 2:
        raise RecordingError(f"{path}: a TIFF without width and height tags (corrupt?)")
    return size[256], size[257]


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) an image file declares in its header, read without decoding it;
    ``RecordingError`` unless it is a regular file holding one of ``IMAGE_FORMATS``."""
    check_regular_file(path)
    try:
        with path.open("rb") as f:
            head = f.read(32)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
                w, h = struct.unpack(">II", head[16:24])
                return w, h
            if head[:3] == b"\xff\xd8\xff":
                return _jpeg_size(f, path)
            if head[:2] == b"BM" and len(head) >= 26:
                os2 = struct.unpack("<I", head[14:18])[0] == 12  # an OS/2 header: 16-bit sizes
                w, h = (
                    struct.unpack("<HH", head[18:22]) if os2 else struct.unpack("<ii", head[18:26])
                )
                return abs(w), abs(h)  # a negative height: rows stored top-down
            if head[:4] in (b"II*\0", b"MM\0*", b"II+\0", b"MM\0+") and len(head) >= 16:
                return _tiff_size(f, head, path)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({exc.strerror}); {_VALID}") from None
    except (struct.error, ValueError, OverflowError):
        pass  # a header cut short, or an offset past any file (a seek to 2**63 and beyond)
    raise RecordingError(f"{path}: not {IMAGE_FORMATS} (or its header is cut short)")


def check_pixels(path: Path, w: int, h: int) -> None:
    """Refuse a declared ``w`` x ``h`` that is empty or over ``max_camera_pixels``."""
    if w * h > limits().max_camera_pixels:
        raise ResourceLimitError(
            f"{path}: the image declares {w}x{h} px, over the limit of "
            f"{limits().max_camera_pixels:,} pixels per frame ({limit_hint('max_camera_pixels')})"
        )
    if w == 0 or h == 0:
        raise RecordingError(f"{path}: the image declares {w}x{h} px; a frame needs pixels")


def check_image(path: Path) -> tuple[int, int]:
    """``image_size``, checked by ``check_pixels`` (before any decoding)."""
    w, h = image_size(path)
    check_pixels(path, w, h)
    return w, h


def decode_image(path: Path, flags: int) -> NDArray[Any]:
    """``cv2.imread(path, flags)`` after ``check_image``; ``RecordingError`` if it fails."""
    check_image(path)
    try:
        image = cv2.imread(str(path), flags)
    except cv2.error as exc:
        raise RecordingError(f"{path}: not a readable image ({exc.err})") from None
    if image is None:
        raise RecordingError(f"{path}: not a readable image (corrupt or cut short?)")
    return image


def read_image(path: Path) -> NDArray[np.uint8]:
    bgr = decode_image(path, cv2.IMREAD_COLOR)
    return np.ascontiguousarray(bgr[:, :, ::-1])


def read_frame(path: Path, size: tuple[int, int]) -> NDArray[np.uint8]:
    """``read_image``, refused unless it is ``size = (width, height)`` like the first frame."""
    rgb = read_image(path)
    if (rgb.shape[1], rgb.shape[0]) != size:
        raise RecordingError(
            f"{path} is {rgb.shape[1]}x{rgb.shape[0]} px, but the view's first frame is "
            f"{size[0]}x{size[1]} px; every frame must have one size"
        )
    return rgb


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
            yield from prefetched(lambda p: read_frame(p, self.size), self.images)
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
    for p in paths:  # every header, before any work
        check_image(p)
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
