"""Where the rendered recording's objects are over time, and where its camera looks from.

The demo's moving objects follow their synthetic paths with a scanned YCB mesh each (the mesh
lifted so that it stands on the table where the demo's object does). Motions that move one
object get the other one standing by, and every recording gets an untracked bowl as clutter,
each at a spot clear of the moving object's whole path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge.recording.scene_xml import noise_png
from demobridge_env.pose import Pose

CAMERA_OFFSET_M = np.array([0.15, -0.50, 0.42])  # from the objects: over the person's side
FRAME_MARGIN_PX = 50
CLEARANCE_M = 0.17  # a standing object's centre this far from any moving object's path


@dataclass
class ObjectPaths:
    mesh_dir: Path
    cup_mesh: str
    poses: dict[str, NDArray[np.float64]] = field(default_factory=dict)  # (T, 4, 4) mesh frame
    visual: dict[str, Path] = field(default_factory=dict)
    collision: dict[str, Path] = field(default_factory=dict)
    tracked: list[str] = field(default_factory=list)
    moving: list[str] = field(default_factory=list)

    def add(self, name: str, scan: str, track: NDArray[np.float64], tracked: bool) -> None:
        visual = self.mesh_dir / scan / "textured.obj"
        lift = -float(trimesh.load(visual, force="mesh").bounds[0, 2])
        T_obj_mesh = np.eye(4)
        T_obj_mesh[2, 3] = lift
        self.poses[name] = np.asarray(track @ T_obj_mesh)
        self.visual[name] = visual
        self.collision[name] = self.mesh_dir / scan / "collision.obj"
        if tracked:
            self.tracked.append(name)
        if np.ptp(track[:, :3, 3], axis=0).max() > 0.01:
            self.moving.append(name)

    def textures(self, assets: Path, seed: int) -> dict[str, Path]:
        """Each body's texture: the mug's scan has no texture file (a colour noise is painted
        on its UVs), the cups keep their scan's own, the bowl gets a noise."""
        out: dict[str, Path] = {}
        tints = {"mug": (200, 80, 60), "bowl": (90, 150, 110)}
        for name in self.poses:
            scan_texture = self.visual[name].parent / "texture_map.jpg"
            path = assets / f"{name}.png"
            if name in tints or not scan_texture.exists():
                noise_png(path, seed + 10 + len(out), 512, 3.0, tints.get(name, (120, 120, 200)))
            else:
                img = cv2.imread(str(scan_texture))
                if img is None:
                    raise FileNotFoundError(scan_texture)
                cv2.imwrite(str(path), img)
            out[name] = path
        return out

    def camera_eye_target(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The left camera's eye and target: looking at the middle of the tracked objects'
        paths from ``CAMERA_OFFSET_M``, backed off (up to 1.6 times as far) until every
        tracked object's centre and top stay ``FRAME_MARGIN_PX`` inside the image."""
        from demobridge.recording.scene_xml import FOVY_DEG, HEIGHT, WIDTH, look_at_cv

        centres = np.vstack([self.poses[n][:, :3, 3] for n in self.tracked])
        lo, hi = centres[:, :2].min(axis=0), centres[:, :2].max(axis=0)
        target = np.array([*(lo + hi) / 2, 0.10])
        tops = centres + [0.0, 0.0, 0.06]
        f = (HEIGHT / 2) / np.tan(np.radians(FOVY_DEG / 2))
        for scale in np.linspace(1.0, 1.6, 13):
            eye = target + scale * CAMERA_OFFSET_M
            R = look_at_cv(eye, target)
            cam = (np.vstack([centres, tops]) - eye) @ R
            u = f * cam[:, 0] / cam[:, 2] + WIDTH / 2
            v = f * cam[:, 1] / cam[:, 2] + HEIGHT / 2
            m = FRAME_MARGIN_PX
            if (u > m).all() and (u < WIDTH - m).all() and (v > m).all() and (v < HEIGHT - m).all():
                break
        return eye, target


def _clear_spot(
    rng: np.random.Generator, around: NDArray[np.float64], avoid: NDArray[np.float64]
) -> NDArray[np.float64]:
    """A table spot near ``around`` at least ``CLEARANCE_M`` from every point of ``avoid``."""
    for radius in np.linspace(0.18, 0.35, 18):
        for angle in rng.permutation(np.linspace(-np.pi, np.pi, 24, endpoint=False)):
            xy = around + radius * np.array([np.cos(angle), np.sin(angle)])
            if np.linalg.norm(avoid[:, :2] - xy, axis=1).min() >= CLEARANCE_M:
                return xy
    raise RuntimeError("no clear spot for a standing object")


def object_paths(case, mesh_dir: Path, cup_mesh: str, seed: int) -> ObjectPaths:
    """The tracked objects' and the distractor's paths for a ``PatternDemo``."""
    for scan in ("mug", cup_mesh, "bowl"):
        if not (mesh_dir / scan / "textured.obj").is_file():
            raise FileNotFoundError(mesh_dir / scan / "textured.obj")
    rng = np.random.default_rng((seed, 11))
    demo = case.clean
    n = demo.num_frames
    paths = ObjectPaths(mesh_dir.resolve(), cup_mesh)
    tracks = {
        name: np.stack([Pose.from_array(p).as_matrix() for p in poses])
        for name, poses in demo.object_poses.items()
    }
    for name, track in tracks.items():
        paths.add(name, "mug" if name == "mug" else cup_mesh, track, tracked=True)
    moving = np.vstack([t[:, :3, 3] for t in tracks.values()])
    start = np.mean([t[0, :2, 3] for t in tracks.values()], axis=0)
    extra = [("cup", cup_mesh, True)] if "cup" not in tracks else []
    for name, scan, tracked in [*extra, ("bowl", "bowl", False)]:
        avoid = np.vstack([moving, *[p[:1, :3, 3] for p in paths.poses.values()]])
        T = np.eye(4)
        T[:2, 3] = _clear_spot(rng, start, avoid)
        T[:3, :3] = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), [0, 0, 1])[
            :3, :3
        ]
        paths.add(name, scan, np.tile(T, (n, 1, 1)), tracked)
    return paths
