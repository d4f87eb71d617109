"""Object meshes the project makes itself: a mug, a cup and a bowl with UVs, for recordings that
ship with DemoBridge (the scanned YCB meshes may be used for tests but not redistributed).

``write_meshes(root)`` writes ``root/meshes/<name>/textured.obj`` (with texture coordinates)
and ``collision.obj`` (closed) in the layout ``render_recording`` reads its scans from.
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np
import trimesh
from numpy.typing import NDArray

SECTIONS = 48


def _lathe(profile: NDArray[np.float64], sections: int = SECTIONS) -> trimesh.Trimesh:
    """The surface of revolution of ``profile`` ((r, z) rows, in order along the surface)
    about z, with cylindrical texture coordinates (u round the axis, v along the profile)."""
    angles = np.linspace(0.0, 2.0 * np.pi, sections + 1)  # the seam repeats, for the UVs
    r, z = profile[:, 0], profile[:, 1]
    n = len(profile)
    xyz = np.stack(
        [
            r[None] * np.cos(angles)[:, None],
            r[None] * np.sin(angles)[:, None],
            np.tile(z, (sections + 1, 1)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(r), np.diff(z)))])
    uv = np.stack(
        [np.repeat(angles / (2 * np.pi), n), np.tile(arc / max(arc[-1], 1e-9), sections + 1)],
        axis=1,
    )
    faces = []
    for a in range(sections):
        for i in range(n - 1):
            p, q = a * n + i, (a + 1) * n + i
            faces += [[p, q, p + 1], [p + 1, q, q + 1]]
    mesh = trimesh.Trimesh(xyz, np.array(faces), process=False)
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv)
    return mesh


def _vessel(r_bottom: float, r_top: float, height: float, wall: float, base: float) -> NDArray:
    """The (r, z) profile of an open vessel: outside up from the base's centre, over the rim,
    down the inside to the inner floor's centre."""
    return np.array(
        [
            [0.0, 0.0],
            [r_bottom, 0.0],
            [r_top, height],
            [r_top - wall, height],
            [r_bottom - wall * 1.2, base],
            [0.0, base],
        ]
    )


def _handle(radius: float, height: float) -> trimesh.Trimesh:
    """A mug's handle: half a torus standing on the +x side of a body of ``radius``."""
    major, minor = 0.026, 0.0055
    torus = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=32)
    torus.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    keep = torus.vertices[:, 0] >= -1e-9
    faces = torus.faces[keep[torus.faces].all(axis=1)]
    half = trimesh.Trimesh(torus.vertices, faces, process=False)
    half.remove_unreferenced_vertices()
    half.apply_translation([radius - 0.004, 0.0, height * 0.52])
    uv = np.stack([half.vertices[:, 0] * 10.0 % 1.0, half.vertices[:, 2] * 10.0 % 1.0], axis=1)
    half.visual = trimesh.visual.TextureVisuals(uv=uv)
    return half


def mug() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """A 9.5 cm mug (8 cm across) with a handle: (visual, collision)."""
    r, h = 0.04, 0.095
    body = _lathe(_vessel(r * 0.95, r, h, 0.004, 0.006))
    visual = cast(trimesh.Trimesh, trimesh.util.concatenate([body, _handle(r, h)]))
    solid = trimesh.creation.cylinder(radius=r, height=h, sections=SECTIONS)
    solid.apply_translation([0.0, 0.0, h / 2])
    grip = trimesh.creation.box(extents=[0.03, 0.012, 0.06])
    grip.apply_translation([r + 0.012, 0.0, h * 0.52])
    collision = cast(trimesh.Trimesh, trimesh.util.concatenate([solid, grip]))
    return visual, collision


def cup() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """A tapered 8 cm cup, 7 cm across the rim."""
    return _vessel_pair(0.026, 0.035, 0.08)


def bowl() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """A wide, shallow 6 cm bowl, 16 cm across."""
    return _vessel_pair(0.045, 0.08, 0.06)


def _vessel_pair(
    r_bottom: float, r_top: float, h: float
) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    visual = _lathe(_vessel(r_bottom, r_top, h, 0.003, 0.005))
    outline = _lathe(np.array([[0.0, 0.0], [r_bottom, 0.0], [r_top, h], [0.0, h]]))
    closed = trimesh.Trimesh(outline.vertices, outline.faces)  # merged: closed at seam and axis
    closed.update_faces(closed.nondegenerate_faces())
    closed.remove_unreferenced_vertices()
    closed.fix_normals()
    return visual, closed


MESHES = {"mug": mug, "cup": cup, "bowl": bowl}


def write_meshes(root: Path) -> Path:
    """Write every mesh under ``root/meshes``; returns ``root`` (``render_recording``'s
    ``data`` argument)."""
    for name, make in MESHES.items():
        visual, collision = make()
        folder = root / "meshes" / name
        folder.mkdir(parents=True, exist_ok=True)
        visual.export(folder / "textured.obj", include_texture=True)
        collision.export(folder / "collision.obj", include_texture=False)
    return root
