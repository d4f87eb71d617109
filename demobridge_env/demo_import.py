"""Importers: hand and object tracks produced by other tools, mapped into a world-frame ``Demo``.

``load_hamer_foundationpose`` reads a HaMeR-style hand track and FoundationPose-style object
tracks, all in the CAMERA frame (metres, quaternions (w, x, y, z)), and maps them to the world
frame with ``T_world_camera``.

Hand track, one JSON file: a list of frames, each with exactly these keys::

    [{"frame": 0, "keypoints_3d": [[x, y, z], ...],     # 21 rows, MediaPipe joint order
      "wrist_pose": [x, y, z, qw, qx, qy, qz]},         # optional: T_camera_wrist
     {"frame": 1, "keypoints_3d": null},                # hand not detected: an invalid frame
     ...]

Without a ``wrist_pose`` (key absent or null) the wrist pose is estimated from the keypoints:
origin at keypoint 0 (wrist), z from the wrist towards keypoint 9 (middle MCP), x from keypoint
5 (index MCP) towards keypoint 17 (pinky MCP) made orthogonal to z, and y = z × x.

Object tracks, one file per object (``object_paths`` maps the object name to its file), each
frame a 4x4 homogeneous ``T_camera_object``:

- ``.json``: ``[{"frame": 0, "pose": [[r00, r01, r02, x], ..., [0, 0, 0, 1]]},
  {"frame": 1, "pose": null}, ...]``; a null pose is an invalid frame.
- ``.npz``: ``poses`` ``(N, 4, 4)`` float, row ``i`` is frame ``i``; optional ``valid``
  ``(N,)`` bool (default all True). Rows marked invalid may hold anything, NaN included.

Frame ``i`` is at ``t = i / fps``. The demo has ``T = 1 +`` the largest frame index in any
file; a frame that a file does not list is invalid in that track. Every problem in the inputs
is reported at once, in one ``InvalidDemoError`` whose lines name the file and the entry.

The track files are untrusted input and read within the limits of ``demobridge_env.limits``:
regular files of at most ``max_demo_file_bytes`` (``max_json_file_bytes`` for JSON), JSON
through ``demobridge_env.json_safe`` (``max_nesting_depth``, ``max_json_values``), frame
indices below ``max_frames``, ``.npz`` files through ``demobridge_env.npz_safe``, every
number finite and within 1e4 (metres for positions).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from demobridge_env.demo import NUM_HAND_KEYPOINTS, Demo
from demobridge_env.demo_io import IDENTITY_POSE7, MAX_ABS_POSITION_M, MAX_FPS, validate_demo
from demobridge_env.errors import InvalidDemoError
from demobridge_env.json_safe import load_json
from demobridge_env.limits import check_file_size, limits
from demobridge_env.npz_safe import (
    capped,
    limit_error,
    open_input,
    read_npz,
    short_repr,
    shorten,
)
from demobridge_env.pose import Pose
from demobridge_env.scene.fields import NAME_PATTERN

_HAND_KEYS = ("frame", "keypoints_3d", "wrist_pose")
_OBJECT_KEYS = ("frame", "pose")
_RIGID_TOL = 1e-3
_DEGENERATE_M = 1e-4  # shorter hand vectors than this give no wrist orientation
_WRIST, _INDEX_MCP, _MIDDLE_MCP, _PINKY_MCP = 0, 5, 9, 17

_HandFrame = tuple[NDArray[np.float64], NDArray[np.float64] | None]  # keypoints, wrist pose


def load_hamer_foundationpose(
    hand_path: str | Path,
    object_paths: Mapping[str, str | Path],
    fps: float,
    T_world_camera: Pose,
) -> Demo:
    """Build a world-frame ``Demo`` from camera-frame hand and object tracks (see the module)."""
    hand_path = Path(hand_path)
    source = str(hand_path)
    problems: list[str] = []
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= MAX_FPS:
        problems.append(
            f"{source}: fps: must be a number in (0, {MAX_FPS:g}], got {short_repr(fps)}"
        )
    if (
        not isinstance(T_world_camera, Pose)
        or np.abs(T_world_camera.position).max() > MAX_ABS_POSITION_M
    ):
        problems.append(
            f"{source}: T_world_camera: must be a Pose within {MAX_ABS_POSITION_M:g} m of the "
            f"origin, got {short_repr(T_world_camera)}"
        )
    listed: set[int] = set()  # every frame index that any file lists, tracked or not
    hand = _read_hand(hand_path, problems, listed)
    objects: dict[str, dict[int, NDArray[np.float64]]] = {}
    for name, path in object_paths.items():
        if not NAME_PATTERN.fullmatch(name):
            problems.append(
                f"{path}: object name must be letters, digits, _ . or -, got {short_repr(name)}"
            )
        objects[name] = _read_object(Path(path), problems, listed)
    if not problems and not listed:
        problems.append(f"{source}: no frames in any track")
    if problems:
        raise InvalidDemoError(source, capped(source, problems))

    num_frames = max(listed) + 1
    hand_valid = np.zeros(num_frames, dtype=bool)
    keypoints_cam = np.zeros((num_frames, NUM_HAND_KEYPOINTS, 3))
    for frame, (keypoints, _) in hand.items():
        hand_valid[frame], keypoints_cam[frame] = True, keypoints
    keypoints = T_world_camera.transform_points(keypoints_cam.reshape(-1, 3)).reshape(
        keypoints_cam.shape
    )
    keypoints[~hand_valid] = 0.0
    wrist = _wrist_poses(hand, keypoints, T_world_camera, hand_path, problems)
    if not hand_valid.any():
        problems.append(f"{source}: no frame has keypoints: the hand is never tracked")
    object_poses, object_valid = {}, {}
    for name, track in objects.items():
        object_poses[name], object_valid[name] = _world_poses(track, num_frames, T_world_camera)
        if not track:
            problems.append(
                f"{object_paths[name]}: no valid pose: {short_repr(name)} is never tracked"
            )
    if problems:
        raise InvalidDemoError(source, capped(source, problems))
    demo = Demo(
        t=np.arange(num_frames) / float(fps),
        hand_keypoints=keypoints,
        wrist_pose=wrist,
        object_poses=object_poses,
        hand_valid=hand_valid,
        object_valid=object_valid,
        T_world_camera=T_world_camera,
        source=f"hamer+foundationpose:{source}",
        fps=float(fps),
    )
    validate_demo(demo, source)
    return demo


def estimate_wrist_pose(
    hand_keypoints: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Wrist poses ``(N, 7)`` from keypoints ``(N, 21, 3)``, and ``(N,)`` which are well defined.

    Origin at the wrist keypoint, z towards the middle MCP, x from the index MCP towards the
    pinky MCP orthogonalised against z, y = z × x. Degenerate frames get the identity pose.
    """
    kp = np.asarray(hand_keypoints, dtype=np.float64).reshape(-1, NUM_HAND_KEYPOINTS, 3)
    z = kp[:, _MIDDLE_MCP] - kp[:, _WRIST]
    z_len = np.linalg.norm(z, axis=1)
    z = z / np.maximum(z_len, _DEGENERATE_M)[:, None]
    x = kp[:, _PINKY_MCP] - kp[:, _INDEX_MCP]
    x = x - np.sum(x * z, axis=1)[:, None] * z
    x_len = np.linalg.norm(x, axis=1)
    x = x / np.maximum(x_len, _DEGENERATE_M)[:, None]
    ok = (z_len > _DEGENERATE_M) & (x_len > _DEGENERATE_M)
    rotations = np.stack([x, np.cross(z, x), z], axis=-1)  # columns are the wrist axes
    poses = np.tile(IDENTITY_POSE7, (len(kp), 1))
    for i in np.flatnonzero(ok):
        mujoco.mju_mat2Quat(poses[i, 3:], np.ascontiguousarray(rotations[i]).reshape(-1))
        poses[i, :3] = kp[i, _WRIST]
    return poses, ok


def _wrist_poses(
    hand: Mapping[int, _HandFrame],
    keypoints_world: NDArray[np.float64],
    T_world_camera: Pose,
    hand_path: Path,
    problems: list[str],
) -> NDArray[np.float64]:
    wrist = np.tile(IDENTITY_POSE7, (len(keypoints_world), 1))
    estimate = [frame for frame, (_, given) in hand.items() if given is None]
    for frame, (_, given) in hand.items():
        if given is not None:
            wrist[frame] = (T_world_camera @ Pose.from_array(given)).as_array()
    if estimate:
        estimated, ok = estimate_wrist_pose(keypoints_world[estimate])
        wrist[estimate] = estimated
        if not ok.all():
            bad = ", ".join(str(f) for f in np.asarray(estimate)[~ok][:5])
            problems.append(
                f"{hand_path}: {int((~ok).sum())} frame(s), first {bad}: cannot estimate the "
                "wrist orientation (wrist, index, middle and pinky MCP coincide or are "
                "collinear); give wrist_pose"
            )
    return wrist


def _world_poses(
    track: Mapping[int, NDArray[np.float64]], num_frames: int, T_world_camera: Pose
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    poses = np.tile(IDENTITY_POSE7, (num_frames, 1))
    valid = np.zeros(num_frames, dtype=bool)
    T_wc = T_world_camera.as_matrix()
    for frame, T_camera_object in track.items():
        poses[frame] = Pose.from_matrix(T_wc @ T_camera_object).as_array()
        valid[frame] = True
    return poses, valid


def _read_json(path: Path, problems: list[str]) -> tuple[bool, Any]:
    """``(True, data)``, or ``(False, None)`` after reporting why the file cannot be read."""
    try:
        with open_input(path, str(path), "track file") as f:
            size = os.fstat(f.fileno()).st_size
            check_file_size(path, size, "max_json_file_bytes", "the JSON track file")
            data = f.read(limits().max_json_file_bytes + 1)  # it may have grown since
        check_file_size(path, len(data), "max_json_file_bytes", "the JSON track file")
        return True, load_json(data.decode("utf-8"), str(path), "track")
    except InvalidDemoError as exc:  # missing, a folder, a device
        problems.extend(exc.problems)
    except UnicodeDecodeError as exc:
        problems.append(f"{path}: cannot read the file: not UTF-8 text ({exc.reason})")
    except OSError as exc:
        problems.append(f"{path}: cannot read the file: {shorten(str(exc))}")
    except json.JSONDecodeError as exc:
        problems.append(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}")
    except (ValueError, RecursionError) as exc:  # a huge or non-finite number
        problems.append(f"{path}: invalid JSON: {shorten(str(exc))}")
    return False, None


def _entries(
    path: Path, keys: tuple[str, ...], problems: list[str], listed: set[int]
) -> list[tuple[int, dict[str, Any]]]:
    """``(frame, entry)`` for each well-formed entry of a JSON list of frames; adds to listed."""
    ok, data = _read_json(path, problems)
    if not ok:
        return []
    if not isinstance(data, list):
        problems.append(f"{path}: expected a JSON list of frames, got {type(data).__name__}")
        return []
    if len(data) > limits().max_frames:  # each frame is listed at most once
        raise limit_error(str(path), "the number of listed frames", len(data), "max_frames")
    seen: set[int] = set()
    out: list[tuple[int, dict[str, Any]]] = []
    for i, entry in enumerate(data):
        where = f"{path}: [{i}]"
        if not isinstance(entry, dict):
            problems.append(f"{where}: expected an object with keys {', '.join(keys)}")
            continue
        unknown = [k for k in entry if k not in keys]
        if unknown:
            problems.append(
                f"{where}: unknown key(s) {short_repr(unknown)}; valid keys: {', '.join(keys)}"
            )
        frame = entry.get("frame")
        if isinstance(frame, bool) or not isinstance(frame, int) or frame < 0:
            problems.append(f"{where}.frame: must be an integer >= 0, got {short_repr(frame)}")
        elif frame >= limits().max_frames:
            raise limit_error(f"{where}.frame", "the frame index", frame, "max_frames")
        elif frame in seen:
            problems.append(f"{where}.frame: frame {frame} is listed twice")
        elif not unknown:
            seen.add(frame)
            listed.add(frame)
            out.append((frame, entry))
    return out


def _numbers(raw: Any, shape: tuple[int, ...], where: str, problems: list[str]) -> Any:
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except OverflowError:
        problems.append(f"{where}: values beyond {MAX_ABS_POSITION_M:g} (metres for positions)")
        return None
    except (ValueError, TypeError):
        arr = None
    if arr is None or arr.shape != shape:
        got = short_repr(raw)
        problems.append(f"{where}: expected an array of shape {shape} of numbers, got {got}")
        return None
    if not np.isfinite(arr).all():
        problems.append(f"{where}: non-finite values; mark a missing frame with null instead")
        return None
    if np.abs(arr).max(initial=0.0) > MAX_ABS_POSITION_M:
        problems.append(f"{where}: values beyond {MAX_ABS_POSITION_M:g} (metres for positions)")
        return None
    return arr


def _read_hand(path: Path, problems: list[str], listed: set[int]) -> dict[int, _HandFrame]:
    hand: dict[int, _HandFrame] = {}
    for frame, entry in _entries(path, _HAND_KEYS, problems, listed):
        where = f"{path}: frame {frame}"
        raw_keypoints, raw_wrist = entry.get("keypoints_3d"), entry.get("wrist_pose")
        if raw_keypoints is None:
            if raw_wrist is not None:
                problems.append(f"{where}: wrist_pose given but keypoints_3d is null")
            continue
        shape = (NUM_HAND_KEYPOINTS, 3)
        keypoints = _numbers(raw_keypoints, shape, f"{where}.keypoints_3d", problems)
        wrist = (
            None
            if raw_wrist is None
            else _numbers(raw_wrist, (7,), f"{where}.wrist_pose", problems)
        )
        if wrist is not None and abs(np.linalg.norm(wrist[3:]) - 1.0) > _RIGID_TOL:
            norm = np.linalg.norm(wrist[3:])
            problems.append(f"{where}.wrist_pose: quaternion must be unit, got norm {norm:.6f}")
        elif keypoints is not None and (raw_wrist is None or wrist is not None):
            hand[frame] = (keypoints, wrist)
    return hand


def _read_object(
    path: Path, problems: list[str], listed: set[int]
) -> dict[int, NDArray[np.float64]]:
    """Valid frames of one object track: frame -> ``T_camera_object`` (4, 4)."""
    if path.suffix == ".json":
        track: dict[int, NDArray[np.float64]] = {}
        for frame, entry in _entries(path, _OBJECT_KEYS, problems, listed):
            if entry.get("pose") is not None:
                mat = _numbers(entry["pose"], (4, 4), f"{path}: frame {frame}.pose", problems)
                if mat is not None and _rigid(mat[None], f"{path}: pose", problems, [frame]):
                    track[frame] = mat
        return track
    if path.suffix == ".npz":
        return _read_object_npz(path, problems, listed)
    problems.append(f"{path}: unsupported object track file type; expected .json or .npz")
    return {}


def _read_object_npz(
    path: Path, problems: list[str], listed: set[int]
) -> dict[int, NDArray[np.float64]]:
    unreadable: list[str] = []
    try:
        arrays = read_npz(
            path,
            str(path),
            lambda key, msg: unreadable.append(f"{path}: {key}: {msg}"),
            what="object track",
        )
    except InvalidDemoError as exc:  # missing, or not an .npz at all
        problems.extend(exc.problems)
        return {}
    if unreadable:
        problems.extend(unreadable)
        return {}
    unknown = sorted(set(arrays) - {"poses", "valid"})
    if unknown:
        problems.append(f"{path}: unknown array(s) {unknown}; valid arrays: poses, valid")
    poses = arrays.get("poses")
    if (
        poses is None
        or poses.dtype.kind not in "fiu"
        or poses.ndim != 3
        or poses.shape[1:] != (4, 4)
    ):
        got = "nothing" if poses is None else f"shape {poses.shape} of dtype {poses.dtype}"
        problems.append(f"{path}: poses: expected shape (N, 4, 4) of numbers, got {got}")
        return {}
    valid = arrays.get("valid", np.ones(len(poses), dtype=bool))
    if valid.dtype != np.bool_ or valid.shape != (len(poses),):
        got = f"shape {valid.shape} of dtype {valid.dtype}"
        problems.append(f"{path}: valid: expected shape ({len(poses)},) of bool, got {got}")
        return {}
    listed.update(range(len(poses)))
    frames = np.flatnonzero(valid)
    mats = np.asarray(poses[frames], dtype=np.float64)
    if not _rigid(mats, f"{path}: poses", problems, frames):
        return {}
    return {int(f): mat for f, mat in zip(frames, mats, strict=True)}


def _rigid(
    mats: NDArray[np.float64], where: str, problems: list[str], frames: ArrayLike | None = None
) -> bool:
    """Whether every ``(N, 4, 4)`` matrix is a finite rigid transform; reports the others."""
    R = mats[:, :3, :3]
    finite = np.all(np.isfinite(mats), axis=(1, 2)).astype(bool)
    safe = np.where(finite[:, None, None], R, np.eye(3))
    with np.errstate(over="ignore", invalid="ignore"):  # huge entries: not orthonormal
        error = np.abs(np.swapaxes(safe, 1, 2) @ safe - np.eye(3)).max(axis=(1, 2))
        rigid = (error <= _RIGID_TOL) & (np.linalg.det(safe) > 0)
    bottom = np.abs(np.where(finite[:, None], mats[:, 3], 0.0) - [0, 0, 0, 1]).max(axis=1)
    reach = np.abs(np.where(finite[:, None], mats[:, :3, 3], 0.0)).max(axis=1)
    rigid &= bottom <= _RIGID_TOL
    bad = ~(finite & rigid & (reach <= MAX_ABS_POSITION_M))
    if bad.any():
        index = np.arange(len(mats)) if frames is None else np.asarray(frames)
        first = ", ".join(str(int(f)) for f in index[bad][:5])
        problems.append(
            f"{where}: {int(bad.sum())} pose(s) not a finite rigid transform (rotation "
            f"orthonormal with det +1, last row 0 0 0 1, translation within "
            f"{MAX_ABS_POSITION_M:g} m), first frame(s) {first}"
        )
    return not bad.any()
