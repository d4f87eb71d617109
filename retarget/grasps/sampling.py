"""Object-frame grasps: antipodal pairs, TCP frames about them, and the frames whose open
gripper stays out of the object. Nothing here depends on where the object stands, so the
result can be cached per object (``cache.py``); the table and the ranking come after.

Sampling runs in rounds of ``num_surface_samples`` until ``max_candidates`` frames are free
or ``max_surface_samples`` have been drawn. One round is plenty on a smooth primitive object;
a scanned mesh, with noisy normals and the buried faces of its overlapping pieces, keeps
fewer pairs per round, and small features (a handle, a rim) need more samples to be found.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.robot.panda_constants import GRIPPER_MAX_OPENING_M
from retarget.grasps.antipodal import ContactPairs, antipodal_pairs, tcp_frames
from retarget.grasps.config import GraspConfig
from retarget.grasps.gripper import panda_gripper
from retarget.grasps.mesh import ObjectGeometry

_CHUNK_POINTS = 400_000  # candidates x points per collision block


@dataclass(frozen=True)
class ObjectFrameGrasps:
    """Collision-free (with the object) TCP frames ``(N, 4, 4)`` in the object frame, the
    index of each frame's pair in ``pairs``, and the opening the gripper approaches with."""

    pairs: ContactPairs
    T_object_tcp: NDArray[np.float64]
    pair: NDArray[np.int64]

    def opening_m(self, finger_clearance_m: float) -> NDArray[np.float64]:
        width = self.pairs.width_m[self.pair]
        return np.minimum(width + 2.0 * finger_clearance_m, GRIPPER_MAX_OPENING_M)


def penetrating(
    geometry: ObjectGeometry,
    T_object_tcp: NDArray[np.float64],
    opening_m: NDArray[np.float64],
    finger_spacing_m: float,
    hand_spacing_m: float,
) -> NDArray[np.bool_]:
    """Whether the open gripper's surface points fall inside the object (its voxel grid).

    The fingers are tested first and the hand only for the frames that pass; the point
    spacing is below the thinnest object feature the tasks have (a 5 mm wall).
    """
    gripper = panda_gripper()
    occupancy = geometry.union_occupancy
    hit = np.zeros(len(T_object_tcp), dtype=bool)
    for fingers, spacing in ((True, finger_spacing_m), (False, hand_spacing_m)):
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


def _round_seed(seed: int, round_index: int) -> int:
    if round_index == 0:
        return seed
    return int(np.random.SeedSequence([seed, round_index]).generate_state(1)[0])


def object_frame_grasps(geometry: ObjectGeometry, cfg: GraspConfig, seed: int) -> ObjectFrameGrasps:
    """Sample rounds of pairs and frames (see the module docstring); the same seed gives the
    same grasps."""
    rng = np.random.default_rng(seed)
    found: list[tuple[ContactPairs, NDArray[np.float64], NDArray[np.int64]]] = []
    free = drawn = 0
    while drawn < cfg.max_surface_samples and (free < cfg.max_candidates or not found):
        pairs = antipodal_pairs(geometry, cfg.num_surface_samples, cfg.friction_coefficient,
                                cfg.min_width_m, cfg.max_width_m, cfg.surface_nudge_m,
                                _round_seed(seed, len(found)))  # fmt: skip
        drawn += cfg.num_surface_samples
        T: NDArray[np.float64] = np.zeros((0, 4, 4))
        pair: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        if len(pairs):
            T, pair = tcp_frames(pairs, cfg.num_approaches, rng)
            width = pairs.width_m[pair]
            opening = np.minimum(width + 2.0 * cfg.finger_clearance_m, GRIPPER_MAX_OPENING_M)
            ok = ~penetrating(geometry, T, opening, cfg.finger_spacing_m, cfg.hand_spacing_m)
            T, pair = T[ok], pair[ok]
        found.append((pairs, T, pair))
        free += len(pair)
    offsets = np.cumsum([0] + [len(p) for p, _, _ in found])
    fields = ("p1", "n1", "p2", "n2", "width_m")
    return ObjectFrameGrasps(
        pairs=ContactPairs(*(np.concatenate([getattr(p, f) for p, _, _ in found]) for f in fields)),
        T_object_tcp=np.concatenate([T for _, T, _ in found]),
        pair=np.concatenate([pair + offsets[i] for i, (_, _, pair) in enumerate(found)]),
    )
