"""Demo files: one ``.npz`` per demonstration (``format_version: 1``), fully validated.

Arrays (``T`` frames; world frame, metres, seconds, quaternions (w, x, y, z))::

    header               ()         str    the JSON header below
    t                    (T,)       float  seconds, strictly increasing, T >= 2
    hand_keypoints       (T, 21, 3) float  MediaPipe joint order
    wrist_pose           (T, 7)     float  position + wxyz quaternion
    hand_valid           (T,)       bool   False where the hand was not tracked
    object_pose/<name>   (T, 7)     float  one pair per name in header.objects
    object_valid/<name>  (T,)       bool

Header (every key required, no others)::

    {"format_version": 1,                                   # supported: 1
     "units": {"length": "m", "time": "s", "quaternion": "wxyz"},
     "keypoint_order": "mediapipe_hand_21",
     "keypoint_names": ["wrist", "thumb_cmc", ..., "pinky_tip"],   # HAND_KEYPOINT_NAMES
     "frame": "world",
     "camera_pose": {"position": [x, y, z], "quat_wxyz": [w, x, y, z]},  # T_world_camera
     "source": "where the demo came from", "fps": 30.0, "objects": ["mug", "plate"]}

Gaps: ``hand_valid`` covers both ``hand_keypoints`` and ``wrist_pose``. A frame marked invalid
may hold anything, NaN included; a valid frame must be finite and its quaternion unit
(``|norm - 1| <= 1e-3``). ``load_demo`` and ``save_demo`` replace every invalid frame that holds
a non-finite value by a neutral one (zeros; the identity pose for poses), so a loaded ``Demo``
and a written file carry no NaNs. An object that is never valid, or a hand that is never
valid, is an error.

Every problem is reported at once, in one ``InvalidDemoError`` whose lines name the file and
the array or header key, e.g. ``demo.npz: hand_keypoints: non-finite values in 3 valid
frame(s), first 10, 11, 12``. ``save_demo`` writes to a temporary file in the same folder and
renames it over the target, so an interrupted save never leaves a half-written demo.

A demo file is untrusted input. ``load_demo`` reads it with ``demobridge_env.npz_safe``: a
regular file within ``max_demo_file_bytes``, members checked against their ``.npy`` headers
(plain bool/int/float arrays, never pickles) and ``max_demo_array_bytes`` / ``max_frames``
before anything is allocated (``ResourceLimitError`` past a limit), the header JSON nested at
most ``max_nesting_depth`` deep. Numbers must be sane: ``fps`` in (0, 10000], ``t`` at least
1e-4 s between frames and spanning at most ``max_frames`` / 10 s, positions (camera, keypoints,
poses) within 1e4 m of the origin. Messages show values cut to ``max_value_chars`` and at most
``max_problems_listed`` problems.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import DEMO_FORMAT_VERSION, HAND_KEYPOINT_NAMES, NUM_HAND_KEYPOINTS, Demo
from demobridge_env.errors import InvalidDemoError
from demobridge_env.limits import limits
from demobridge_env.npz_safe import (
    capped,
    fatal,
    limit_error,
    load_json,
    read_npz,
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
_MAX_LISTED_FRAMES = 5


class _Problems:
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


def demo_header(demo: Demo) -> dict[str, Any]:
    """The JSON header that ``save_demo`` writes for ``demo``."""
    camera = demo.T_world_camera
    return {
        "format_version": DEMO_FORMAT_VERSION,
        "units": dict(UNITS),
        "keypoint_order": KEYPOINT_ORDER,
        "keypoint_names": list(HAND_KEYPOINT_NAMES),
        "frame": FRAME,
        "camera_pose": {
            "position": camera.position.tolist(),
            "quat_wxyz": camera.quat_wxyz.tolist(),
        },
        "source": demo.source,
        "fps": float(demo.fps),
        "objects": list(demo.object_poses),
    }


def save_demo(demo: Demo, path: str | Path) -> None:
    """Validate ``demo`` and write it to ``path`` atomically (temp file, then ``os.replace``)."""
    validate_demo(demo)
    path = Path(path)
    arrays: dict[str, Any] = _fill_gaps(_demo_arrays(demo), list(demo.object_poses))
    arrays["header"] = np.array(json.dumps(demo_header(demo), allow_nan=False))
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = (os.stat(path).st_mode & 0o777) if path.exists() else 0o644
    # A short prefix: the temp name must not be longer than the target's.
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:32]}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, allow_pickle=False, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_demo(path: str | Path) -> Demo:
    """Read and validate a demo file; raises ``InvalidDemoError`` listing every problem."""
    path = Path(path)
    p = _Problems(str(path))
    arrays = read_npz(path, p.source, p.add)
    header = _check_header(p, arrays)
    names = header.objects if header.objects is not None else _object_names_in(arrays)
    _check_array_names(p, arrays, names, header.objects is not None)
    _check_tracks(p, arrays, names)
    p.raise_if_any()
    if header.camera_pose is None or header.source is None or header.fps is None:
        raise fatal(p.source, "header: unreadable")  # reported above
    filled = _fill_gaps(arrays, names)
    return Demo(
        t=filled["t"],
        hand_keypoints=filled["hand_keypoints"],
        wrist_pose=filled["wrist_pose"],
        object_poses={n: filled[f"object_pose/{n}"] for n in names},
        hand_valid=filled["hand_valid"],
        object_valid={n: filled[f"object_valid/{n}"] for n in names},
        T_world_camera=header.camera_pose,
        source=header.source,
        fps=header.fps,
    )


def demo_problems(demo: Demo, source: str | None = None) -> list[str]:
    """Every problem with an in-memory ``demo`` (empty when it is valid)."""
    p = _Problems(demo.source if source is None else source)
    names = list(demo.object_poses)
    if len(names) > limits().max_objects:
        limit = limits().max_objects
        p.add("object_poses", f"{len(names)} objects, over the limit of {limit} (max_objects)")
    for name in names:
        if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
            p.add(
                "object_poses",
                f"object names are letters, digits, _ . or -, got {short_repr(name)}",
            )
    for name in demo.object_valid:
        if name not in demo.object_poses:
            p.add(
                f"object_valid/{name}",
                f"object {short_repr(name)} has a validity mask but no poses",
            )
    _check_fps(p, "fps", demo.fps)
    if not isinstance(demo.T_world_camera, Pose):
        p.add("T_world_camera", f"must be a Pose, got {type(demo.T_world_camera).__name__}")
    elif np.abs(demo.T_world_camera.position).max() > MAX_ABS_POSITION_M:
        p.add("T_world_camera", f"position beyond {MAX_ABS_POSITION_M:g} m of the origin")
    if not (isinstance(demo.source, str) and _is_plain_text(demo.source)):
        p.add("source", f"must be a string of printable text, got {short_repr(demo.source)}")
    _check_tracks(p, _demo_arrays(demo), names)
    return p.listed()


def validate_demo(demo: Demo, source: str | None = None) -> None:
    """Raise one ``InvalidDemoError`` listing every problem with ``demo``, if it has any."""
    problems = demo_problems(demo, source)
    if problems:
        raise InvalidDemoError(demo.source if source is None else source, problems)


def check_objects(demo: Demo, scene_object_names: Iterable[str]) -> None:
    """Raise ``InvalidDemoError`` if the demo tracks an object that the scene does not have."""
    scene = list(scene_object_names)
    listed = ", ".join(scene) if scene else "(none)"
    problems = [
        f"{demo.source}: object_pose/{name}: object {short_repr(name)} is not in the scene; "
        f"scene objects: {listed}"
        for name in demo.object_poses
        if name not in scene
    ]
    if problems:
        raise InvalidDemoError(demo.source, problems)


def _demo_arrays(demo: Demo) -> dict[str, NDArray[Any]]:
    arrays: dict[str, NDArray[Any]] = {
        "t": np.asarray(demo.t),
        "hand_keypoints": np.asarray(demo.hand_keypoints),
        "wrist_pose": np.asarray(demo.wrist_pose),
        "hand_valid": np.asarray(demo.hand_valid),
    }
    for name, pose in demo.object_poses.items():
        arrays[f"object_pose/{name}"] = np.asarray(pose)
    for name, valid in demo.object_valid.items():
        arrays[f"object_valid/{name}"] = np.asarray(valid)
    return arrays


def _fill_gaps(arrays: Mapping[str, NDArray[Any]], names: Sequence[str]) -> dict[str, NDArray[Any]]:
    """Float64 tracks whose invalid frames holding non-finite values are set to neutral ones."""
    out: dict[str, NDArray[Any]] = {"t": np.array(arrays["t"], dtype=np.float64)}
    tracks: list[tuple[str, str, float | NDArray[np.float64]]]
    tracks = [("hand_keypoints", "hand_valid", 0.0), ("wrist_pose", "hand_valid", IDENTITY_POSE7)]
    tracks += [(f"object_pose/{n}", f"object_valid/{n}", IDENTITY_POSE7) for n in names]
    for key, mask_key, neutral in tracks:
        values = np.array(arrays[key], dtype=np.float64)
        valid = np.array(arrays[mask_key], dtype=bool)
        gap = ~valid & ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
        values[gap] = neutral
        out[key], out[mask_key] = values, valid
    return out


def _check_header(p: _Problems, arrays: Mapping[str, NDArray[Any]]) -> _Header:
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
    if "source" in data and not (isinstance(source, str) and _is_plain_text(source)):
        p.add("header.source", f"must be a string of printable text, got {short_repr(source)}")
        source = None
    fps = _check_fps(p, "header.fps", data["fps"]) if "fps" in data else None
    return _Header(
        objects=_header_objects(p, data["objects"]) if "objects" in data else None,
        camera_pose=_header_pose(p, data["camera_pose"]) if "camera_pose" in data else None,
        source=source if isinstance(source, str) else None,
        fps=fps,
    )


def _header_pose(p: _Problems, raw: Any) -> Pose | None:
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
    p: _Problems, key: str, raw: Any, size: int, max_abs: float
) -> NDArray[np.float64] | None:
    """``size`` JSON numbers, each within ``max_abs``, as floats; reports anything else."""
    if not isinstance(raw, list) or len(raw) != size or not all(_is_number(v) for v in raw):
        p.add(key, f"expected a list of {size} numbers, got {short_repr(raw)}")
        return None
    if not all(abs(v) <= max_abs for v in raw):  # exact for ints of any size
        p.add(key, f"every value must be within +-{max_abs:g}, got {short_repr(raw)}")
        return None
    return np.array([float(v) for v in raw])


def _is_plain_text(text: str) -> bool:
    """Printable and encodable (no lone surrogates), so it can be shown and written back."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return text.isprintable()


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float)


def _header_objects(p: _Problems, raw: Any) -> tuple[str, ...] | None:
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


def _object_names_in(arrays: Mapping[str, NDArray[Any]]) -> tuple[str, ...]:
    names = [key.split("/", 1)[1] for key in arrays if key.startswith(_OBJECT_PREFIXES)]
    return tuple(dict.fromkeys(names))


def _check_array_names(
    p: _Problems, arrays: Mapping[str, NDArray[Any]], names: Sequence[str], names_known: bool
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
            valid = ", ".join(("header", *_TRACK_KEYS, "object_pose/<name>", "object_valid/<name>"))
            p.add(key, f"unknown array; valid arrays: {valid}")


def _check_fps(p: _Problems, key: str, fps: Any) -> float | None:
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


def _check_tracks(p: _Problems, arrays: Mapping[str, NDArray[Any]], names: Sequence[str]) -> None:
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


def _check_time(p: _Problems, t: NDArray[Any] | None) -> int | None:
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
    p: _Problems, arrays: Mapping[str, NDArray[Any]], key: str, num_frames: int | None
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
    p: _Problems,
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
    p: _Problems,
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
