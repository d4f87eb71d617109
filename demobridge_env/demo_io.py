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
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import DEMO_FORMAT_VERSION, HAND_KEYPOINT_NAMES, Demo
from demobridge_env.demo_checks import (  # noqa: F401 (re-exported)
    FRAME,
    IDENTITY_POSE7,
    KEYPOINT_ORDER,
    MAX_ABS_POSITION_M,
    MAX_FPS,
    MIN_FRAME_STEP_S,
    SUPPORTED_FORMAT_VERSIONS,
    UNITS,
    Problems,
    check_array_names,
    check_fps,
    check_header,
    check_tracks,
    is_plain_text,
    member_problem,
    object_names_in,
)
from demobridge_env.errors import InvalidDemoError
from demobridge_env.limits import limits
from demobridge_env.npz_safe import (
    fatal,
    read_npz,
    short_repr,
)
from demobridge_env.pose import Pose
from demobridge_env.scene.fields import NAME_PATTERN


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
    p = Problems(str(path))
    arrays = read_npz(path, p.source, p.add, check_member=member_problem)
    header = check_header(p, arrays)
    names = header.objects if header.objects is not None else object_names_in(arrays)
    check_array_names(p, arrays, names, header.objects is not None)
    check_tracks(p, arrays, names)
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
    p = Problems(demo.source if source is None else source)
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
    check_fps(p, "fps", demo.fps)
    if not isinstance(demo.T_world_camera, Pose):
        p.add("T_world_camera", f"must be a Pose, got {type(demo.T_world_camera).__name__}")
    elif np.abs(demo.T_world_camera.position).max() > MAX_ABS_POSITION_M:
        p.add("T_world_camera", f"position beyond {MAX_ABS_POSITION_M:g} m of the origin")
    if not (isinstance(demo.source, str) and is_plain_text(demo.source)):
        p.add("source", f"must be a string of printable text, got {short_repr(demo.source)}")
    check_tracks(p, _demo_arrays(demo), names)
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
