"""The checks behind ``demobridge_env.demo_io``: the header, the arrays and their frames.

Each check adds its problems to a ``Problems`` list (naming the file and the array or
header key) instead of raising, so a bad file is reported whole, in one ``InvalidDemoError``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import DEMO_FORMAT_VERSION, HAND_KEYPOINT_NAMES, NUM_HAND_KEYPOINTS
from demobridge_env.errors import InvalidDemoError
from demobridge_env.json_safe import load_json
from demobridge_env.limits import limits
from demobridge_env.npz_safe import (
    capped,
    limit_error,
    short_repr,
    shorten,
)
from demobridge_env.pose import QUAT_UNIT_TOL, Pose
from demobridge_env.scene.fields import NAME_PATTERN

SUPPORTED_FORMAT_VERSIONS: tuple[int, ...] = (DEMO_FORMAT_VERSION,)
UNITS = {"length": "m", "time": "s", "quaternion": "wxyz"}
KEYPOINT_ORDER = "mediapipe_hand_21"
FRAME = "world"
IDENTITY_POSE7 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MAX_FPS = 10_000.0
MIN_FRAME_STEP_S = 1.0 / MAX_FPS
MAX_ABS_POSITION_M = 1e4  # every position, camera included, is this close to the origin
SLOWEST_FPS_FOR_SPAN = 10.0  # t may span max_frames / 10 s

_HEADER_KEYS = (
    "format_version",
    "units",
    "keypoint_order",
    "keypoint_names",
    "frame",
    "camera_pose",
    "source",
    "fps",
    "objects",
)
_TRACK_KEYS = ("t", "hand_keypoints", "wrist_pose", "hand_valid")
_OBJECT_PREFIXES = ("object_pose/", "object_valid/")
# Each demo array's shape after its frame axis (``object_*/`` for every object's).
_FRAME_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (), "hand_valid": (), "hand_keypoints": (NUM_HAND_KEYPOINTS, 3), "wrist_pose": (7,),
    "object_pose/": (7,), "object_valid/": (),
}  # fmt: skip
_UNKNOWN_ARRAY = "unknown array; valid arrays: " + ", ".join(
    ("header", *_TRACK_KEYS, "object_pose/<name>", "object_valid/<name>"))  # fmt: skip
_MAX_LISTED_FRAMES = 5


class Problems:
    """Problem lines ``"<source>: <key>: <message>"``, raised together as one error."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.lines: list[str] = []
        self.keys: set[str] = set()

    def add(self, key: str, message: str) -> None:
        self.keys.add(key)
        plain = key.isprintable() and 0 < len(key) <= limits().max_value_chars
        shown = key if plain else short_repr(key)  # no terminal escapes from a file's names
        self.lines.append(f"{self.source}: {shown}: {message}")

    def missing(self, key: str, message: str = "missing") -> None:
        """Report a missing key, unless it is absent because it could not be read."""
        if key not in self.keys:
            self.add(key, message)

    def listed(self) -> list[str]:
        return capped(self.source, self.lines)

    def raise_if_any(self) -> None:
        if self.lines:
            raise InvalidDemoError(self.source, self.listed())


@dataclass(frozen=True)
class _Header:
    objects: tuple[str, ...] | None = None
    camera_pose: Pose | None = None
    source: str | None = None
    fps: float | None = None


def check_header(p: Problems, arrays: Mapping[str, NDArray[Any]]) -> _Header:
    raw = arrays.get("header")
    if raw is None:
        p.missing("header", "missing: a 0-d string array holding the JSON header")
        return _Header()
    if raw.ndim != 0 or raw.dtype.kind != "U":
        p.add("header", f"expected a 0-d string array, got {_describe(raw)}")
        return _Header()
    try:
        data = load_json(str(raw[()]), p.source, "header")
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        p.add("header", f"not valid JSON: {shorten(str(exc))}")
        return _Header()
    if not isinstance(data, dict):
        p.add("header", f"expected a JSON object, got {type(data).__name__}")
        return _Header()
    supported = ", ".join(str(v) for v in SUPPORTED_FORMAT_VERSIONS)
    for key in _HEADER_KEYS:
        if key not in data:
            extra = f"; supported versions: {supported}" if key == "format_version" else ""
            p.add(f"header.{key}", f"missing required key{extra}")
    for key in data:
        if key not in _HEADER_KEYS:
            p.add(f"header.{key}", f"unknown key; valid keys: {', '.join(_HEADER_KEYS)}")
    version = data.get("format_version")
    if "format_version" in data and (
        type(version) is not int or version not in SUPPORTED_FORMAT_VERSIONS
    ):
        p.add(
            "header.format_version",
            f"unsupported version {short_repr(version)}; supported: {supported}",
        )
    for key, expected in (("units", UNITS), ("keypoint_order", KEYPOINT_ORDER), ("frame", FRAME)):
        if key in data and data[key] != expected:
            p.add(f"header.{key}", f"must be {short_repr(expected)}, got {short_repr(data[key])}")
    if "keypoint_names" in data and data["keypoint_names"] != list(HAND_KEYPOINT_NAMES):
        p.add(
            "header.keypoint_names",
            f"must be the {NUM_HAND_KEYPOINTS} MediaPipe names "
            f"{', '.join(HAND_KEYPOINT_NAMES)}; got {short_repr(data['keypoint_names'])}",
        )
    source = data.get("source")
    if "source" in data and not (isinstance(source, str) and is_plain_text(source)):
        p.add("header.source", f"must be a string of printable text, got {short_repr(source)}")
        source = None
    fps = check_fps(p, "header.fps", data["fps"]) if "fps" in data else None
    return _Header(
        objects=_header_objects(p, data["objects"]) if "objects" in data else None,
        camera_pose=_header_pose(p, data["camera_pose"]) if "camera_pose" in data else None,
        source=source if isinstance(source, str) else None,
        fps=fps,
    )


def _header_pose(p: Problems, raw: Any) -> Pose | None:
    if not isinstance(raw, dict) or set(raw) != {"position", "quat_wxyz"}:
        p.add(
            "header.camera_pose",
            f"expected {{position: [x, y, z], quat_wxyz: [w, x, y, z]}}, got {short_repr(raw)}",
        )
        return None
    position = _numbers(p, "header.camera_pose.position", raw["position"], 3, MAX_ABS_POSITION_M)
    quat = _numbers(p, "header.camera_pose.quat_wxyz", raw["quat_wxyz"], 4, 2.0)
    if position is None or quat is None:
        return None
    try:
        return Pose(position, quat)
    except ValueError as exc:
        p.add("header.camera_pose", str(exc))
        return None


def _numbers(
    p: Problems, key: str, raw: Any, size: int, max_abs: float
) -> NDArray[np.float64] | None:
    """``size`` JSON numbers, each within ``max_abs``, as floats; reports anything else."""
    if not isinstance(raw, list) or len(raw) != size or not all(_is_number(v) for v in raw):
        p.add(key, f"expected a list of {size} numbers, got {short_repr(raw)}")
        return None
    if not all(abs(v) <= max_abs for v in raw):  # exact for ints of any size
        p.add(key, f"every value must be within +-{max_abs:g}, got {short_repr(raw)}")
        return None
    return np.array([float(v) for v in raw])


def is_plain_text(text: str) -> bool:
    """Printable and encodable (no lone surrogates), so it can be shown and written back."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return text.isprintable()


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float)


def _header_objects(p: Problems, raw: Any) -> tuple[str, ...] | None:
    if not isinstance(raw, list):
        p.add("header.objects", f"expected a list of object names, got {short_repr(raw)}")
        return None
    if len(raw) > limits().max_objects:
        raise limit_error(p.source, "header.objects: the object count", len(raw), "max_objects")
    names: dict[str, None] = {}
    for i, name in enumerate(raw):
        if not (isinstance(name, str) and NAME_PATTERN.fullmatch(name)):
            p.add(
                f"header.objects[{i}]",
                f"must be a name of letters, digits, _ . or -, got {short_repr(name)}",
            )
        elif name in names:
            p.add(f"header.objects[{i}]", f"duplicate object name {short_repr(name)}")
        else:
            names[name] = None
    return tuple(names)


def object_names_in(arrays: Mapping[str, NDArray[Any]]) -> tuple[str, ...]:
    names = [key.split("/", 1)[1] for key in arrays if key.startswith(_OBJECT_PREFIXES)]
    return tuple(dict.fromkeys(names))


def member_problem(key: str, shape: tuple[int, ...], dtype: np.dtype[Any]) -> str | None:
    """Before a demo array is read: why it is not read, if its name, declared shape or dtype
    is not a demo array's (so a 4 GB array under a wrong name or shape is never inflated)."""
    kind = key.split("/", 1)[0] + "/" if key.startswith(_OBJECT_PREFIXES) else key
    frame, mask = _FRAME_SHAPES.get(kind), kind in ("hand_valid", "object_valid/")
    if key == "header" or (frame is not None and shape[1:] == frame and len(shape) == 1 + len(frame)
                           and (dtype.kind == "b") == mask):  # fmt: skip
        return None
    if frame is None:
        return _UNKNOWN_ARRAY + " (not read)"
    expected = "(T, " + ", ".join(str(n) for n in frame) + ")" if frame else "(T,)"
    what, declared = "bool" if mask else "real numbers", f"shape {shape} of dtype {dtype}"
    return f"expected shape {expected} of {what}, the file declares {declared} (not read)"


def check_array_names(
    p: Problems, arrays: Mapping[str, NDArray[Any]], names: Sequence[str], names_known: bool
) -> None:
    expected = {"header", *_TRACK_KEYS}
    expected.update(f"{prefix}{n}" for prefix in _OBJECT_PREFIXES for n in names)
    listed = shorten(", ".join(names)) if names else "(none)"
    for key in arrays:
        if key in expected:
            continue
        if key.startswith(_OBJECT_PREFIXES) and names_known:
            name = key.split("/", 1)[1]
            p.add(
                key, f"object {short_repr(name)} is not listed in header.objects (listed: {listed})"
            )
        else:
            p.add(key, _UNKNOWN_ARRAY)


def check_fps(p: Problems, key: str, fps: Any) -> float | None:
    if isinstance(fps, bool | np.bool_) or not isinstance(
        fps, int | float | np.integer | np.floating
    ):
        p.add(key, f"must be a number, got {short_repr(fps)}")
        return None
    if not fps > 0:  # NaN too
        p.add(key, f"must be > 0, got {short_repr(fps)}")
        return None
    if not fps <= MAX_FPS:  # exact for ints of any size, before float() could overflow
        p.add(key, f"must be at most {MAX_FPS:g} frames per second, got {short_repr(fps)}")
        return None
    return float(fps)


def check_tracks(p: Problems, arrays: Mapping[str, NDArray[Any]], names: Sequence[str]) -> None:
    """Shapes, dtypes, frame counts, finiteness and unit quaternions in valid frames."""
    num_frames = _check_time(p, arrays.get("t"))
    hand_valid = _mask(p, arrays, "hand_valid", num_frames)
    keypoints = _track(p, arrays, "hand_keypoints", (NUM_HAND_KEYPOINTS, 3), num_frames)
    wrist = _track(p, arrays, "wrist_pose", (7,), num_frames)
    _check_valid_frames(p, "hand_keypoints", keypoints, hand_valid, is_pose=False)
    _check_valid_frames(p, "wrist_pose", wrist, hand_valid, is_pose=True)
    if hand_valid is not None and not hand_valid.any():
        p.add("hand_valid", "no valid frame: the hand is never tracked")
    for name in names:
        valid = _mask(p, arrays, f"object_valid/{name}", num_frames)
        pose = _track(p, arrays, f"object_pose/{name}", (7,), num_frames)
        _check_valid_frames(p, f"object_pose/{name}", pose, valid, is_pose=True)
        if valid is not None and not valid.any():
            p.add(
                f"object_valid/{name}",
                f"no valid frame: object {short_repr(name)} is never tracked",
            )


def _check_time(p: Problems, t: NDArray[Any] | None) -> int | None:
    """The frame count ``T`` from ``t``, or ``None`` if ``t`` is missing or not 1-D."""
    if t is None:
        p.missing("t")
        return None
    if t.dtype.kind not in "fiu" or t.ndim != 1:
        p.add("t", f"expected shape (T,) of real numbers, got {_describe(t)}")
        return None
    max_frames = limits().max_frames
    if len(t) < 2:
        p.add("t", f"a demo needs at least 2 frames, got {len(t)}")
    elif len(t) > max_frames:
        p.add("t", f"{len(t):,} frames, over the limit of {max_frames:,} (max_frames)")
        return None
    t = t.astype(np.float64)  # integer times would wrap around in np.diff
    finite = np.isfinite(t)
    if not finite.all():
        p.add("t", f"non-finite values in {_frames(~finite)}")
        return len(t)
    step = np.diff(t)
    if (bad := step <= 0).any():
        p.add("t", f"must be strictly increasing; it is not at {_frames(np.r_[False, bad])}")
    elif (bad := step < MIN_FRAME_STEP_S).any():
        p.add(
            "t",
            f"frames must be at least {MIN_FRAME_STEP_S:g} s apart (at most {MAX_FPS:g} fps); "
            f"they are not at {_frames(np.r_[False, bad])}",
        )
    span_limit = max_frames / SLOWEST_FPS_FOR_SPAN
    if len(t) and not t[-1] - t[0] <= span_limit:
        p.add(
            "t",
            f"spans {t[-1] - t[0]:g} s, over the {span_limit:g} s allowed "
            f"(max_frames / {SLOWEST_FPS_FOR_SPAN:g} fps; raise max_frames to allow more)",
        )
    return len(t)


def _mask(
    p: Problems, arrays: Mapping[str, NDArray[Any]], key: str, num_frames: int | None
) -> NDArray[np.bool_] | None:
    mask = arrays.get(key)
    if mask is None:
        p.missing(key)
        return None
    if mask.dtype != np.bool_ or mask.ndim != 1:
        p.add(key, f"expected shape (T,) of bool, got {_describe(mask)}")
        return None
    if num_frames is not None and len(mask) != num_frames:
        p.add(key, f"has {len(mask)} frames, expected T = {num_frames} (the length of t)")
        return None
    return mask


def _track(
    p: Problems,
    arrays: Mapping[str, NDArray[Any]],
    key: str,
    frame_shape: tuple[int, ...],
    num_frames: int | None,
) -> NDArray[np.float64] | None:
    values = arrays.get(key)
    if values is None:
        p.missing(key)
        return None
    expected = "(T, " + ", ".join(str(n) for n in frame_shape) + ")"
    if values.dtype.kind not in "fiu" or values.shape[1:] != frame_shape or values.ndim == 0:
        p.add(key, f"expected shape {expected} of real numbers, got {_describe(values)}")
        return None
    if num_frames is not None and len(values) != num_frames:
        p.add(key, f"has {len(values)} frames, expected T = {num_frames} (the length of t)")
        return None
    return np.asarray(values, dtype=np.float64)


def _check_valid_frames(
    p: Problems,
    key: str,
    values: NDArray[np.float64] | None,
    valid: NDArray[np.bool_] | None,
    is_pose: bool,
) -> None:
    if values is None or valid is None or len(values) != len(valid):
        return
    flat = values.reshape(len(values), int(np.prod(values.shape[1:])))  # also for T = 0
    finite = np.all(np.isfinite(flat), axis=1, keepdims=False).astype(bool)
    if (bad := valid & ~finite).any():
        p.add(key, f"non-finite values in {_frames(bad, 'valid ')}")
    positions = np.where(finite[:, None], flat[:, :3] if is_pose else flat, 0.0)
    if (bad := valid & (np.abs(positions).max(axis=1, initial=0.0) > MAX_ABS_POSITION_M)).any():
        p.add(key, f"positions beyond {MAX_ABS_POSITION_M:g} m in {_frames(bad, 'valid ')}")
    if is_pose:
        with np.errstate(over="ignore"):  # a huge quaternion has norm inf: non-unit
            norm = np.linalg.norm(np.where(finite[:, None], flat[:, 3:7], 1.0), axis=1)
        if (bad := valid & finite & (np.abs(norm - 1.0) > QUAT_UNIT_TOL)).any():
            first = int(np.flatnonzero(bad)[0])
            p.add(
                key,
                f"non-unit quaternion in {_frames(bad, 'valid ')} "
                f"(norm {norm[first]:.6f} at frame {first})",
            )


def _frames(mask: NDArray[np.bool_], kind: str = "") -> str:
    """``"3 valid frame(s), first 10, 11, 12"`` for the True entries of ``mask``."""
    index = np.flatnonzero(mask)
    first = ", ".join(str(i) for i in index[:_MAX_LISTED_FRAMES])
    return f"{index.size} {kind}frame(s), first {first}"


def _describe(arr: NDArray[Any]) -> str:
    return f"shape {arr.shape} of dtype {arr.dtype}"
