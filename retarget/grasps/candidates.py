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

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.scene.spec import ObjectSpec
from retarget.grasps import cache
from retarget.grasps.config import GraspConfig
from retarget.grasps.gripper import panda_gripper
from retarget.grasps.mesh import ObjectGeometry, object_geometry
from retarget.grasps.sampling import ObjectFrameGrasps, object_frame_grasps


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
    ``geometry`` may be passed to reuse ``object_geometry(obj)`` across calls. For an
    object with mesh parts the object-frame grasps are cached on disk (``cache.py``; off
    with ``config.cache``), and a hit needs no geometry at all. The same arguments and seed
    give the same list.
    """
    cfg = config or GraspConfig()
    limit = max_candidates if max_candidates is not None else cfg.max_candidates
    grasps = _object_frame(obj, cfg, seed, geometry)
    if len(grasps.pair) == 0:
        return []
    pairs, pair = grasps.pairs, grasps.pair
    T_object_tcp = grasps.T_object_tcp.copy()
    width, opening = pairs.width_m[pair], grasps.opening_m(cfg.finger_clearance_m)

    T_wo = T_world_object.as_matrix()
    low = panda_gripper().lowest_point(T_wo @ T_object_tcp, opening)
    ok = low >= table_z + cfg.table_clearance_m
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


def _object_frame(
    obj: ObjectSpec, cfg: GraspConfig, seed: int, geometry: ObjectGeometry | None
) -> ObjectFrameGrasps:
    key = cache.cache_key(obj, cfg, seed) if cfg.cache else None
    cached = cache.read(key) if key is not None else None
    if cached is not None:
        return cached
    grasps = object_frame_grasps(geometry or object_geometry(obj), cfg, seed)
    if key is not None:
        cache.write(key, grasps)
    return grasps
