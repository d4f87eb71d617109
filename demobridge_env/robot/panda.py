"""The Panda model handle: the standalone MJCF and the planner's collision-sphere table."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml
from numpy.typing import NDArray

from demobridge_env.errors import InvalidConfigError
from demobridge_env.robot.panda_constants import (
    FINGER_BODY_NAMES,
    LINK_NAMES,
    PANDA_XML,
    SPHERES_YAML,
)

SPHERES_FORMAT_VERSION = 1
WRIST_CAMERA = "wrist"  # the camera on the hand (panda.xml), 224 x 224 by default
SPHERE_BODY_NAMES = (*LINK_NAMES, *FINGER_BODY_NAMES)
_SPHERES_KEYS = ("format_version", "spheres")


def load_panda_model() -> mujoco.MjModel:
    """Compile the standalone Panda (arm, hand, no world). Each call returns a new model."""
    return mujoco.MjModel.from_xml_path(str(PANDA_XML))


@dataclass(frozen=True)
class SphereTable:
    """Collision spheres, each fixed in one body's frame.

    ``body_names[i]`` is the body of sphere ``i``; ``centers_local`` is ``(N, 3)`` in that
    body's frame (m) and ``radii`` is ``(N,)`` (m). ``body_order`` lists each body once, in
    the order its spheres appear; a body's spheres are contiguous.
    """

    body_names: tuple[str, ...]
    centers_local: NDArray[np.float64]  # (N, 3)
    radii: NDArray[np.float64]  # (N,)
    body_order: tuple[str, ...]

    def __post_init__(self) -> None:
        centers = np.array(self.centers_local, dtype=np.float64)
        radii = np.array(self.radii, dtype=np.float64)
        n = len(self.body_names)
        if centers.shape != (n, 3):
            raise InvalidConfigError(f"centers_local must have shape ({n}, 3), got {centers.shape}")
        if radii.shape != (n,):
            raise InvalidConfigError(f"radii must have shape ({n},), got {radii.shape}")
        if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(radii))):
            raise InvalidConfigError("sphere centres and radii must be finite")
        if np.any(radii <= 0):
            raise InvalidConfigError(f"radii must be positive, got min {radii.min()}")
        runs = [b for i, b in enumerate(self.body_names) if i == 0 or self.body_names[i - 1] != b]
        if tuple(runs) != tuple(self.body_order):
            raise InvalidConfigError(
                f"body_order must list each body once, in the order of body_names, with each "
                f"body's spheres contiguous; got body_order {tuple(self.body_order)} for runs "
                f"{tuple(runs)}"
            )
        centers.setflags(write=False)
        radii.setflags(write=False)
        object.__setattr__(self, "centers_local", centers)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "body_order", tuple(self.body_order))

    def __len__(self) -> int:
        return len(self.body_names)

    def sphere_indices(self, body: str) -> NDArray[np.intp]:
        """Indices of the spheres fixed to ``body``."""
        if body not in self.body_order:
            raise InvalidConfigError(
                f"no spheres for body '{body}'; bodies with spheres: {list(self.body_order)}"
            )
        return np.flatnonzero(np.asarray(self.body_names) == body)


def _sphere_row_problems(where: str, row: Any) -> list[str]:
    if not isinstance(row, list | tuple) or len(row) != 4:
        got = f"{len(row)} values" if isinstance(row, list | tuple) else repr(row)
        return [f"{where}: expected 4 numbers [x, y, z, r], got {got}"]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row):
        return [f"{where}: every value must be a number, got {row}"]
    if not all(math.isfinite(v) for v in row):
        return [f"{where}: values must be finite, got {row}"]
    if row[3] <= 0:
        return [f"{where}: radius must be positive, got {row[3]}"]
    return []


def load_sphere_table(path: Path | str = SPHERES_YAML) -> SphereTable:
    """Read and validate a sphere table YAML; every problem found is listed in one error."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise InvalidConfigError(f"cannot read sphere table {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise InvalidConfigError(f"sphere table {path} is not valid YAML: {exc}") from exc

    problems: list[str] = []
    if not isinstance(raw, dict):
        raise InvalidConfigError(
            f"invalid sphere table {path}: top level must be a mapping with keys "
            f"{list(_SPHERES_KEYS)}, got {type(raw).__name__}"
        )
    unknown = sorted(str(k) for k in raw if k not in _SPHERES_KEYS)
    if unknown:
        problems.append(f"unknown key(s) {unknown}; valid keys: {list(_SPHERES_KEYS)}")
    version = raw.get("format_version")
    if version != SPHERES_FORMAT_VERSION:
        problems.append(f"format_version: expected {SPHERES_FORMAT_VERSION}, got {version!r}")
    spheres = raw.get("spheres")
    if not isinstance(spheres, dict) or not spheres:
        problems.append(
            f"spheres: expected a non-empty mapping of body name to rows, got {spheres!r}"
        )
        spheres = {}

    body_names: list[str] = []
    rows: list[list[float]] = []
    for body, body_rows in spheres.items():
        key = f"spheres.{body}"
        if body not in SPHERE_BODY_NAMES:
            problems.append(
                f"{key}: unknown body '{body}'; valid bodies: {list(SPHERE_BODY_NAMES)}"
            )
            continue
        if not isinstance(body_rows, list) or not body_rows:
            problems.append(f"{key}: expected a non-empty list of [x, y, z, r] rows")
            continue
        for i, row in enumerate(body_rows):
            row_problems = _sphere_row_problems(f"{key}[{i}]", row)
            problems.extend(row_problems)
            if not row_problems:
                body_names.append(str(body))
                rows.append([float(v) for v in row])

    if problems:
        lines = "\n".join(f"  - {p}" for p in problems)
        raise InvalidConfigError(
            f"invalid sphere table {path}: {len(problems)} problem(s)\n{lines}"
        )
    table = np.array(rows, dtype=np.float64)  # (N, 4)
    return SphereTable(
        body_names=tuple(body_names),
        centers_local=table[:, :3],
        radii=table[:, 3],
        body_order=tuple(dict.fromkeys(body_names)),
    )


def sphere_body_ids(
    model: mujoco.MjModel, table: SphereTable, prefix: str = ""
) -> NDArray[np.intp]:
    """The model body id of every sphere, ``(N,)``; ``prefix`` is the attach prefix, if any."""
    ids: dict[str, int] = {}
    missing = []
    for body in table.body_order:
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + body)
        if body_id < 0:
            missing.append(prefix + body)
        ids[body] = body_id
    if missing:
        raise InvalidConfigError(f"sphere table bodies not in the model: {missing}")
    return np.array([ids[b] for b in table.body_names], dtype=np.intp)


def sphere_centers_world(
    model: mujoco.MjModel, data: mujoco.MjData, table: SphereTable, prefix: str = ""
) -> NDArray[np.float64]:
    """Sphere centres in the world frame, ``(N, 3)``, from ``data.xpos``/``data.xmat``.

    Needs ``data`` after ``mj_kinematics`` (or ``mj_forward``/``mj_step``).
    """
    body_ids = sphere_body_ids(model, table, prefix)
    R_world_body = data.xmat[body_ids].reshape(-1, 3, 3)  # (N, 3, 3)
    return data.xpos[body_ids] + np.einsum("nij,nj->ni", R_world_body, table.centers_local)
