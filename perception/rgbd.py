"""RGB-D recordings: a colour stream, a depth stream registered to it and the camera's
intrinsics.

- **colour**: a video, an image folder or a glob (as a stereo view, ``perception.recording``).
- **depth**: a folder or glob of 16-bit single-channel PNG images, or a video that OpenCV
  decodes as 16-bit grey (FFV1 ``gray16le`` in ``.mkv``/``.avi``; ordinary codecs are 8-bit
  and refused). The depth is registered to the colour camera (one pixel grid, one K); a
  value of 0 is unknown; ``depth_scale_m`` metres per unit (0.001: millimetres).
- **intrinsics** (YAML): ``fx, fy, cx, cy, width, height``, optionally ``depth_scale_m``
  (default 0.001) and ``D`` (OpenCV distortion, 4, 5, 8, 12 or 14 values). With a non-zero
  ``D`` both streams are undistorted onto the same K: colour bilinearly, depth by nearest
  neighbour (no depth is invented between a surface and what lies behind it).

``open_rgbd`` checks everything before any work: both streams readable, every depth PNG
16-bit grey and within ``max_camera_pixels`` (read from its header), the same frame count
(and frame rate, for two videos) and one image size, the one the intrinsics are for.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge_env.yaml_safe import parse_yaml, read_text
from perception.errors import CalibrationError, RecordingError
from perception.recording import (
    VIDEO_EXTENSIONS,
    View,
    check_pixels,
    check_regular_file,
    decode_image,
    image_paths,
    open_view,
)

INTRINSICS_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
OPTIONAL_KEYS = ("depth_scale_m", "D")
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
DEPTH_FORMS = (
    "a folder or glob of 16-bit single-channel PNG images, or a video OpenCV decodes as "
    "16-bit grey (FFV1 gray16le in .mkv or .avi)"
)
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Intrinsics:
    """The colour camera (and the depth registered to it)."""

    fx: float
    fy: float
    cx: float
    cy: float
    size: tuple[int, int]  # (width, height) px
    depth_scale_m: float = 0.001
    D: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))

    @property
    def K(self) -> NDArray[np.float64]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        return bool(np.abs(self.D).max(initial=0.0) > 0.0)


def _number(data: dict[str, Any], key: str, problems: list[str]) -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        problems.append(f"{key}: expected a number, got {value!r}"[:120])
        return math.nan
    try:
        number = float(value)
    except OverflowError:  # an integer too large for a float
        number = math.inf
    if not math.isfinite(number):
        problems.append(f"{key}: expected a finite number, got {str(value)[:40]}")
    return number


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Read an intrinsics YAML file; ``CalibrationError`` names every missing or bad key."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such intrinsics file")
    # bounded: at most max_config_file_bytes, no alias bombs, no deep nesting
    text = read_text(path, "max_config_file_bytes", "an intrinsics file", CalibrationError)
    data = parse_yaml(text, str(path), CalibrationError)
    valid = ", ".join((*INTRINSICS_KEYS, *OPTIONAL_KEYS))
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: expected a mapping of intrinsics keys ({valid})")
    missing = [k for k in INTRINSICS_KEYS if k not in data]
    unknown = sorted(str(k) for k in data if k not in (*INTRINSICS_KEYS, *OPTIONAL_KEYS))
    problems = [f"missing {', '.join(missing)}"] if missing else []
    if unknown:
        problems.append(f"unknown key(s) {', '.join(unknown)}")
    if problems:
        raise CalibrationError(f"{path}: {'; '.join(problems)}; the keys are {valid}")
    v = {k: _number(data, k, problems) for k in INTRINSICS_KEYS}
    for key in ("fx", "fy"):
        if not v[key] > 0:
            problems.append(f"{key}: the focal length must be > 0 px, got {v[key]}")
    for key in ("width", "height"):
        if math.isfinite(v[key]) and (v[key] != int(v[key]) or v[key] < 16):
            problems.append(f"{key}: expected a whole number of pixels >= 16, got {v[key]}")
    scale = _number(data, "depth_scale_m", problems) if "depth_scale_m" in data else 0.001
    if not scale > 0:
        problems.append(f"depth_scale_m: metres per depth unit must be > 0, got {scale}")
    D = np.zeros(5)
    if "D" in data:
        try:
            D = np.asarray(data["D"], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError, OverflowError):
            D = np.zeros(0)
        if len(D) not in DISTORTION_LENGTHS or not np.isfinite(D).all():
            problems.append(
                f"D: expected {', '.join(map(str, DISTORTION_LENGTHS))} finite numbers "
                f"(OpenCV distortion), got {str(data['D'])[:80]}"
            )
    if problems:
        raise CalibrationError(f"{path}: " + "; ".join(problems))
    size = (int(v["width"]), int(v["height"]))
    return Intrinsics(v["fx"], v["fy"], v["cx"], v["cy"], size, scale, D)


def _png_header(path: Path) -> tuple[int, int, int, int]:
    """Width, height, bit depth and colour type from a PNG's IHDR (no decoding)."""
    check_regular_file(path)
    try:
        with path.open("rb") as f:
            head = f.read(26)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({exc.strerror})") from None
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise RecordingError(f"{path}: not a PNG image; depth must be {DEPTH_FORMS}")
    width, height = struct.unpack(">II", head[16:24])
    return width, height, head[24], head[25]


@dataclass(frozen=True)
class DepthView:
    """The depth stream: raw ``(H, W)`` uint16 frames from PNG files or a 16-bit video."""

    source: str
    video: Path | None
    images: tuple[Path, ...]
    num_frames: int
    size: tuple[int, int]  # (width, height)
    fps: float | None  # a video's frame rate; None for images

    def frames(self) -> Iterator[NDArray[np.uint16]]:
        if self.video is None:
            for p in self.images:
                yield _read_depth_png(p, self.size)
            return
        cap = _capture_16bit(self.video)
        try:
            for i in range(self.num_frames):
                ok, frame = cap.read()
                if not ok or frame is None:
                    raise RecordingError(f"{self.video}: depth frame {i} cannot be decoded")
                yield _checked_depth(frame, self.size, f"{self.video} frame {i}")
        finally:
            cap.release()


def _checked_depth(frame: NDArray[Any], size: tuple[int, int], what: str) -> NDArray[np.uint16]:
    if frame.dtype != np.uint16 or frame.ndim != 2:
        raise RecordingError(
            f"{what}: decoded as {frame.dtype} {frame.shape}, not 16-bit single-channel depth; "
            f"depth must be {DEPTH_FORMS}"
        )
    if (frame.shape[1], frame.shape[0]) != size:
        raise RecordingError(
            f"{what} is {frame.shape[1]}x{frame.shape[0]} px, the depth frames before it "
            f"{size[0]}x{size[1]} px"
        )
    return np.asarray(frame, np.uint16)


def _read_depth_png(path: Path, size: tuple[int, int]) -> NDArray[np.uint16]:
    return _checked_depth(decode_image(path, cv2.IMREAD_UNCHANGED), size, str(path))


@contextmanager
def _quiet_opencv() -> Iterator[None]:
    """OpenCV warns on every raw (unconverted) capture; the checks here say what matters."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


def _capture_16bit(path: Path) -> cv2.VideoCapture:
    with _quiet_opencv():
        return cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])


def _open_depth_video(path: Path) -> DepthView:
    cap = _capture_16bit(path)
    try:
        if not cap.isOpened():
            raise RecordingError(f"{path}: not a readable video (corrupt or unknown codec)")
        with _quiet_opencv():
            ok, first = cap.read()
        if not ok or first is None:
            raise RecordingError(f"{path}: no decodable frame (corrupt video?)")
        if first.dtype != np.uint16 or first.ndim != 2:
            raise RecordingError(
                f"{path}: OpenCV decodes this video as 8-bit, not 16-bit depth (most codecs "
                f"are 8-bit); depth must be {DEPTH_FORMS}"
            )
        count = 1
        while cap.grab():
            count += 1
        fps = cap.get(cv2.CAP_PROP_FPS)
    finally:
        cap.release()
    h, w = first.shape
    return DepthView(str(path), path, (), count, (w, h), float(fps) if fps > 0 else None)


def open_depth(spec: str) -> DepthView:
    """Open the depth stream; every PNG's header is checked (16-bit grey, one size)."""
    path = Path(spec)
    if path.is_file() and path.suffix.lower() in VIDEO_EXTENSIONS:
        return _open_depth_video(path)
    if path.is_file() and path.suffix.lower() != ".png":
        raise RecordingError(f"{spec}: not a depth stream; depth must be {DEPTH_FORMS}")
    paths = image_paths(spec)
    not_png = [p for p in paths if p.suffix.lower() != ".png"]
    if not_png:
        raise RecordingError(
            f"{not_png[0]} ({len(not_png)} non-PNG image(s) in {spec}): depth must be {DEPTH_FORMS}"
        )
    w0, h0, *_ = _png_header(paths[0])
    for p in paths:
        w, h, bits, colour = _png_header(p)
        check_pixels(p, w, h)  # a decompression bomb is refused before it is decoded
        if bits != 16 or colour != 0:
            kind = f"{bits}-bit {'grey' if colour == 0 else 'colour'}"
            raise RecordingError(f"{p}: {kind} PNG, not 16-bit grey; depth must be {DEPTH_FORMS}")
        if (w, h) != (w0, h0):
            raise RecordingError(f"{p} is {w}x{h} px, but {paths[0]} is {w0}x{h0} px")
    _read_depth_png(paths[0], (w0, h0))  # decodable
    return DepthView(spec, None, tuple(paths), len(paths), (w0, h0), None)


class Undistorter:
    """Maps distorted colour and depth frames onto the undistorted image with the same K."""

    def __init__(self, intrinsics: Intrinsics) -> None:
        self._maps = None
        if intrinsics.distorted:
            K, D = intrinsics.K, intrinsics.D
            self._maps = cv2.initUndistortRectifyMap(K, D, None, K, intrinsics.size, cv2.CV_32FC1)

    def colour(self, frame: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if self._maps is None:
            return frame
        return np.asarray(cv2.remap(frame, *self._maps, cv2.INTER_LINEAR), np.uint8)

    def depth(self, frame: NDArray[np.uint16]) -> NDArray[np.uint16]:
        if self._maps is None:
            return frame
        mx, my = self._maps
        out = cv2.remap(frame, mx, my, cv2.INTER_NEAREST, borderValue=0)
        return np.asarray(out, np.uint16)


def depth_metres(
    raw: NDArray[np.uint16], scale_m: float, min_m: float, max_m: float
) -> NDArray[np.float16]:
    """Depth (H, W) m as float16, NaN where unknown (0) or outside ``[min_m, max_m]``."""
    z = raw.astype(np.float32) * np.float32(scale_m)
    z[(raw == 0) | (z < min_m) | (z > max_m)] = np.nan
    return z.astype(np.float16)


@dataclass(frozen=True)
class RGBDRecording:
    colour: View
    depth: DepthView
    intrinsics: Intrinsics

    @property
    def num_frames(self) -> int:
        return self.colour.num_frames

    @property
    def size(self) -> tuple[int, int]:
        return self.colour.size

    @property
    def fps(self) -> float:
        return self.colour.fps

    def files(self) -> list[Path]:
        """Every input file (the cache key's identity)."""
        files = [*self.colour.images, *self.depth.images]
        return files + [p for p in (self.colour.video, self.depth.video) if p is not None]

    def colour_frames(self) -> Iterator[NDArray[np.uint8]]:
        undistort = Undistorter(self.intrinsics)
        for i, frame in enumerate(self.colour.frames()):
            if (frame.shape[1], frame.shape[0]) != self.size:
                raise RecordingError(
                    f"colour frame {i} is {frame.shape[1]}x{frame.shape[0]} px, the first "
                    f"{self.size[0]}x{self.size[1]} px"
                )
            yield undistort.colour(frame)

    def depth_frames(self, min_m: float, max_m: float) -> Iterator[NDArray[np.float16]]:
        """Metric depth (H, W) float16, undistorted, NaN where unknown."""
        undistort, scale = Undistorter(self.intrinsics), self.intrinsics.depth_scale_m
        for raw in self.depth.frames():
            yield depth_metres(undistort.depth(raw), scale, min_m, max_m)


def open_rgbd(colour: str, depth: str, intrinsics: str | Path, fps: float = 30.0) -> RGBDRecording:
    """Open both streams and the intrinsics and cross-check them; an error names every
    mismatch (frame counts, sizes, frame rates) with both numbers."""
    intr = load_intrinsics(intrinsics)
    cv, dv = open_view(colour, fps), open_depth(depth)
    problems = []
    if cv.num_frames != dv.num_frames:
        problems.append(f"colour has {cv.num_frames} frames, depth has {dv.num_frames}")
    if cv.size != dv.size:
        problems.append(
            f"colour frames are {cv.size[0]}x{cv.size[1]} px, depth {dv.size[0]}x{dv.size[1]} px"
        )
    if cv.video is not None and dv.fps is not None and abs(cv.fps - dv.fps) > 1e-3 * cv.fps:
        problems.append(f"colour runs at {cv.fps:g} fps, depth at {dv.fps:g} fps")
    if cv.num_frames < 2:
        problems.append(f"a recording needs at least 2 frames, got {cv.num_frames}")
    if problems:
        raise RecordingError(f"RGB-D recording {colour} / {depth}: " + "; ".join(problems))
    if intr.size != cv.size:
        (iw, ih), (w, h) = intr.size, cv.size
        raise CalibrationError(
            f"{intrinsics} is for {iw}x{ih} px images, but the recording's frames are {w}x{h} px"
        )
    return RGBDRecording(cv, dv, intr)
