"""Ranked, collision-free antipodal grasps for the Panda hand.

``grasp_candidates`` samples antipodal contact pairs (``antipodal.py``), turns a TCP frame
about each pair's closing axis, drops the frames whose open gripper would penetrate the
object or reach below the table, and ranks the rest by their distance to the demonstrated
TCP pose at contact.

Conventions: ``T_object_tcp`` is the TCP in the object's frame (the ``ObjectSpec`` frame),
with the TCP frame of ``demobridge_env.robot.kinematics``: z is the approach (from the hand
into the object), y the finger closing axis, and the origin is midway between the two
contacts, where the pad centres close. ``width_m`` is the distance between the contacts; the
gripper approaches opened to ``opening_m = min(width_m + 2 * finger_clearance_m,
GRIPPER_MAX_OPENING_M)`` (the distance between the pad faces; each finger's travel, the
gripper command, is half of it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from demobridge_env.configfile import load_dataclass
from demobridge_env.paths import configs_dir
from demobridge_env.pose import Pose
from demobridge_env.robot.panda_constants import GRIPPER_MAX_OPENING_M
from demobridge_env.scene.spec import ObjectSpec
from retarget.grasps.antipodal import antipodal_pairs, tcp_frames
from retarget.grasps.gripper import panda_gripper
from retarget.grasps.mesh import ObjectGeometry, object_geometry

_CHUNK_POINTS = 400_000  # candidates x points per collision block


@dataclass(frozen=True)
class GraspConfig:
    """Grasp sampling and ranking settings. ``load()`` reads ``configs/grasps.yaml``."""

    num_surface_samples: int = 250
    num_approaches: int = 12
    friction_coefficient: float = 0.5
    min_width_m: float = 0.004
    finger_clearance_m: float = 0.004
    surface_nudge_m: float = 5e-4
    finger_spacing_m: float = 0.003
    hand_spacing_m: float = 0.006
    table_clearance_m: float = 0.003
    angle_weight_m_per_rad: float = 0.05
    closing_weight_m_per_rad: float = 0.01
    max_candidates: int = 64

    def __post_init__(self) -> None:
        problems = []
        for name in ("num_surface_samples", "num_approaches", "max_candidates"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("friction_coefficient", "min_width_m", "surface_nudge_m",
                     "finger_spacing_m", "hand_spacing_m"):  # fmt: skip
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("finger_clearance_m", "table_clearance_m",
                     "angle_weight_m_per_rad", "closing_weight_m_per_rad"):  # fmt: skip
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.min_width_m < self.max_width_m:
            problems.append(
                f"min_width_m ({self.min_width_m}) must be below GRIPPER_MAX_OPENING_M - "
                f"2 * finger_clearance_m ({self.max_width_m})"
            )
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def max_width_m(self) -> float:
        return GRIPPER_MAX_OPENING_M - 2.0 * self.finger_clearance_m

    @classmethod
    def load(cls, path: Path | None = None) -> GraspConfig:
        return load_dataclass(cls, path or configs_dir() / "grasps.yaml")


@dataclass(frozen=True)
class GraspCandidate:
    """One grasp (see the module docstring for frames). Lower ``score`` is better."""

    T_object_tcp: Pose
    width_m: float
    opening_m: float
    score: float
    contacts_object: NDArray[np.float64]  # (2, 3) contact points, object frame, along +y
    normals_object: NDArray[np.float64]  # (2, 3) their outward surface normals

    def T_world_tcp(self, T_world_object: Pose) -> Pose:
        return T_world_object @ self.T_object_tcp


def _penetrating(
    geometry: ObjectGeometry,
    T_object_tcp: NDArray[np.float64],
    opening_m: NDArray[np.float64],
    cfg: GraspConfig,
) -> NDArray[np.bool_]:
    """Whether the open gripper's surface points fall inside the object (its voxel grid).

    The fingers are tested first and the hand only for the frames that pass; the point
    spacing is below the thinnest object feature the tasks have (a 5 mm wall).
    """
    gripper = panda_gripper()
    occupancy = geometry.union_occupancy
    hit = np.zeros(len(T_object_tcp), dtype=bool)
    for fingers, spacing in ((True, cfg.finger_spacing_m), (False, cfg.hand_spacing_m)):
        points, slide = gripper.surface_points(spacing, fingers=fingers)
        points32, slide32 = points.astype(np.float32), slide.astype(np.float32)
        todo = np.flatnonzero(~hit)
        per_block = max(1, _CHUNK_POINTS // len(points))
        for s in range(0, len(todo), per_block):
            idx = todo[s : s + per_block]
            # float32 (sub-micrometre error here) halves the cost of the big arrays.
            T, w = T_object_tcp[idx].astype(np.float32), opening_m[idx].astype(np.float32)
            local = points32[None] + w[:, None, None] * slide32[None]  # (C, N, 3) TCP frame
            in_object = local @ T[:, :3, :3].transpose(0, 2, 1) + T[:, None, :3, 3]
            hit[idx] = occupancy.contains(in_object).any(axis=-1)
    return hit


def _angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _scores(
    T_object_tcp: NDArray[np.float64], T_object_demo: NDArray[np.float64] | None,
    down_object: NDArray[np.float64], cfg: GraspConfig,
) -> NDArray[np.float64]:  # fmt: skip
    """Position distance plus weighted approach and closing-axis angles to the demo; with no
    demo, the approach's angle from straight down (a top grasp is the usual default)."""
    z = T_object_tcp[:, :3, 2]
    if T_object_demo is None:
        return cfg.angle_weight_m_per_rad * _angle(z, down_object)
    position = np.linalg.norm(T_object_tcp[:, :3, 3] - T_object_demo[:3, 3], axis=-1)
    approach = _angle(z, T_object_demo[:3, 2])
    closing = np.arccos(np.clip(np.abs(T_object_tcp[:, :3, 1] @ T_object_demo[:3, 1]), 0.0, 1.0))
    return np.asarray(
        position + cfg.angle_weight_m_per_rad * approach + cfg.closing_weight_m_per_rad * closing
    )


def grasp_candidates(
    obj: ObjectSpec,
    T_world_object: Pose,
    T_world_tcp_demo: Pose | None = None,
    *,
    table_z: float = 0.0,
    seed: int = 0,
    max_candidates: int | None = None,
    config: GraspConfig | None = None,
    geometry: ObjectGeometry | None = None,
) -> list[GraspCandidate]:
    """Collision-free antipodal grasps of ``obj`` at ``T_world_object``, best first.

    ``T_world_tcp_demo`` is the demonstrated TCP at contact (e.g. from
    ``retarget.hand_gripper``); each candidate's closing axis is signed to agree with it.
    ``geometry`` may be passed to reuse ``object_geometry(obj)`` across calls. The same
    arguments and seed give the same list.
    """
    cfg = config or GraspConfig()
    limit = max_candidates if max_candidates is not None else cfg.max_candidates
    geom = geometry or object_geometry(obj)
    rng = np.random.default_rng(seed)
    pairs = antipodal_pairs(geom, cfg.num_surface_samples, cfg.friction_coefficient,
                            cfg.min_width_m, cfg.max_width_m, cfg.surface_nudge_m,
                            seed)  # fmt: skip
    if len(pairs) == 0:
        return []
    T_object_tcp, pair = tcp_frames(pairs, cfg.num_approaches, rng)
    width = pairs.width_m[pair]
    opening = np.minimum(width + 2.0 * cfg.finger_clearance_m, GRIPPER_MAX_OPENING_M)

    T_wo = T_world_object.as_matrix()
    low = panda_gripper().lowest_point(T_wo @ T_object_tcp, opening)
    ok = low >= table_z + cfg.table_clearance_m
    idx = np.flatnonzero(ok)
    ok[idx] = ~_penetrating(geom, T_object_tcp[idx], opening[idx], cfg)

    T_object_tcp, pair, width, opening = T_object_tcp[ok], pair[ok], width[ok], opening[ok]
    T_object_demo = None
    flip: NDArray[np.bool_] = np.zeros(len(pair), dtype=bool)
    if T_world_tcp_demo is not None:
        T_object_demo = np.linalg.inv(T_wo) @ T_world_tcp_demo.as_matrix()
        flip = np.asarray(T_object_tcp[:, :3, 1] @ T_object_demo[:3, 1] < 0)
        T_object_tcp[flip, :3, :2] *= -1.0  # a half turn about z: the same grasp
    down_object = T_wo[:3, :3].T @ np.array([0.0, 0.0, -1.0])
    score = _scores(T_object_tcp, T_object_demo, down_object, cfg)
    order = np.argsort(score, kind="stable")[:limit]
    sign = np.where(flip, -1, 1)
    return [
        GraspCandidate(
            T_object_tcp=Pose.from_matrix(T_object_tcp[i]),
            width_m=float(width[i]),
            opening_m=float(opening[i]),
            score=float(score[i]),
            contacts_object=np.stack([pairs.p1[pair[i]], pairs.p2[pair[i]]])[:: sign[i]],
            normals_object=np.stack([pairs.n1[pair[i]], pairs.n2[pair[i]]])[:: sign[i]],
        )
        for i in order
    ]
