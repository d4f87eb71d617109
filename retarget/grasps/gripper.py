"""The Panda hand's collision geometry in the TCP frame, for grasp collision checks.

Read once from ``assets/robots/panda/panda.xml``: every collision geom (boxes and capsules)
of the bodies that move rigidly with the TCP (``link7``, ``hand``) and of the two fingers. A
finger geom slides along its finger joint's axis; at opening ``w`` (the distance between the
pad faces, 0 to ``GRIPPER_MAX_OPENING_M``) each finger has travelled ``w / 2``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import load_panda_model

RIGID_BODIES = ("link7", "hand")
_BOX, _CAPSULE = int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CAPSULE)


@dataclass(frozen=True, eq=False)
class GripperGeometry:
    """Boxes and capsules posed in the TCP frame with the fingers closed (opening 0).

    ``*_slide`` ``(G, 3)`` is how far each geom moves per metre of opening (half the finger
    joint's axis for a finger geom, zero otherwise).
    """

    box_center: NDArray[np.float64]  # (B, 3)
    box_rotation: NDArray[np.float64]  # (B, 3, 3) geom axes in the TCP frame
    box_half: NDArray[np.float64]  # (B, 3)
    box_slide: NDArray[np.float64]  # (B, 3)
    capsule_a: NDArray[np.float64]  # (K, 3) segment ends
    capsule_b: NDArray[np.float64]  # (K, 3)
    capsule_radius: NDArray[np.float64]  # (K,)
    capsule_slide: NDArray[np.float64]  # (K, 3)

    def penetrated_by(
        self, points_tcp: NDArray[np.float64], opening_m: NDArray[np.float64], margin_m: float
    ) -> NDArray[np.bool_]:
        """For points ``(C, M, 3)`` in each of C TCP frames, whether any lies deeper than
        ``margin_m`` inside a geom of the gripper opened to ``opening_m`` ``(C,)``."""
        hit = np.zeros(points_tcp.shape[0], dtype=bool)
        for i in range(len(self.box_half)):
            center = self.box_center[i] + opening_m[:, None] * self.box_slide[i]  # (C, 3)
            local = (points_tcp - center[:, None]) @ self.box_rotation[i]
            inside = np.all(np.abs(local) < self.box_half[i] - margin_m, axis=-1)
            hit |= inside.any(axis=-1)
        for i in range(len(self.capsule_radius)):
            shift = (opening_m[:, None] * self.capsule_slide[i])[:, None]
            a, axis = self.capsule_a[i] + shift, self.capsule_b[i] - self.capsule_a[i]
            s = np.clip(np.sum((points_tcp - a) * axis, axis=-1) / (axis @ axis), 0.0, 1.0)
            dist = np.linalg.norm(points_tcp - a - s[..., None] * axis, axis=-1)
            hit |= (dist < self.capsule_radius[i] - margin_m).any(axis=-1)
        return hit

    def lowest_point(self, T_world_tcp: NDArray[np.float64], opening_m: NDArray[np.float64]
                     ) -> NDArray[np.float64]:  # fmt: skip
        """The lowest world z ``(C,)`` of the gripper at poses ``(C, 4, 4)``."""
        R, t = T_world_tcp[:, :3, :3], T_world_tcp[:, :3, 3]
        low = np.full(len(T_world_tcp), np.inf)
        for i in range(len(self.box_half)):
            center = self.box_center[i] + opening_m[:, None] * self.box_slide[i]
            z = np.einsum("cj,cj->c", R[:, 2], center) + t[:, 2]
            axes_z = np.einsum("cj,jk->ck", R[:, 2], self.box_rotation[i])  # (C, 3)
            low = np.minimum(low, z - np.abs(axes_z) @ self.box_half[i])
        for i in range(len(self.capsule_radius)):
            shift = opening_m[:, None] * self.capsule_slide[i]
            for end in (self.capsule_a[i], self.capsule_b[i]):
                z = np.einsum("cj,cj->c", R[:, 2], end + shift) + t[:, 2]
                low = np.minimum(low, z - self.capsule_radius[i])
        return low

    @functools.cache  # noqa: B019 (one gripper, built once)
    def surface_points(
        self, spacing_m: float, fingers: bool
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points ``(N, 3)`` on the surfaces of the finger geoms (``fingers``) or of the
        others (TCP frame, opening 0), at most about ``spacing_m`` apart, and each point's
        slide ``(N, 3)``."""
        points, slides = [], []
        for i in range(len(self.box_half)):
            if bool(np.any(self.box_slide[i])) != fingers:
                continue
            local = _box_surface(self.box_half[i], spacing_m)
            points.append(local @ self.box_rotation[i].T + self.box_center[i])
            slides.append(np.tile(self.box_slide[i], (len(local), 1)))
        for i in range(len(self.capsule_radius)):
            if bool(np.any(self.capsule_slide[i])) != fingers:
                continue
            local = _capsule_surface(self.capsule_a[i], self.capsule_b[i], self.capsule_radius[i],
                                     spacing_m)  # fmt: skip
            points.append(local)
            slides.append(np.tile(self.capsule_slide[i], (len(local), 1)))
        return np.concatenate(points), np.concatenate(slides)


def _box_surface(half: NDArray[np.float64], spacing_m: float) -> NDArray[np.float64]:
    axes = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / spacing_m)) + 1)) for h in half]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.any(np.isclose(np.abs(grid), half), axis=-1)
    return np.asarray(grid[on_face])


def _capsule_surface(a: NDArray[np.float64], b: NDArray[np.float64], radius: float,
                     spacing_m: float) -> NDArray[np.float64]:  # fmt: skip
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length
    v = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    n_around = max(8, int(np.ceil(2 * np.pi * radius / spacing_m)))
    phi = 2 * np.pi * np.arange(n_around) / n_around
    ring = np.cos(phi)[:, None] * v + np.sin(phi)[:, None] * w  # (n, 3)
    s = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / spacing_m)) + 1))
    side = (a + s[:, None, None] * axis + radius * ring[None]).reshape(-1, 3)
    caps = [a - radius * u, b + radius * u]
    for theta in np.linspace(np.pi / 8, np.pi / 2, 4, endpoint=False):
        for end, sign in ((a, -1.0), (b, 1.0)):
            caps.extend(end + radius * (np.sin(theta) * ring + sign * np.cos(theta) * u))
    return np.vstack([side, np.array(caps).reshape(-1, 3)])


@functools.cache
def panda_gripper() -> GripperGeometry:
    """The Panda hand's collision geoms in the TCP frame (built once)."""
    model = load_panda_model()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    site = model.site(pc.TCP_SITE).id
    R_world_tcp = data.site_xmat[site].reshape(3, 3)
    p_world_tcp = data.site_xpos[site]
    slide_of_body = {name: np.zeros(3) for name in RIGID_BODIES}
    for body, joint in zip(pc.FINGER_BODY_NAMES, pc.FINGER_JOINT_NAMES, strict=True):
        axis_world = data.xaxis[model.joint(joint).id]
        slide_of_body[body] = 0.5 * (R_world_tcp.T @ axis_world)
    boxes: list[tuple[NDArray[np.float64], ...]] = []
    capsules: list[tuple[NDArray[np.float64], ...]] = []
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        if body not in slide_of_body or model.geom_contype[g] == 0:
            continue
        center = R_world_tcp.T @ (data.geom_xpos[g] - p_world_tcp)
        rotation = R_world_tcp.T @ data.geom_xmat[g].reshape(3, 3)
        size = model.geom_size[g]
        if model.geom_type[g] == _BOX:
            boxes.append((center, rotation, size.copy(), slide_of_body[body]))
        elif model.geom_type[g] == _CAPSULE:
            half = size[1] * rotation[:, 2]
            capsules.append((center - half, center + half, np.array(size[0]), slide_of_body[body]))
        else:
            raise DemoBridgeError(
                f"gripper geom {g} on {body!r} has type {model.geom_type[g]}; "
                "grasp checks handle boxes and capsules"
            )
    return GripperGeometry(
        box_center=np.array([b[0] for b in boxes]),
        box_rotation=np.array([b[1] for b in boxes]),
        box_half=np.array([b[2] for b in boxes]),
        box_slide=np.array([b[3] for b in boxes]),
        capsule_a=np.array([c[0] for c in capsules]),
        capsule_b=np.array([c[1] for c in capsules]),
        capsule_radius=np.array([float(c[2]) for c in capsules]),
        capsule_slide=np.array([c[3] for c in capsules]),
    )
