"""Generate the Panda's planner sphere table from the collision geoms of its MJCF.

Each collision capsule becomes a row of spheres along its segment; each box becomes a row along
its longest axis. Sphere radii are the primitive's cross-section radius plus ``INFLATE_M``, and
the spacing is chosen so that every point of the primitive's surface lies within ``SLACK_M`` of
the sphere union (the tests allow 5 mm).

    python scripts/generate_panda_spheres.py           # rewrite the YAML
    python scripts/generate_panda_spheres.py --check   # exit 1 if the YAML is out of date
"""

from __future__ import annotations

import argparse
import math
import sys

import mujoco
import numpy as np
from numpy.typing import NDArray

from demobridge_env.robot.panda import SPHERE_BODY_NAMES, SPHERES_FORMAT_VERSION, load_panda_model
from demobridge_env.robot.panda_constants import FINGER_BODY_NAMES, SPHERES_YAML

COLLISION_GROUP = 3
INFLATE_M = 0.002
SLACK_M = 0.004
DECIMALS = 4  # 0.1 mm; radii are rounded up, so rounding never shrinks a sphere
PAD_CELLS = (2, 1, 2)  # finger pad boxes: x, y, z cells
FINGER_CELLS = (1, 1, 2)  # the rest of each finger


def _segment_spheres(
    center: NDArray[np.float64],
    axis: NDArray[np.float64],
    half_length_m: float,
    cross_radius_m: float,
    end_inset_m: float,
) -> list[tuple[NDArray[np.float64], float]]:
    """Spheres along ``center ± (half_length - end_inset) * axis`` covering a cross-section."""
    radius = cross_radius_m + INFLATE_M
    reach = math.sqrt((radius + SLACK_M) ** 2 - cross_radius_m**2)  # half-gap a sphere covers
    span = max(half_length_m - end_inset_m, 0.0)
    count = math.ceil(2 * span / (2 * reach)) + 1 if span > 0 else 1
    offsets = np.linspace(-span, span, count)
    return [(center + t * axis, radius) for t in offsets]


def _enclosing_grid(
    center: NDArray[np.float64],
    R_body_geom: NDArray[np.float64],
    size: NDArray[np.float64],
    cells: tuple[int, int, int],
) -> list[tuple[NDArray[np.float64], float]]:
    """One sphere per grid cell of a box, each enclosing its whole cell (corners included)."""
    half = size / np.array(cells)
    radius = float(np.linalg.norm(half)) + INFLATE_M
    spheres = []
    for idx in np.ndindex(*cells):
        local = -size + half * (2 * np.array(idx) + 1)
        spheres.append((center + R_body_geom @ local, radius))
    return spheres


def geom_spheres(model: mujoco.MjModel, geom_id: int) -> list[tuple[NDArray[np.float64], float]]:
    """Spheres covering one capsule or box geom, in its body's frame."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, model.geom_quat[geom_id])
    R_body_geom = mat.reshape(3, 3)
    center = model.geom_pos[geom_id]
    size = model.geom_size[geom_id]
    kind = model.geom_type[geom_id]
    if model.body(model.geom_bodyid[geom_id]).name in FINGER_BODY_NAMES:
        # Fingers reach around grasp objects with ~10 mm to spare: enclose them fully, the
        # pads on a finer grid, so the planner never under-estimates how close they come.
        cells = PAD_CELLS if "pad" in model.geom(geom_id).name else FINGER_CELLS
        return _enclosing_grid(center, R_body_geom, size, cells)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        # The hemispherical caps lie inside the end spheres, so no inset.
        return _segment_spheres(center, R_body_geom[:, 2], size[1], size[0], 0.0)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        long_axis = int(np.argmax(size))
        others = [i for i in range(3) if i != long_axis]
        half_diagonal = float(np.hypot(size[others[0]], size[others[1]]))
        end_inset = math.sqrt((half_diagonal + INFLATE_M + SLACK_M) ** 2 - half_diagonal**2)
        return _segment_spheres(
            center, R_body_geom[:, long_axis], size[long_axis], half_diagonal, end_inset
        )
    raise ValueError(f"geom {geom_id} has type {kind}; only capsules and boxes are supported")


def _contains(outer: list[float], inner: list[float]) -> bool:
    return math.dist(outer[:3], inner[:3]) + inner[3] <= outer[3] + 1e-9


def _drop_contained(rows: list[list[float]]) -> list[list[float]]:
    """Remove every sphere inside another one (where two capsules meet); of twins keep the first."""
    return [
        row
        for i, row in enumerate(rows)
        if not any(
            _contains(other, row) and (j < i or not _contains(row, other))
            for j, other in enumerate(rows)
            if j != i
        )
    ]


def generate_spheres(model: mujoco.MjModel) -> dict[str, list[list[float]]]:
    """``{body: [[x, y, z, r], ...]}`` for every body with collision geoms, in table order."""
    scale = 10**DECIMALS
    table: dict[str, list[list[float]]] = {}
    for body in SPHERE_BODY_NAMES:
        body_id = model.body(body).id
        rows = []
        for geom_id in np.flatnonzero(model.geom_bodyid == body_id):
            if model.geom_group[geom_id] != COLLISION_GROUP:
                continue
            for center, radius in geom_spheres(model, int(geom_id)):
                xyz = [round(float(v), DECIMALS) + 0.0 for v in center]  # + 0.0 drops -0.0
                rows.append([*xyz, math.ceil(radius * scale - 1e-9) / scale])
        if rows:
            table[body] = _drop_contained(rows)
    return table


def render_yaml(table: dict[str, list[list[float]]]) -> str:
    lines = [
        "# Generated by scripts/generate_panda_spheres.py from assets/robots/panda/panda.xml;",
        "# edit the MJCF's collision geoms and rerun it rather than editing this file.",
        f"format_version: {SPHERES_FORMAT_VERSION}",
        "# centre x, y, z (m) and radius (m), in the body's frame",
        "spheres:",
    ]
    for body, rows in table.items():
        lines.append(f"  {body}:")
        lines.extend(f"    - [{', '.join(f'{v:.{DECIMALS}f}' for v in row)}]" for row in rows)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the YAML is out of date")
    args = parser.parse_args(argv)
    text = render_yaml(generate_spheres(load_panda_model()))
    if args.check:
        if not SPHERES_YAML.is_file() or SPHERES_YAML.read_text() != text:
            print(f"{SPHERES_YAML} is out of date; run {sys.argv[0]}", file=sys.stderr)
            return 1
        return 0
    SPHERES_YAML.write_text(text)
    print(f"wrote {text.count('    - [')} spheres to {SPHERES_YAML}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
