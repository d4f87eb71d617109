"""Stereo recordings in the store folder, their uploads, prompts and ``perceive`` command.

A recording lives in ``STORE/recordings/NAME/``::

    left/ or left.mp4, right/ or right.mp4   the two views (image folders or videos)
    calib.yaml                               the stereo calibration
    hand_landmarks_2d.npz                    optional: 2-D hand landmarks (synthetic backend)
    meshes/OBJECT.obj, OBJECT_collision.obj  optional: library meshes (else: reconstruct)
    prompts.json                             the object prompts the prompt page saves
    perceived/                               what ``demobridge perceive`` wrote
    ui/frameN/                               the segmentation worker's reference frame and masks

Uploads are written through :func:`write_upload`, which refuses a file over the size cap
(and deletes what it wrote), a name that is not a plain name, and an unknown extension.
"""

from __future__ import annotations

import json
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from demobridge.ui.options import BadRequest
from demobridge.ui.paths import PathRefused, check_name
from demobridge_env.json_safe import read_json_file

RECORDINGS = "recordings"
VIDEO_EXT = (".mp4", ".avi", ".mkv", ".mov")
IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp")
MESH_EXT = (".obj", ".stl", ".ply")
SLOTS = ("left", "right", "calib", "landmarks", "mesh")
PERCEIVED = "perceived"


class UploadTooLarge(PathRefused):
    """An upload went over the size cap."""


def recordings_dir(store_root: Path) -> Path:
    return store_root / RECORDINGS


def recording_dir(store_root: Path, name: str) -> Path:
    return recordings_dir(store_root) / check_name(name, "recording name")


def view_spec(rec: Path, side: str) -> str | None:
    """The ``--left``/``--right`` value for one view: a video file or an image folder."""
    for ext in VIDEO_EXT:
        if (rec / f"{side}{ext}").is_file():
            return str(rec / f"{side}{ext}")
    folder = rec / side
    if folder.is_dir() and any(p.suffix.lower() in IMAGE_EXT for p in folder.iterdir()):
        return str(folder)
    return None


def describe(rec: Path) -> dict[str, Any]:
    prompts = rec / "prompts.json"
    perceived = rec / PERCEIVED
    return {
        "name": rec.name,
        "left": view_spec(rec, "left") is not None,
        "right": view_spec(rec, "right") is not None,
        "calib": (rec / "calib.yaml").is_file(),
        "landmarks": (rec / "hand_landmarks_2d.npz").is_file(),
        "meshes": sorted(p.stem for p in (rec / "meshes").glob("*") if _is_visual_mesh(p)),
        "prompts": saved_prompts(rec) if prompts.is_file() else None,
        "perceived": (perceived / "demo.npz").is_file() and (perceived / "scene.yaml").is_file(),
    }


def saved_prompts(rec: Path) -> dict[str, Any]:
    """The recording's ``prompts.json`` as saved, read within the JSON limits."""
    path = rec / "prompts.json"
    try:
        data = read_json_file(path, "prompt file")
    except (OSError, ValueError, RecursionError) as exc:
        raise PathRefused(f"recording {rec.name}: prompts.json is not readable ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("objects"), dict):
        raise PathRefused(f"recording {rec.name}: prompts.json holds no objects; save them again")
    return data


def _is_visual_mesh(path: Path) -> bool:
    return path.suffix.lower() in MESH_EXT and not path.stem.endswith("_collision")


def list_recordings(store_root: Path) -> list[dict[str, Any]]:
    root = recordings_dir(store_root)
    if not root.is_dir():
        return []
    return [
        describe(p) for p in sorted(root.iterdir()) if p.is_dir() and not p.name.startswith(".")
    ]


def upload_target(rec: Path, slot: str, filename: str) -> Path:
    """Where an uploaded file of ``slot`` goes in the recording folder."""
    filename = check_name(filename, "file name")
    ext = Path(filename).suffix.lower()
    if slot in ("left", "right"):
        if ext in VIDEO_EXT:
            return rec / f"{slot}{ext}"
        if ext in IMAGE_EXT:
            return rec / slot / filename
        raise PathRefused(
            f"a {slot} view is a video ({', '.join(VIDEO_EXT)}) or images "
            f"({', '.join(IMAGE_EXT)}); got {filename!r}"
        )
    if slot == "calib":
        if ext not in (".yaml", ".yml", ".json"):
            raise PathRefused(f"a calibration is a .yaml file; got {filename!r}")
        return rec / "calib.yaml"
    if slot == "landmarks":
        if ext != ".npz":
            raise PathRefused(f"hand landmarks are a .npz file; got {filename!r}")
        return rec / "hand_landmarks_2d.npz"
    if slot == "mesh":
        if ext not in MESH_EXT:
            raise PathRefused(f"a mesh is one of {', '.join(MESH_EXT)}; got {filename!r}")
        return rec / "meshes" / filename
    raise PathRefused(f"unknown upload slot {slot!r}; valid: {', '.join(SLOTS)}")


async def write_upload(chunks: AsyncIterator[bytes], target: Path, cap_bytes: int) -> int:
    """Stream ``chunks`` into ``target`` (through a temporary file); :class:`UploadTooLarge`
    past ``cap_bytes``, leaving nothing behind."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f"upload-{target.name}.part")
    written = 0
    try:
        with open(tmp, "wb") as f:
            async for chunk in chunks:
                written += len(chunk)
                if written > cap_bytes:
                    raise UploadTooLarge(
                        f"the upload is over the cap of {cap_bytes / 2**20:.0f} MiB "
                        "(raise it with demobridge ui --max-upload-mb)"
                    )
                f.write(chunk)
        tmp.replace(target)
    finally:
        tmp.unlink(missing_ok=True)
    return written


def save_prompts(rec: Path, frame: int, objects: dict[str, Any]) -> Path:
    """Write ``prompts.json`` for ``perceive --prompts``, checked by the loader it feeds."""
    from perception.masks import load_prompts

    if not isinstance(objects, dict) or not objects:
        raise BadRequest('objects: give at least one object prompt, {"NAME": {"click": [x, y]}}')
    for name in objects:
        check_name(str(name), "object name")
    path = rec / "prompts.json"
    tmp = rec / "prompts.json.part"
    tmp.write_text(json.dumps({"frame": int(frame), "objects": objects}, indent=2))
    try:
        load_prompts(tmp)  # raises PromptError naming what is wrong
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)
    return path


def perceive_args(rec: Path) -> list[str]:
    """``demobridge perceive`` arguments for the recording (after its prompts are saved)."""
    left, right = view_spec(rec, "left"), view_spec(rec, "right")
    missing = [
        what
        for what, ok in (
            ("the left view", left), ("the right view", right),
            ("calib.yaml", (rec / "calib.yaml").is_file()),
            ("prompts.json (save the prompts first)", (rec / "prompts.json").is_file()),
        )
        if not ok
    ]  # fmt: skip
    if missing or left is None or right is None:
        raise PathRefused(f"recording {rec.name} is missing {', '.join(missing)}")
    args = ["perceive", "--left", left, "--right", right, "--calib", str(rec / "calib.yaml"),
            "--prompts", str(rec / "prompts.json"), "--out", str(rec / PERCEIVED)]  # fmt: skip
    objects = saved_prompts(rec)["objects"]
    meshes = {p.stem: p for p in (rec / "meshes").glob("*") if _is_visual_mesh(p)}
    if all(name in meshes for name in objects):
        for name in objects:
            collision = next((p for p in meshes[name].parent.glob(f"{name}_collision.*")), None)
            spec = f"{meshes[name]}" + (f",{collision}" if collision else "")
            args += ["--object", f"{name}={spec}"]
    else:
        args += ["--geometry", "reconstruct"]
    if (rec / "hand_landmarks_2d.npz").is_file():
        args += ["--hands-backend", "synthetic", "--hands-option",
                 f"landmarks_file={rec / 'hand_landmarks_2d.npz'}"]  # fmt: skip
    return args
