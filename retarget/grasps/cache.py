"""A disk cache of object-frame grasps for objects with mesh parts.

Beside the CoACD hull cache: ``$DEMOBRIDGE_CACHE/grasps`` (default
``~/.cache/demobridge/grasps``). The key hashes the mesh files' contents, every part's
kind, size, scale and pose, the seed and the settings that shape object-frame grasps (not
the ranking weights or the table clearance, which act later). Files are written then
renamed, so a concurrent reader never sees half of one, and the oldest are removed past
``MAX_ENTRIES``. An unreadable entry is warned about and computed again.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from demobridge_env.scene.meshes import hull_cache_dir
from demobridge_env.scene.spec import ObjectSpec
from retarget.grasps.antipodal import ContactPairs
from retarget.grasps.config import GraspConfig
from retarget.grasps.sampling import ObjectFrameGrasps

# Bump when a change to the sampling code changes what it returns for the same key.
CACHE_VERSION = 1
MAX_ENTRIES = 256
_LATE_SETTINGS = ("cache", "table_clearance_m", "angle_weight_m_per_rad",
                  "closing_weight_m_per_rad")  # fmt: skip
_PAIR_FIELDS = ("p1", "n1", "p2", "n2", "width_m")


def grasp_cache_dir() -> Path:
    """``grasps`` beside the hull cache's ``hulls`` folder."""
    return hull_cache_dir().parent / "grasps"


@functools.lru_cache(maxsize=256)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    del mtime_ns, size  # part of the memo key only: a changed file is hashed again
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def cache_key(obj: ObjectSpec, cfg: GraspConfig, seed: int) -> str | None:
    """The entry's name, or None when ``obj`` has no mesh part or a mesh file is unreadable
    (then nothing is cached, and building the geometry reports the file)."""
    parts: list[dict[str, Any]] = []
    for part in obj.parts:
        entry: dict[str, Any] = {
            "kind": part.kind,
            "size": list(part.size),
            "scale": list(part.scale),
            "pose": part.T_object_part.as_array().tolist(),
        }
        path = part.collision_mesh or part.mesh
        if part.kind == "mesh":
            if path is None:
                return None
            try:
                resolved = Path(path).expanduser().resolve()
                stat = resolved.stat()
                entry["file"] = _file_digest(str(resolved), stat.st_mtime_ns, stat.st_size)
            except OSError:
                return None
        parts.append(entry)
    if not any(part.kind == "mesh" for part in obj.parts):
        return None
    settings = {k: v for k, v in asdict(cfg).items() if k not in _LATE_SETTINGS}
    blob = {"version": CACHE_VERSION, "seed": seed, "settings": settings, "parts": parts}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:32]


def read(key: str, cache_dir: Path | None = None) -> ObjectFrameGrasps | None:
    path = (cache_dir or grasp_cache_dir()) / f"{key}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            pairs = ContactPairs(*(np.asarray(data[f], dtype=np.float64) for f in _PAIR_FIELDS))
            grasps = ObjectFrameGrasps(
                pairs=pairs,
                T_object_tcp=np.asarray(data["T_object_tcp"], dtype=np.float64),
                pair=np.asarray(data["pair"], dtype=np.int64),
            )
    except (OSError, KeyError, ValueError, TypeError) as exc:
        warnings.warn(f"ignoring unreadable grasp cache {path}: {exc}", RuntimeWarning,
                      stacklevel=3)  # fmt: skip
        return None
    return grasps


def write(key: str, grasps: ObjectFrameGrasps, cache_dir: Path | None = None) -> None:
    folder = cache_dir or grasp_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {f: getattr(grasps.pairs, f) for f in _PAIR_FIELDS}
    arrays.update(T_object_tcp=grasps.T_object_tcp, pair=grasps.pair)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
        os.replace(tmp, folder / f"{key}.npz")
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _evict(folder)


def _evict(folder: Path) -> None:
    """Remove the oldest entries past ``MAX_ENTRIES`` (another process may race us to it)."""
    entries = []
    for path in folder.glob("*.npz"):
        try:
            entries.append((path.stat().st_mtime_ns, path))
        except FileNotFoundError:
            continue
    for _, path in sorted(entries)[: max(0, len(entries) - MAX_ENTRIES)]:
        path.unlink(missing_ok=True)
