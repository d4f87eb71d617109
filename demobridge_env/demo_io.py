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
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import DEMO_FORMAT_VERSION, HAND_KEYPOINT_NAMES, NUM_HAND_KEYPOINTS, Demo
from demobridge_env.errors import InvalidDemoError
from demobridge_env.pose import QUAT_UNIT_TOL, Pose
from demobridge_env.scene.fields import NAME_PATTERN

SUPPORTED_FORMAT_VERSIONS: tuple[int, ...] = (DEMO_FORMAT_VERSION,)
UNITS = {"length": "m", "time": "s", "quaternion": "wxyz"}
KEYPOINT_ORDER = "mediapipe_hand_21"
FRAME = "world"
IDENTITY_POSE7 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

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
_READ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)


class _Problems:
    """Problem lines ``"<source>: <key>: <message>"``, raised together as one error."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.lines: list[str] = []
        self.keys: set[str] = set()

    def add(self, key: str, message: str) -> None:
        self.keys.add(key)
        self.lines.append(f"{self.source}: {key}: {message}")

    def missing(self, key: str, message: str = "missing") -> None:
        """Report a missing key, unless it is absent because it could not be read."""
        if key not in self.keys:
            self.add(key, message)

    def raise_if_any(self) -> None:
        if self.lines:
            raise InvalidDemoError(self.source, self.lines)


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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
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
    arrays = _read_npz(path, p)
    header = _check_header(p, arrays)
    names = header.objects if header.objects is not None else _object_names_in(arrays)
    _check_array_names(p, arrays, names, header.objects is not None)
    _check_tracks(p, arrays, names)
    p.raise_if_any()
    if header.camera_pose is None or header.source is None or header.fps is None:
        raise InvalidDemoError(p.source, [f"{p.source}: header: unreadable"])  # checked above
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
    for name in names:
        if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
            p.add("object_poses", f"object names are letters, digits, _ . or -, got {name!r}")
    for name in demo.object_valid:
        if name not in demo.object_poses:
            p.add(f"object_valid/{name}", f"object {name!r} has a validity mask but no poses")
    _check_fps(p, "fps", demo.fps)
    if not isinstance(demo.T_world_camera, Pose):
        p.add("T_world_camera", f"must be a Pose, got {type(demo.T_world_camera).__name__}")
    if not isinstance(demo.source, str):
        p.add("source", f"must be a string, got {demo.source!r}")
    _check_tracks(p, _demo_arrays(demo), names)
    return p.lines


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
        f"{demo.source}: object_pose/{name}: object {name!r} is not in the scene; "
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


def _read_npz(path: Path, p: _Problems) -> dict[str, NDArray[Any]]:
    """Every array in the archive; raises at once if the file is missing or not an ``.npz``."""
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "no such file"
        raise InvalidDemoError(p.source, [f"{p.source}: {what}"])
    try:
        archive = np.load(path, allow_pickle=False)
    except _READ_ERRORS as exc:
        raise InvalidDemoError(
            p.source, [f"{p.source}: not a valid .npz demo file: {exc}"]
        ) from exc
    if not isinstance(archive, np.lib.npyio.NpzFile):
        kind = "a single .npy array" if isinstance(archive, np.ndarray) else type(archive).__name__
        raise InvalidDemoError(p.source, [f"{p.source}: not an .npz archive but {kind}"])
    arrays: dict[str, NDArray[Any]] = {}
    with archive:
        for key in archive.files:
            try:
                arrays[key] = archive[key]
            except _READ_ERRORS as exc:
                p.add(key, f"cannot read the array (corrupt or pickled data): {exc}")
    return arrays


def _check_header(p: _Problems, arrays: Mapping[str, NDArray[Any]]) -> _Header:
    raw = arrays.get("header")
    if raw is None:
        p.missing("header", "missing: a 0-d string array holding the JSON header")
        return _Header()
    if raw.ndim != 0 or raw.dtype.kind != "U":
        p.add("header", f"expected a 0-d string array, got {_describe(raw)}")
        return _Header()
    try:
        data = json.loads(str(raw[()]))
    except json.JSONDecodeError as exc:
        p.add("header", f"not valid JSON: {exc}")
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
        p.add("header.format_version", f"unsupported version {version!r}; supported: {supported}")
    for key, expected in (("units", UNITS), ("keypoint_order", KEYPOINT_ORDER), ("frame", FRAME)):
        if key in data and data[key] != expected:
            p.add(f"header.{key}", f"must be {expected!r}, got {data[key]!r}")
    if "keypoint_names" in data and data["keypoint_names"] != list(HAND_KEYPOINT_NAMES):
        p.add(
            "header.keypoint_names",
            f"must be the {NUM_HAND_KEYPOINTS} MediaPipe names "
            f"{', '.join(HAND_KEYPOINT_NAMES)}; got {data['keypoint_names']!r}",
        )
    source = data.get("source")
    if "source" in data and not isinstance(source, str):
        p.add("header.source", f"must be a string, got {source!r}")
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
            f"expected {{position: [x, y, z], quat_wxyz: [w, x, y, z]}}, got {raw!r}",
        )
        return None
    try:
        return Pose(
            np.asarray(raw["position"], dtype=float), np.asarray(raw["quat_wxyz"], dtype=float)
        )
    except (ValueError, TypeError) as exc:
        p.add("header.camera_pose", str(exc))
        return None


def _header_objects(p: _Problems, raw: Any) -> tuple[str, ...] | None:
    if not isinstance(raw, list):
        p.add("header.objects", f"expected a list of object names, got {raw!r}")
        return None
    names = tuple(n for n in raw if isinstance(n, str) and NAME_PATTERN.fullmatch(n))
    for i, name in enumerate(raw):
        if name not in names:
            p.add(
                f"header.objects[{i}]", f"must be a name of letters, digits, _ . or -, got {name!r}"
            )
        elif raw.index(name) != i:
            p.add(f"header.objects[{i}]", f"duplicate object name {name!r}")
    return tuple(dict.fromkeys(names))


def _object_names_in(arrays: Mapping[str, NDArray[Any]]) -> tuple[str, ...]:
    names = [key.split("/", 1)[1] for key in arrays if key.startswith(_OBJECT_PREFIXES)]
    return tuple(dict.fromkeys(names))


def _check_array_names(
    p: _Problems, arrays: Mapping[str, NDArray[Any]], names: Sequence[str], names_known: bool
) -> None:
    expected = {"header", *_TRACK_KEYS}
    expected.update(f"{prefix}{n}" for prefix in _OBJECT_PREFIXES for n in names)
    listed = ", ".join(names) if names else "(none)"
    for key in arrays:
        if key in expected:
            continue
        if key.startswith(_OBJECT_PREFIXES) and names_known:
            name = key.split("/", 1)[1]
            p.add(key, f"object {name!r} is not listed in header.objects (listed: {listed})")
        else:
            valid = ", ".join(("header", *_TRACK_KEYS, "object_pose/<name>", "object_valid/<name>"))
            p.add(key, f"unknown array; valid arrays: {valid}")


def _check_fps(p: _Problems, key: str, fps: Any) -> float | None:
    if isinstance(fps, bool) or not isinstance(fps, int | float | np.number):
        p.add(key, f"must be a number, got {fps!r}")
        return None
    if not np.isfinite(fps) or fps <= 0:
        p.add(key, f"must be > 0, got {fps!r}")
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
            p.add(f"object_valid/{name}", f"no valid frame: object {name!r} is never tracked")


def _check_time(p: _Problems, t: NDArray[Any] | None) -> int | None:
    """The frame count ``T`` from ``t``, or ``None`` if ``t`` is missing or not 1-D."""
    if t is None:
        p.missing("t")
        return None
    if t.dtype.kind not in "fiu" or t.ndim != 1:
        p.add("t", f"expected shape (T,) of real numbers, got {_describe(t)}")
        return None
    if len(t) < 2:
        p.add("t", f"a demo needs at least 2 frames, got {len(t)}")
    finite = np.isfinite(t)
    if not finite.all():
        p.add("t", f"non-finite values in {_frames(~finite)}")
    elif (bad := np.diff(t) <= 0).any():
        p.add("t", f"must be strictly increasing; it is not at {_frames(np.r_[False, bad])}")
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
    flat = values.reshape(len(values), -1)
    finite = np.all(np.isfinite(flat), axis=1, keepdims=False).astype(bool)
    if (bad := valid & ~finite).any():
        p.add(key, f"non-finite values in {_frames(bad, 'valid ')}")
    if is_pose:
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
