"""Mesh loading (through trimesh) and convex collision hulls (through CoACD, cached on disk).

``load_mesh`` reads OBJ, STL, GLB/glTF or PLY into one triangle mesh (a multi-part file is
concatenated with its scene transforms applied) and scales it. Only the geometry is kept:
materials and textures are dropped, since objects are coloured by their rgba. Meshes are used
in the units and axes the file stores them in; glTF's y-up convention is not converted.
A file over ``max_mesh_file_bytes`` or with more than ``max_mesh_vertices`` vertices is
refused (``ResourceLimitError``), and so is one whose scaled vertices reach beyond
``MAX_VERTEX_M``; an unreadable, empty or non-finite one is a ``MeshLoadError``.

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
import stat
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import QhullError

from demobridge_env.errors import MeshLoadError, ResourceLimitError
from demobridge_env.limits import check_file_size, limit_hint, limits

MESH_EXTENSIONS: tuple[str, ...] = (".obj", ".stl", ".glb", ".gltf", ".ply")
CACHE_ENV_VAR = "DEMOBRIDGE_CACHE"
# Bump when the decomposition code changes in a way that invalidates cached hulls.
_HULL_CACHE_VERSION = 2
# Hulls smaller than this (m^3, a 1 mm cube) are dropped: MuJoCo rejects degenerate meshes.
_MIN_HULL_VOLUME_M3 = 1e-9
# A collision mesh whose convex hull holds less than this (m^3, MuJoCo's mjMINVAL) is flat.
_MIN_SOLID_VOLUME_M3 = 1e-15
# Scaled mesh vertices must lie within this of the part frame's origin (m).
MAX_VERTEX_M = 1e4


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
    try:
        resolved = Path(path).expanduser().resolve()
        info = resolved.stat()
    except (OSError, RuntimeError, ValueError) as exc:  # a loop, a long name, a NUL byte
        raise MeshLoadError(f"{str(path)[:300]}: mesh file not found ({exc})") from exc
    if resolved.suffix.lower() not in MESH_EXTENSIONS:
        raise MeshLoadError(
            f"{resolved}: unsupported mesh extension {resolved.suffix[:40]!r}; "
            f"valid: {' '.join(MESH_EXTENSIONS)}"
        )
    if not stat.S_ISREG(info.st_mode):
        raise MeshLoadError(f"{resolved}: not a regular file")
    check_file_size(resolved, info.st_size, "max_mesh_file_bytes", "the mesh file")
    scale_xyz = scale_vector(scale)
    if not all(np.isfinite(scale_xyz)) or min(scale_xyz) <= 0:
        raise MeshLoadError(f"{resolved}: the scale must be finite and > 0, got {scale_xyz}")
    mesh = _load_cached(str(resolved), info.st_mtime_ns, info.st_size, scale_xyz)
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
    if len(loaded.vertices) > limits().max_mesh_vertices:
        raise ResourceLimitError(
            f"{path}: the mesh has {len(loaded.vertices):,} vertices, over the limit of "
            f"{limits().max_mesh_vertices:,} ({limit_hint('max_mesh_vertices')})"
        )
    if len(loaded.faces) == 0:
        raise MeshLoadError(f"{path}: the mesh has no faces")
    if not np.all(np.isfinite(loaded.vertices)):
        raise MeshLoadError(f"{path}: the mesh has non-finite vertices")
    # Geometry only: drop materials and textures (objects are coloured by rgba), and merge the
    # vertices that texture seams had split.
    try:
        mesh = trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=True)
        mesh.apply_scale(scale)
    except (ValueError, IndexError, OverflowError) as exc:  # faces naming missing vertices
        raise MeshLoadError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    if len(mesh.faces) == 0:
        raise MeshLoadError(f"{path}: the mesh has no faces once merged")
    reach = float(np.abs(mesh.vertices).max())
    if not reach <= MAX_VERTEX_M:
        raise MeshLoadError(
            f"{path}: scaled by {scale}, the mesh reaches {reach:g} m from its origin, "
            f"beyond {MAX_VERTEX_M:g} m"
        )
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
    convex hull with a warning. Raises ``MeshLoadError`` for a mesh without volume (a single
    triangle, a flat sheet).
    """
    params = params if params is not None else HullParams()
    hull = convex_hull(mesh)
    if _is_nearly_convex(mesh, hull, params.convex_ratio):
        return [hull]
    cache_path = (cache_dir if cache_dir is not None else hull_cache_dir()) / (
        _cache_key(mesh, params) + ".npz"
    )
    hulls = _read_cache(cache_path)
    if hulls is None:
        hulls = _decompose(mesh, hull, params)
        _write_cache(cache_path, hulls)
    return hulls


def convex_hull(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The convex hull of ``mesh``; ``MeshLoadError`` if it encloses no volume."""
    try:
        hull = _hull_of(np.asarray(mesh.vertices))
    except (QhullError, ValueError, IndexError) as exc:  # flat, or fewer than 4 points
        first_line = (str(exc).strip().splitlines() or [""])[0][:200]
        raise MeshLoadError(
            f"the collision mesh ({len(mesh.vertices)} vertices) encloses no volume: "
            f"{type(exc).__name__}: {first_line}"
        ) from exc
    if not float(hull.volume) > _MIN_SOLID_VOLUME_M3:
        raise MeshLoadError(
            f"the collision mesh ({len(mesh.vertices)} vertices) encloses no volume: its "
            f"convex hull holds {float(hull.volume):.3g} m^3; give a solid collision_mesh"
        )
    return hull


def _hull_of(points: np.ndarray) -> trimesh.Trimesh:
    # trimesh passes qhull's error on, or fails later on an empty or flat result.
    hull = trimesh.convex.convex_hull(points)
    if len(hull.faces) < 4:
        raise ValueError(f"a degenerate hull of {len(hull.faces)} faces")
    return hull


def _is_nearly_convex(mesh: trimesh.Trimesh, hull: trimesh.Trimesh, convex_ratio: float) -> bool:
    # Volume is only meaningful for a closed surface; open or self-overlapping ones decompose.
    if not mesh.is_watertight:
        return False
    return float(mesh.volume) / float(hull.volume) >= convex_ratio


def _cache_key(mesh: trimesh.Trimesh, params: HullParams) -> str:
    digest = hashlib.sha256()
    digest.update(json.dumps({"version": _HULL_CACHE_VERSION, **asdict(params)}).encode())
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()[:32]


def _decompose(
    mesh: trimesh.Trimesh, hull: trimesh.Trimesh, params: HullParams
) -> list[trimesh.Trimesh]:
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
        return [hull]
    # CoACD remeshes on a voxel grid, which dilates thin shapes by up to a voxel; clamping
    # to the input's bounds keeps the hulls from reaching past it (e.g. below its base).
    lo, hi = mesh.bounds
    hulls = []
    for vertices, _ in parts:
        try:
            piece = _hull_of(np.clip(np.asarray(vertices), lo, hi))
        except (QhullError, ValueError, IndexError):  # a flat piece: it holds no volume
            continue
        if piece.volume > _MIN_HULL_VOLUME_M3:
            hulls.append(piece)
    if not hulls:
        warnings.warn(
            "CoACD returned no usable hull; using the single convex hull",
            RuntimeWarning,
            stacklevel=3,
        )
        return [hull]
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
