"""Typed reads of parsed YAML values that collect problems instead of raising.

Each method returns the converted value, or ``None`` after recording a problem that names the
source file and the key path (``objects[2].mass_kg: must be > 0, got -1``).

Every number must be finite and within ``MAX_MAGNITUDE`` (1e4: metres, kilograms, degrees,
any number in a scene), and a value that must be positive (a size, scale, mass, friction)
at least ``MIN_POSITIVE`` (1e-6: a micrometre, a milligram), so positions stay meaningful in
float32 observations and volumes and masses never underflow to zero. Only the first
``max_problems_listed`` problems are kept; ``omitted`` counts the rest.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from demobridge_env.limits import limits
from demobridge_env.pose import QUAT_UNIT_TOL, Pose
from demobridge_env.scene.meshes import MESH_EXTENSIONS
from demobridge_env.yaml_safe import shorten

NAME_PATTERN = re.compile(r"[A-Za-z0-9_.\-]+")
MAX_NAME_CHARS = 200
MAX_MAGNITUDE = 1e4
MIN_POSITIVE = 1e-6
# os.pathconf's NAME_MAX and PATH_MAX on Linux; longer paths are refused before touching disk.
_MAX_PATH_PART_CHARS = 255
_MAX_PATH_CHARS = 4096
# Below this, a look-at direction is treated as parallel to world +z.
_PARALLEL_TOL = 1e-6


def join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _describe(value: Any) -> str:
    return f"{shorten(value)} ({type(value).__name__})" if value is not None else "nothing (null)"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _in_range(value: int | float) -> bool:
    """Finite and within ``MAX_MAGNITUDE`` (compared exactly: a huge int never overflows)."""
    return -MAX_MAGNITUDE <= value <= MAX_MAGNITUDE  # False for NaN


def _range_problem(value: int | float) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return f"must be a finite number, got {shorten(value)}"
    return f"must be within ±{MAX_MAGNITUDE:g}, got {shorten(value)}"


class FieldReader:
    """Reads fields of one scene source, accumulating every problem in ``problems``."""

    def __init__(self, source: str, allow_outside_paths: bool = True) -> None:
        self.source = source
        self.allow_outside_paths = allow_outside_paths  # mesh files outside the scene folder
        self.problems: list[str] = []
        self.omitted = 0  # problems found past max_problems_listed, counted but not kept

    def error(self, path: str, message: str) -> None:
        if len(self.problems) >= limits().max_problems_listed:
            self.omitted += 1
            return
        self.problems.append(f"{self.source}: {path}: {message}" if path else
                             f"{self.source}: {message}")  # fmt: skip

    def mapping(
        self,
        value: Any,
        path: str,
        allowed: Sequence[str],
        required: Sequence[str] = (),
    ) -> Mapping[str, Any] | None:
        """The mapping itself (unknown and missing keys are recorded); ``None`` if not one."""
        if not isinstance(value, Mapping):
            self.error(path, f"must be a mapping, got {_describe(value)}")
            return None
        for key in value:
            if key not in allowed:
                shown = key if isinstance(key, str) and len(key) <= 40 else shorten(key)
                self.error(join(path, shown), f"unknown key; valid keys: {', '.join(allowed)}")
        for key in required:
            if key not in value:
                self.error(join(path, key), "missing required key")
        return value

    def sequence(self, value: Any, path: str, nonempty: bool = False) -> list[Any]:
        if not isinstance(value, list):
            self.error(path, f"must be a list, got {_describe(value)}")
            return []
        if nonempty and not value:
            self.error(path, "must not be empty")
        return value

    def name(self, value: Any, path: str) -> str | None:
        if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
            self.error(path, f"must be a name of letters, digits, _ . or -, got {_describe(value)}")
            return None
        if len(value) > MAX_NAME_CHARS:
            self.error(path, f"must be at most {MAX_NAME_CHARS} characters, got {len(value):,}")
            return None
        return value

    def boolean(self, value: Any, path: str) -> bool | None:
        if not isinstance(value, bool):
            self.error(path, f"must be true or false, got {_describe(value)}")
            return None
        return value

    def number(self, value: Any, path: str, positive: bool = False) -> float | None:
        if not _is_number(value):
            self.error(path, f"must be a finite number, got {_describe(value)}")
            return None
        if not _in_range(value):
            self.error(path, _range_problem(value))
            return None
        if positive and value <= 0:
            self.error(path, f"must be > 0, got {value:g}")
            return None
        if positive and value < MIN_POSITIVE:
            self.error(path, f"must be at least {MIN_POSITIVE:g}, got {value:g}")
            return None
        return float(value)

    def integer(self, value: Any, path: str, positive: bool = False) -> int | None:
        if not isinstance(value, int) or isinstance(value, bool):
            self.error(path, f"must be an integer, got {_describe(value)}")
            return None
        if positive and value <= 0:
            self.error(path, f"must be > 0, got {shorten(value)}")
            return None
        return value

    def vector(
        self,
        value: Any,
        path: str,
        length: int | None,
        positive: bool = False,
        meaning: str | None = None,
    ) -> tuple[float, ...] | None:
        """A list of numbers, of ``length`` when given (``meaning`` explains the length)."""
        if not isinstance(value, list | tuple) or not all(_is_number(v) for v in value):
            self.error(path, f"must be a list of numbers, got {_describe(value)}")
            return None
        if length is not None and len(value) != length:
            need = meaning or f"needs {length} values"
            self.error(path, f"{need}, got {len(value)}")
            return None
        if not all(_in_range(v) for v in value):
            bad = next(v for v in value if not _in_range(v))
            what = "finite" if isinstance(bad, float) and not math.isfinite(bad) else (
                f"within ±{MAX_MAGNITUDE:g}")  # fmt: skip
            self.error(path, f"every value must be {what}, got {shorten(list(value))}")
            return None
        if positive and any(v <= 0 for v in value):
            self.error(path, f"every value must be > 0, got {shorten(list(value))}")
            return None
        if positive and any(v < MIN_POSITIVE for v in value):
            self.error(path, f"every value must be at least {MIN_POSITIVE:g}, "
                             f"got {shorten(list(value))}")  # fmt: skip
            return None
        return tuple(float(v) for v in value)

    def rgba(self, value: Any, path: str) -> tuple[float, float, float, float] | None:
        rgba = self.vector(value, path, 4, meaning="needs 4 values (r, g, b, a)")
        if rgba is not None and not all(0.0 <= c <= 1.0 for c in rgba):
            self.error(path, f"every value must be in [0, 1], got {shorten(list(rgba))}")
            return None
        return rgba  # type: ignore[return-value]

    def scale(self, value: Any, path: str) -> tuple[float, float, float] | None:
        if _is_number(value):
            value = [value] * 3
        scale = self.vector(value, path, 3, positive=True, meaning="needs 1 or 3 values")
        return scale  # type: ignore[return-value]

    def mesh_path(self, value: Any, path: str, base: Path) -> Path | None:
        """A mesh file, resolved against ``base``; checks its extension and that it exists.

        Unless ``allow_outside_paths``, the resolved file (symlinks followed) must lie inside
        ``base``.
        """
        if not isinstance(value, str) or not value:
            self.error(path, f"must be a file path, got {_describe(value)}")
            return None
        if (
            "\0" in value
            or len(value) > _MAX_PATH_CHARS
            or any(len(part) > _MAX_PATH_PART_CHARS for part in value.split("/"))
        ):
            usable = f"no NUL byte, names of at most {_MAX_PATH_PART_CHARS} characters"
            self.error(path, f"must be a usable file path ({usable}), got {_describe(value)}")
            return None
        try:
            resolved = (base / Path(value).expanduser()).resolve()
            is_file = resolved.is_file()
            inside = resolved.is_relative_to(base.resolve())
        except (OSError, RuntimeError, ValueError) as exc:  # RuntimeError: a symlink loop
            self.error(path, f"cannot resolve the mesh path {shorten(value)}: {exc}")
            return None
        if not self.allow_outside_paths and not inside:
            where = f"outside the scene's folder {base.resolve()}"
            self.error(path, f"mesh path {shorten(value)} resolves to {resolved}, {where} "
                             "(paths outside are refused here)")  # fmt: skip
            return None
        if resolved.suffix.lower() not in MESH_EXTENSIONS:
            valid = " ".join(MESH_EXTENSIONS)
            suffix = shorten(resolved.suffix)
            self.error(path, f"unsupported mesh extension {suffix}; valid: {valid}")
            return None
        if not is_file:
            self.error(path, f"mesh file not found: {resolved}")
            return None
        return resolved

    def pose(self, value: Any, path: str, allow_lookat: bool = False) -> Pose | None:
        """``{position, quat_wxyz}``, or ``{position, lookat}`` where ``allow_lookat``."""
        keys = ("position", "quat_wxyz", "lookat") if allow_lookat else ("position", "quat_wxyz")
        pose = self.mapping(value, path, keys, required=("position",))
        if pose is None:
            return None
        position = self.vector(pose.get("position"), join(path, "position"), 3)
        if "quat_wxyz" in pose and "lookat" in pose:
            self.error(path, "give either 'quat_wxyz' or 'lookat', not both")
            return None
        if "lookat" in pose:
            target = self.vector(pose["lookat"], join(path, "lookat"), 3)
            if position is None or target is None:
                return None
            return self._look_at(np.array(position), np.array(target), join(path, "lookat"))
        quat = self.vector(pose.get("quat_wxyz", (1.0, 0.0, 0.0, 0.0)), join(path, "quat_wxyz"), 4)
        if quat is not None:
            norm = float(np.linalg.norm(quat))
            if abs(norm - 1.0) > QUAT_UNIT_TOL:
                self.error(
                    join(path, "quat_wxyz"),
                    f"must be a unit quaternion (norm within {QUAT_UNIT_TOL:g} of 1), "
                    f"got norm {norm:.6g}",
                )
                return None
        if position is None or quat is None:
            return None
        return Pose(np.array(position), np.array(quat))

    def _look_at(self, eye: np.ndarray, target: np.ndarray, path: str) -> Pose | None:
        forward = target - eye
        distance = float(np.linalg.norm(forward))
        if distance < 1e-9:
            self.error(path, f"must differ from the position, got {target.tolist()}")
            return None
        forward = forward / distance
        right = np.cross(forward, [0.0, 0.0, 1.0])
        if np.linalg.norm(right) < _PARALLEL_TOL:  # looking straight up or down: +y is up
            right = np.cross(forward, [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([right, up, -forward])
        T[:3, 3] = eye
        return Pose.from_matrix(T)
