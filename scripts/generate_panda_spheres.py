"""Fit the Panda's planner sphere table to Franka's collision meshes.

The meshes (``link0..7.obj``, ``hand.obj``, ``finger.obj``, as placed by the MoveIt/robowflex
``panda.urdf``; our MJCF's body frames equal its link frames) are not in a user's clone, so
the script reads them from ``--meshes`` and the committed YAML holds only the spheres.

The cover is conservative for the shape MuJoCo's audit collides, each mesh's convex hull:
every surface point lies at least ``INFLATE_M`` inside the union of its body's spheres. Per
body: sample the hull's surface; take candidate centres on the medial axis (the centres of
the largest balls inside the hull tangent at surface samples, and points part of the way to
them) and on an interior grid, each with radii ``depth + p`` for a ladder of protrusions
``p`` up to ``PROTRUSION_CAP_M[body]`` (such a sphere sticks out of the hull by at most
``p``); pick a cover by weighted greedy set cover, a sphere costing
``1 + (p / PROTRUSION_SCALE_M[body])**2``; then, a few times, give each dense surface sample
to the sphere that covers it best and move each centre to minimise its radius minus its depth
(the protrusion bound), with the radius just covering its samples plus ``INFLATE_M``.

    python scripts/generate_panda_spheres.py --meshes ../shared/data/panda_collision
    python scripts/generate_panda_spheres.py --check    # exit 1 if the YAML is out of date
    python scripts/generate_panda_spheres.py --report   # coverage and tightness, ours and VAMP's
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from demobridge_env.robot.panda import SPHERE_BODY_NAMES, SPHERES_FORMAT_VERSION
from demobridge_env.robot.panda_constants import SPHERES_YAML
from retarget.planner import FRANKA_MESH_FILES

DEFAULT_MESHES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "panda_collision"
INFLATE_M = 0.0015
FIT_SPACING_M = 0.003  # surface samples for the set cover
DENSE_SPACING_M = 0.001  # surface samples the final radii must cover
GRID_M = 0.008  # candidate centres on a grid, besides the medial ones
MEDIAL_SPACING_M = 0.004  # surface samples whose inscribed balls give medial centres
MEDIAL_FRACTIONS = (1.0, 0.6, 0.35, 0.15)  # of the way to the inscribed ball's centre
VOXEL_M = 0.0015  # candidate centres closer than this are merged
PROTRUSIONS_M = (0.0025, 0.0035, 0.0045, 0.006, 0.008, 0.011, 0.015, 0.02, 0.03, 0.045)
# Per body: the largest protrusion a candidate may have and the scale of its cost. Tightest on
# the gripper, which comes close to what it grasps; the static base may be loose.
PROTRUSION_CAP_M = {"link0": 0.03, "hand": 0.008, "left_finger": 0.008, "right_finger": 0.008}
DEFAULT_CAP_M = 0.02
PROTRUSION_SCALE_M = {"link0": 0.04, "hand": 0.008, "left_finger": 0.005, "right_finger": 0.005}
DEFAULT_SCALE_M = 0.018
REFINE_ROUNDS = 4
DECIMALS = 4  # 0.1 mm; radii grow by the centre's rounding and are rounded up
# VAMP's link names for our bodies; its right finger frame is ours turned by pi about z.
URDF_LINK = {
    **{f"link{i}": f"panda_link{i}" for i in range(8)},
    "hand": "panda_hand",
    "left_finger": "panda_leftfinger",
    "right_finger": "panda_rightfinger",
}

Spheres = tuple[NDArray[np.float64], NDArray[np.float64]]  # centres (N, 3), radii (N,)


def load_hull(mesh_dir: Path, body: str) -> trimesh.Trimesh:
    mesh = trimesh.load(Path(mesh_dir) / FRANKA_MESH_FILES[body], force="mesh")
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{FRANKA_MESH_FILES[body]} is not a triangle mesh")
    return mesh.convex_hull


def _planes(hull: trimesh.Trimesh) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    normals = hull.face_normals
    return normals, np.einsum("ij,ij->i", normals, hull.triangles[:, 0])


def _samples(hull: trimesh.Trimesh, spacing_m: float, seed: int) -> NDArray[np.float64]:
    points = trimesh.sample.sample_surface_even(hull, int(hull.area / spacing_m**2), seed=seed)[0]
    return np.concatenate([points, hull.vertices])


def _candidate_centres(hull: trimesh.Trimesh) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Interior centres and their depths (distance to the hull's boundary).

    Medial samples: from each surface sample, the centre of the largest ball inside the hull
    tangent there, and points part of the way to it; plus a coarse interior grid. Centres on
    the medial axis are where a big sphere hugs a rounded link with little protrusion."""
    normals, offsets = _planes(hull)
    points, face = trimesh.sample.sample_surface_even(
        hull, int(hull.area / MEDIAL_SPACING_M**2), seed=3
    )
    inward = -normals[face]
    slack = offsets[None] - points @ normals.T  # >= 0: distance of each sample to each plane
    denom = 1 + inward @ normals.T  # ball c = s + t n_in inside plane j iff t * denom <= slack
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(denom > 1e-9, slack / denom, np.inf).min(axis=1)
    centres = [points + (f * reach)[:, None] * inward for f in MEDIAL_FRACTIONS]
    lo, hi = hull.bounds
    step = min(GRID_M, float((hi - lo).min()) / 6)
    axes = [np.arange(a + step / 2, b, step) for a, b in zip(lo, hi, strict=True)]
    centres.append(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3))
    c = np.concatenate(centres)
    _, keep = np.unique(np.round(c / VOXEL_M).astype(np.int64), axis=0, return_index=True)
    c = c[np.sort(keep)]
    depth = (offsets[None] - c @ normals.T).min(axis=1)
    inside = depth > 0.0005
    return c[inside], depth[inside]


def _greedy_cover(hull: trimesh.Trimesh, body: str) -> Spheres:
    samples = _samples(hull, FIT_SPACING_M, seed=0)
    centers, depth = _candidate_centres(hull)
    scale = PROTRUSION_SCALE_M.get(body, DEFAULT_SCALE_M)
    ladder = [p for p in PROTRUSIONS_M if p <= PROTRUSION_CAP_M.get(body, DEFAULT_CAP_M)]
    tree = cKDTree(samples)
    blocks, costs, radii = [], [], []
    for p in ladder:
        hits = tree.query_ball_point(centers, depth + p - INFLATE_M)
        rows = np.repeat(np.arange(len(centers)), [len(h) for h in hits])
        cols = np.concatenate(hits).astype(np.int64)
        data = np.ones(len(rows), np.float32)
        blocks.append(sparse.csr_matrix((data, (rows, cols)), shape=(len(centers), len(samples))))
        costs.append(np.full(len(centers), 1 + (p / scale) ** 2))
        radii.append(depth + p)
    covers = sparse.vstack(blocks).tocsr()
    cost, radius = np.concatenate(costs), np.concatenate(radii)
    uncovered = np.ones(len(samples), np.float32)
    chosen: list[int] = []
    while uncovered.any():
        k = int(np.argmax((covers @ uncovered) / cost))
        chosen.append(k)
        uncovered[covers[k].indices] = 0
    return np.tile(centers, (len(ladder), 1))[chosen], radius[chosen]


def _refine(hull: trimesh.Trimesh, spheres: Spheres) -> Spheres:
    """Reassign dense samples and re-centre each sphere to lower its protrusion bound."""
    samples = _samples(hull, DENSE_SPACING_M, seed=7)
    normals, offsets = _planes(hull)
    centers, radii = spheres
    for _ in range(REFINE_ROUNDS):
        dist = np.linalg.norm(samples[:, None] - centers[None], axis=-1)
        owner = np.argmax(radii[None] - dist, axis=1)
        new_c, new_r = [], []
        for j in range(len(centers)):
            own = samples[owner == j]
            if not len(own):
                continue  # every sample is covered better by another sphere: drop it

            def bound(x: NDArray[np.float64], own: NDArray[np.float64] = own) -> float:
                return float(np.linalg.norm(own - x, axis=1).max() - (offsets - normals @ x).min())

            x = minimize(bound, centers[j], method="Nelder-Mead", options={"xatol": 2e-4}).x
            new_c.append(x)
            new_r.append(float(np.linalg.norm(own - x, axis=1).max()) + INFLATE_M)
        centers, radii = np.array(new_c), np.array(new_r)
    return centers, radii


def fit_body(hull: trimesh.Trimesh, body: str) -> Spheres:
    return _refine(hull, _greedy_cover(hull, body))


def generate_spheres(mesh_dir: Path) -> dict[str, list[list[float]]]:
    """``{body: [[x, y, z, r], ...]}`` for every body, in table order (fingers share a fit)."""
    scale = 10**DECIMALS
    slack = 0.5 * math.sqrt(3) / scale  # the most rounding a centre moves
    table: dict[str, list[list[float]]] = {}
    finger: list[list[float]] | None = None
    for body in SPHERE_BODY_NAMES:
        if "finger" in body and finger is not None:
            table[body] = finger
            continue
        centers, radii = fit_body(load_hull(mesh_dir, body), body)
        rows = [
            [*(round(float(v), DECIMALS) + 0.0 for v in c), math.ceil((r + slack) * scale) / scale]
            for c, r in zip(centers, radii, strict=True)
        ]
        table[body] = rows
        if "finger" in body:
            finger = rows
    return table


def render_yaml(table: dict[str, list[list[float]]]) -> str:
    lines = [
        "# Generated by scripts/generate_panda_spheres.py from Franka's collision meshes;",
        "# rerun it (--meshes DIR) rather than editing this file.",
        f"format_version: {SPHERES_FORMAT_VERSION}",
        "# centre x, y, z (m) and radius (m), in the body's frame",
        "spheres:",
    ]
    for body, rows in table.items():
        lines.append(f"  {body}:")
        lines.extend(f"    - [{', '.join(f'{v:.{DECIMALS}f}' for v in row)}]" for row in rows)
    return "\n".join(lines) + "\n"


def _outside_distance(hull: trimesh.Trimesh, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance to the convex hull, positive outside (closest points on its faces)."""
    normals, offsets = _planes(hull)
    signed = (points @ normals.T - offsets[None]).max(axis=1)  # exact inside, a bound outside
    out = np.flatnonzero(signed > 0)
    tri = hull.triangles
    for i in range(0, len(out), 1000):
        idx = out[i : i + 1000]
        pts = np.repeat(points[idx], len(tri), axis=0)
        closest = trimesh.triangles.closest_point(np.tile(tri, (len(idx), 1, 1)), pts)
        signed[idx] = np.linalg.norm(closest - pts, axis=1).reshape(len(idx), -1).min(axis=1)
    return signed


def cover_metrics(hull: trimesh.Trimesh, spheres: Spheres) -> tuple[float, float, float]:
    """(coverage, max protrusion, mean protrusion) in m, on fresh samples.

    Coverage is the largest distance of a hull surface point outside the sphere union (<= 0:
    covered). Protrusion is how far points of the union's boundary lie outside the hull."""
    centers, radii = spheres
    surface = trimesh.sample.sample_surface_even(hull, 20000, seed=11)[0]
    coverage = float(
        (np.linalg.norm(surface[:, None] - centers[None], axis=-1) - radii).min(1).max()
    )
    rng = np.random.default_rng(11)
    dirs = rng.normal(size=(400, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    shell = (centers[:, None] + radii[:, None, None] * dirs[None]).reshape(-1, 3)
    inner = (np.linalg.norm(shell[:, None] - centers[None], axis=-1) - radii < -1e-9).any(axis=1)
    out = np.clip(_outside_distance(hull, shell[~inner]), 0.0, None)
    return coverage, float(out.max()), float(out.mean())


def vamp_spheres(urdf: Path) -> dict[str, Spheres]:
    """VAMP's spheres per our body, from its spherized URDF, in our body frames."""
    links = {link.get("name"): link for link in ET.parse(urdf).getroot().findall("link")}
    table = {}
    for body, name in URDF_LINK.items():
        rows = []
        for col in links[name].findall("collision"):
            sphere, origin = col.find("geometry/sphere"), col.find("origin")
            if sphere is not None and origin is not None:
                rows.append(
                    [
                        *map(float, origin.get("xyz", "0 0 0").split()),
                        float(sphere.get("radius", 0)),
                    ]
                )
        arr = np.array(rows)
        if body == "right_finger":
            arr[:, :2] *= -1
        table[body] = (arr[:, :3], arr[:, 3])
    return table


def report(mesh_dir: Path, table: dict[str, list[list[float]]]) -> str:
    vamp = vamp_spheres(mesh_dir / "panda_spherized.urdf")
    lines = [
        "| body | spheres (ours / VAMP) | coverage mm (ours / VAMP) "
        "| max protrusion mm | mean protrusion mm |",
        "|---|---|---|---|---|",
    ]
    totals = [0, 0]
    for body in SPHERE_BODY_NAMES:
        hull = load_hull(mesh_dir, body)
        rows = np.array(table[body])
        ours = cover_metrics(hull, (rows[:, :3], rows[:, 3]))
        theirs = cover_metrics(hull, vamp[body])
        totals[0] += len(rows)
        totals[1] += len(vamp[body][1])
        pairs = " | ".join(
            f"{a * 1e3:{'+' if k == 0 else ''}.1f} / {b * 1e3:{'+' if k == 0 else ''}.1f}"
            for k, (a, b) in enumerate(zip(ours, theirs, strict=True))
        )
        lines.append(f"| {body} | {len(rows)} / {len(vamp[body][1])} | {pairs} |")
    lines.append(f"| all | {totals[0]} / {totals[1]} | | | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--meshes", type=Path, default=DEFAULT_MESHES, help="Franka's collision meshes"
    )
    parser.add_argument("--check", action="store_true", help="fail if the YAML is out of date")
    parser.add_argument("--report", action="store_true", help="print the committed cover's metrics")
    args = parser.parse_args(argv)
    missing = [
        f for f in sorted(set(FRANKA_MESH_FILES.values())) if not (args.meshes / f).is_file()
    ]
    if missing:
        if args.check:
            print(f"skipped: the meshes are not at {args.meshes} (missing {missing})")
            return 0
        print(
            f"Franka's collision meshes are not at {args.meshes} (missing {missing}); "
            "pass --meshes DIR",
            file=sys.stderr,
        )
        return 2
    if args.report:
        import yaml

        print(report(args.meshes, yaml.safe_load(SPHERES_YAML.read_text())["spheres"]))
        return 0
    text = render_yaml(generate_spheres(args.meshes))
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
