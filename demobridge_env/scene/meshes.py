"""Mesh loading (through trimesh) and convex collision hulls (through CoACD, cached on disk).

``load_mesh`` reads OBJ, STL, GLB/glTF or PLY into one triangle mesh (a multi-part file is
concatenated with its scene transforms applied) and scales it. Only the geometry is kept:
materials and textures are dropped, since objects are coloured by their rgba. Meshes are used
in the units and axes the file stores them in; glTF's y-up convention is not converted.

``collision_hulls`` turns a mesh into convex pieces for MuJoCo, which collides meshes by their
convex hulls: a convex (or nearly convex) watertight mesh becomes its hull; anything else is
decomposed by CoACD. A decomposition takes tens of seconds, so results are cached under
``$DEMOBRIDGE_CACHE/hulls`` (default ``~/.cache/demobridge/hulls``), keyed by a hash of the
scaled mesh and the parameters.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from demobridge_env.errors import MeshLoadError

MESH_EXTENSIONS: tuple[str, ...] = (".obj", ".stl", ".glb", ".gltf", ".ply")
CACHE_ENV_VAR = "DEMOBRIDGE_CACHE"
# Bump when the decomposition code changes in a way that invalidates cached hulls.
_HULL_CACHE_VERSION = 2
# Hulls smaller than this (m^3, a 1 mm cube) are dropped: MuJoCo rejects degenerate meshes.
_MIN_HULL_VOLUME_M3 = 1e-9


@dataclass(frozen=True)
class HullParams:
    """Convex decomposition settings. ``convex_ratio``: a watertight mesh whose volume is at
    least this fraction of its hull's is treated as convex and not decomposed."""

    threshold: float = 0.05
    max_hulls: int = 16
    seed: int = 0
    convex_ratio: float = 0.95
    # CoACD's search settings, below its defaults (50, 2000, 20, 150): about 5x faster on the
    # YCB mug (23 s instead of 130 s) with the same hull count and cavity.
    preprocess_resolution: int = 30
    resolution: int = 1000
    mcts_nodes: int = 10
    mcts_iterations: int = 50

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1], got {self.threshold}")
        if self.max_hulls < 1:
            raise ValueError(f"max_hulls must be >= 1, got {self.max_hulls}")
        if not 0.0 < self.convex_ratio <= 1.0:
            raise ValueError(f"convex_ratio must be in (0, 1], got {self.convex_ratio}")


def scale_vector(scale: float | Sequence[float]) -> tuple[float, float, float]:
    """A uniform or per-axis scale as an (sx, sy, sz) tuple."""
    values = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    return (float(values[0]), float(values[1]), float(values[2]))


def load_mesh(path: str | Path, scale: float | Sequence[float] = 1.0) -> trimesh.Trimesh:
    """Load a triangle mesh and scale it; raises ``MeshLoadError`` naming the file and reason."""
    resolved = Path(path).expanduser().resolve()
    if resolved.suffix.lower() not in MESH_EXTENSIONS:
        raise MeshLoadError(
            f"{resolved}: unsupported mesh extension {resolved.suffix!r}; "
            f"valid: {' '.join(MESH_EXTENSIONS)}"
        )
    try:
        stat = resolved.stat()
    except OSError as exc:
        raise MeshLoadError(f"{resolved}: mesh file not found ({exc.strerror})") from exc
    mesh = _load_cached(str(resolved), stat.st_mtime_ns, stat.st_size, scale_vector(scale))
    return mesh.copy()


@functools.lru_cache(maxsize=64)
def _load_cached(
    path: str, mtime_ns: int, size: int, scale: tuple[float, float, float]
) -> trimesh.Trimesh:
    del mtime_ns, size  # part of the cache key only: a changed file is read again
    try:
        loaded = trimesh.load(path)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise MeshLoadError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    if isinstance(loaded, trimesh.Scene):
        if not loaded.geometry:
            raise MeshLoadError(f"{path}: the file holds no geometry")
        loaded = loaded.to_mesh()
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshLoadError(f"{path}: not a triangle mesh (got {type(loaded).__name__})")
    if len(loaded.faces) == 0:
        raise MeshLoadError(f"{path}: the mesh has no faces")
    if not np.all(np.isfinite(loaded.vertices)):
        raise MeshLoadError(f"{path}: the mesh has non-finite vertices")
    # Geometry only: drop materials and textures (objects are coloured by rgba), and merge the
    # vertices that texture seams had split.
    mesh = trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=True)
    mesh.apply_scale(scale)
    return mesh


def hull_cache_dir() -> Path:
    """Where decompositions are cached: ``$DEMOBRIDGE_CACHE/hulls`` or ``~/.cache/demobridge``."""
    root = os.environ.get(CACHE_ENV_VAR)
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "demobridge"
    return base / "hulls"


def collision_hulls(
    mesh: trimesh.Trimesh,
    params: HullParams | None = None,
    cache_dir: Path | None = None,
) -> list[trimesh.Trimesh]:
    """Convex pieces whose union approximates ``mesh`` (at most ``params.max_hulls``).

    ``cache_dir`` defaults to ``hull_cache_dir()``. CoACD failures fall back to the single
    convex hull with a warning.
    """
    params = params if params is not None else HullParams()
    if _is_nearly_convex(mesh, params.convex_ratio):
        return [mesh.convex_hull]
    cache_path = (cache_dir if cache_dir is not None else hull_cache_dir()) / (
        _cache_key(mesh, params) + ".npz"
    )
    hulls = _read_cache(cache_path)
    if hulls is None:
        hulls = _decompose(mesh, params)
        _write_cache(cache_path, hulls)
    return hulls


def _is_nearly_convex(mesh: trimesh.Trimesh, convex_ratio: float) -> bool:
    # Volume is only meaningful for a closed surface; open or self-overlapping ones decompose.
    if not mesh.is_watertight:
        return False
    hull_volume = float(mesh.convex_hull.volume)
    return hull_volume > 0.0 and float(mesh.volume) / hull_volume >= convex_ratio


def _cache_key(mesh: trimesh.Trimesh, params: HullParams) -> str:
    digest = hashlib.sha256()
    digest.update(json.dumps({"version": _HULL_CACHE_VERSION, **asdict(params)}).encode())
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()[:32]


def _decompose(mesh: trimesh.Trimesh, params: HullParams) -> list[trimesh.Trimesh]:
    import coacd  # deferred: importing it is slow and most scenes use convex parts only

    coacd.set_log_level("error")
    try:
        parts = coacd.run_coacd(
            coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
            threshold=params.threshold,
            max_convex_hull=params.max_hulls,
            preprocess_resolution=params.preprocess_resolution,
            resolution=params.resolution,
            mcts_nodes=params.mcts_nodes,
            mcts_iterations=params.mcts_iterations,
            seed=params.seed,
        )
    except Exception as exc:  # CoACD raises RuntimeError and others from C++
        warnings.warn(
            f"CoACD failed ({type(exc).__name__}: {exc}); using the single convex hull",
            RuntimeWarning,
            stacklevel=3,
        )
        return [mesh.convex_hull]
    # CoACD remeshes on a voxel grid, which dilates thin shapes by up to a voxel; clamping
    # to the input's bounds keeps the hulls from reaching past it (e.g. below its base).
    lo, hi = mesh.bounds
    hulls = [trimesh.convex.convex_hull(np.clip(np.asarray(v), lo, hi)) for v, _ in parts]
    hulls = [h for h in hulls if h.volume > _MIN_HULL_VOLUME_M3]
    if not hulls:
        warnings.warn(
            "CoACD returned no usable hull; using the single convex hull",
            RuntimeWarning,
            stacklevel=3,
        )
        return [mesh.convex_hull]
    return hulls


def _read_cache(path: Path) -> list[trimesh.Trimesh] | None:
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            count = int(data["count"])
            arrays = [(data[f"v{i}"], data[f"f{i}"]) for i in range(count)]
    except (OSError, KeyError, ValueError) as exc:
        warnings.warn(f"ignoring unreadable hull cache {path}: {exc}", RuntimeWarning, stacklevel=3)
        return None
    return [trimesh.Trimesh(v, f, process=False) for v, f in arrays]


def _write_cache(path: Path, hulls: list[trimesh.Trimesh]) -> None:
    arrays: dict[str, Any] = {"count": np.array(len(hulls))}
    for i, hull in enumerate(hulls):
        arrays[f"v{i}"] = np.asarray(hull.vertices, dtype=np.float64)
        arrays[f"f{i}"] = np.asarray(hull.faces, dtype=np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Write then rename, so a concurrent reader never sees a half-written file.
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
