"""The MJCF of a rendered test recording: textured table, the objects, a distractor, two lights
that change over the recording, the hand, and a rectified stereo pair in OpenCV's axes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge.recording.hand_body import HandBody

WIDTH, HEIGHT, FOVY_DEG, BASELINE_M = 640, 480, 50.0, 0.06


def look_at_cv(eye: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """World-from-camera rotation, OpenCV axes (z forward, y down)."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def noise_png(path: Path, seed: int, size: int, blur: float, tint: tuple[int, int, int]) -> None:
    """A colour-noise texture around ``tint`` (RGB), written as PNG."""
    rng = np.random.default_rng(seed)
    img = rng.random((size, size, 3)).astype(np.float32)
    img = np.asarray(cv2.GaussianBlur(img, (0, 0), blur), np.float32)
    img = (img - img.min()) / max(float(img.max() - img.min()), 1e-6)
    img = (0.45 * img + 0.55 * np.array(tint, np.float32) / 255.0) * 255
    cv2.imwrite(str(path), np.clip(img[:, :, ::-1], 0, 255).astype(np.uint8))


@dataclass(frozen=True)
class SceneParts:
    assets: Path  # folder of the generated textures
    meshes: dict[str, Path]  # body name -> visual mesh (objects and distractors)
    textures: dict[str, Path]  # body name -> its texture
    eye: NDArray[np.float64]  # left camera position
    R_cam: NDArray[np.float64]  # world-from-camera rotation, OpenCV axes
    hand: HandBody | None


def mjcf(parts: SceneParts) -> str:
    R = parts.R_cam

    def cam(name: str, pos: NDArray) -> str:
        x, y = R[:, 0], -R[:, 1]  # MuJoCo: x right, y up
        return (
            f'<camera name="{name}" pos="{pos[0]} {pos[1]} {pos[2]}" fovy="{FOVY_DEG}" '
            f'xyaxes="{x[0]} {x[1]} {x[2]} {y[0]} {y[1]} {y[2]}"/>'
        )

    assets = [
        f'<texture name="table" type="2d" file="{parts.assets / "table.png"}"/>',
        '<material name="table" texture="table" texrepeat="3 3"/>',
    ]
    bodies = []
    for name, mesh in parts.meshes.items():
        assets += [
            f'<texture name="{name}" type="2d" file="{parts.textures[name]}"/>',
            f'<material name="{name}" texture="{name}" specular="0.3"/>',
            f'<mesh name="{name}" file="{mesh}"/>',
        ]
        bodies.append(
            f'<body name="{name}" mocap="true"><geom type="mesh" mesh="{name}" '
            f'material="{name}" contype="0" conaffinity="0"/></body>'
        )
    if parts.hand is not None:
        assets.append(parts.hand.assets_xml(parts.assets / "skin.png"))
        bodies.append(parts.hand.bodies_xml())
    right_eye = parts.eye + BASELINE_M * R[:, 0]
    return f"""<mujoco>
  <visual><global offwidth="{WIDTH}" offheight="{HEIGHT}"/><quality shadowsize="1024"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.2 0.2 0.2"/></visual>
  <asset>{"".join(assets)}</asset>
  <worldbody>
    <light name="key" pos="0.4 -0.3 1.5" dir="0 0.2 -1" diffuse="0.6 0.6 0.6" castshadow="true"/>
    <light name="fill" pos="0.8 0.6 1.2" dir="-0.3 -0.4 -1" diffuse="0.35 0.35 0.35"
      castshadow="false"/>
    <geom type="box" size="0.8 0.6 0.025" pos="0.45 0 -0.025" material="table"/>
    {"".join(bodies)}
    {cam("left", parts.eye)}
    {cam("right", right_eye)}
  </worldbody>
</mujoco>"""


def light_schedule(t_s: float, seed: int) -> tuple[float, float, NDArray[np.float64]]:
    """(key gain, fill gain, key light offset) at ``t_s``: slow changes of brightness and
    direction, as a cloud or a person moving past a window gives."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 3)
    key = 1.0 + 0.3 * np.sin(2 * np.pi * t_s / 5.0 + phase[0])
    fill = 1.0 + 0.4 * np.sin(2 * np.pi * t_s / 3.3 + phase[1])
    offset = 0.25 * np.array([np.sin(2 * np.pi * t_s / 7 + phase[2]), np.cos(t_s / 2), 0.0])
    return float(key), float(fill), offset
