"""Signed distances and their gradients for the robot's spheres against the active world.

For each knot, every candidate pair (robot sphere vs world sphere, box, or table; and robot
sphere pairs on non-adjacent links) gets a signed distance ``d`` and a required clearance
``delta``. The active set keeps the ``M`` pairs per knot with the largest ``delta - d``, so a
QP built on it always has ``T * M`` collision rows with 7 nonzeros each. Normals and gradients
are computed only for the pairs that are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from retarget.collision.robot import RobotSpheres, SphereState
from retarget.collision.world import WorldPool

TABLE_GROUP = -1  # pseudo group id of the table half-space
SELF_GROUP = -2
_WORLD_SPHERE, _BOX, _TABLE, _SELF = 0, 1, 2, 3
_FAR_M = 1e3  # distance reported for padding rows


@dataclass(frozen=True)
class Clearances:
    """Required clearance per pair kind; the taper group's clearance can vary per knot."""

    obstacle_m: float
    table_m: float
    self_m: float = 0.0
    taper_group: int | None = None  # a world group id, or TABLE_GROUP
    taper_m: NDArray[np.float64] | None = None  # (T,) clearance for the taper group per knot
    taper_attached_only: bool = False  # taper only the carried object's pairs (placing)


@dataclass(frozen=True)
class Candidates:
    """All candidate pairs, ``C`` per knot."""

    distance: NDArray[np.float64]  # (T, C)
    delta: NDArray[np.float64]  # (T, C)
    group: NDArray[np.intp]  # (T, C) world group, TABLE_GROUP or SELF_GROUP
    other: NDArray[np.intp]  # (T, C) world sphere id, box id, -1, or the second robot sphere
    kind: NDArray[np.intp]  # (C,)
    sphere: NDArray[np.intp]  # (C,) the robot sphere (index into SphereState)


@dataclass(frozen=True)
class ActiveSet:
    distance: NDArray[np.float64]  # (T, M)
    gradient: NDArray[np.float64]  # (T, M, 7)  d distance / d q_t
    delta: NDArray[np.float64]  # (T, M)
    active: NDArray[np.bool_]  # (T, M)
    group: NDArray[np.intp]  # (T, M)


def box_sdf(
    points: NDArray[np.float64], T_world_box: NDArray[np.float64], half: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Signed distance of ``points (N, 3)`` to boxes ``(N, 4, 4)``, ``(N, 3)``, and its gradient."""
    R, p = T_world_box[..., :3, :3], T_world_box[..., :3, 3]
    local = np.einsum("nji,nj->ni", R, points - p)
    q = np.abs(local) - half
    outside = np.maximum(q, 0.0)
    out_norm = np.linalg.norm(outside, axis=-1)
    sdf = out_norm + np.minimum(q.max(axis=-1), 0.0)
    sign = np.where(local >= 0, 1.0, -1.0)
    grad_out = outside / np.maximum(out_norm, 1e-12)[:, None]
    grad_in = np.zeros_like(local)
    np.put_along_axis(grad_in, np.argmax(q, axis=-1)[:, None], 1.0, axis=-1)
    grad_local = np.where((out_norm > 0)[:, None], grad_out, grad_in) * sign
    return sdf, np.einsum("nij,nj->ni", R, grad_local)


class CollisionModel:
    """The robot's spheres (plus any carried object) against a world pool."""

    def __init__(self, robot: RobotSpheres, world: WorldPool, k_nearest: int = 3) -> None:
        self.robot = robot
        self.world = world
        self.k_nearest = k_nearest
        self._tree_key: tuple[bytes, bytes] | None = None
        self._tree: cKDTree | None = None
        self._tree_ids: NDArray[np.intp] = np.zeros(0, dtype=np.intp)

    def _world_tree(self) -> tuple[cKDTree | None, NDArray[np.intp]]:
        w = self.world
        key = (w.group_active.tobytes(), w.sphere_centers.tobytes())
        if key != self._tree_key:
            ids = np.flatnonzero(w.group_active[w.sphere_group])
            self._tree = cKDTree(w.sphere_centers[ids]) if len(ids) else None
            self._tree_ids = ids
            self._tree_key = key
        return self._tree, self._tree_ids

    def candidates(self, state: SphereState, clear: Clearances) -> Candidates:
        c, r = state.centers, state.radii  # (T, S, 3), (S,)
        T, S = c.shape[:2]
        w = self.world
        spheres = np.arange(S)
        dist, group, other, kind, sphere = [], [], [], [], []

        def add(d: NDArray, g: NDArray, o: NDArray, k: int, s: NDArray) -> None:
            dist.append(d.reshape(T, -1))
            group.append(np.broadcast_to(g, d.shape).reshape(T, -1))
            other.append(np.broadcast_to(o, d.shape).reshape(T, -1))
            kind.append(np.full(d[0].size, k))
            sphere.append(np.broadcast_to(s, d.shape[1:]).reshape(-1))

        tree, ids = self._world_tree()
        if tree is not None:
            k = min(self.k_nearest, len(ids))
            center_dist, nn = tree.query(c.reshape(-1, 3), k=k)
            nn = ids[nn.reshape(T, S, k)]
            d = center_dist.reshape(T, S, k) - r[None, :, None] - w.sphere_radii[nn]
            add(d, w.sphere_group[nn], nn, _WORLD_SPHERE, spheres[:, None])

        boxes = np.flatnonzero(w.group_active[w.box_group])
        if len(boxes):
            B = len(boxes)
            pts = np.repeat(c.reshape(-1, 3), B, axis=0)
            sdf, _ = box_sdf(
                pts,
                np.tile(w.box_T_world[boxes], (T * S, 1, 1)),
                np.tile(w.box_half[boxes], (T * S, 1)),
            )
            d = sdf.reshape(T, S, B) - r[None, :, None]
            add(d, w.box_group[boxes], boxes, _BOX, spheres[:, None])

        if w.table_z is not None:
            d = c[..., 2] - r[None, :] - w.table_z
            add(d, np.array(TABLE_GROUP), np.array(-1), _TABLE, spheres)

        pairs = self.robot.self_pairs
        if len(pairs):
            d = np.linalg.norm(c[:, pairs[:, 0]] - c[:, pairs[:, 1]], axis=-1)
            d -= r[pairs[:, 0]] + r[pairs[:, 1]]
            add(d, np.array(SELF_GROUP), pairs[:, 1], _SELF, pairs[:, 0])

        dist_all = np.concatenate(dist, axis=1)
        group_all = np.concatenate(group, axis=1)
        kind_all, sphere_all = np.concatenate(kind), np.concatenate(sphere)
        # The base link cannot move: its contact with what it stands on is not the planner's.
        fixed = self.robot.parent[state.index[sphere_all]] == 0
        dist_all[:, fixed & (kind_all != _SELF)] = np.inf
        delta = np.full(dist_all.shape, clear.obstacle_m)
        delta[group_all == TABLE_GROUP] = clear.table_m
        delta[group_all == SELF_GROUP] = clear.self_m
        if clear.taper_group is not None and clear.taper_m is not None:
            mask = group_all == clear.taper_group
            if clear.taper_attached_only:
                carried = state.index[sphere_all] >= self.robot.n_robot
                mask &= carried[None, :]
            taper = np.broadcast_to(np.asarray(clear.taper_m)[:, None], dist_all.shape)
            delta[mask] = taper[mask]
        return Candidates(
            dist_all,
            delta,
            group_all,
            np.concatenate(other, axis=1),
            kind_all,
            sphere_all,
        )

    def _normals(
        self, state: SphereState, kind: NDArray, sphere: NDArray, other: NDArray
    ) -> NDArray[np.float64]:
        """Unit normals d(distance)/d(centre of ``sphere``) for selected pairs ``(T, M)``."""
        T = kind.shape[0]
        t_idx = np.broadcast_to(np.arange(T)[:, None], kind.shape)
        pa = state.centers[t_idx, sphere]  # (T, M, 3)
        n = np.zeros(pa.shape)
        w = self.world
        m = kind == _WORLD_SPHERE
        if m.any():
            diff = pa[m] - w.sphere_centers[other[m]]
            n[m] = diff / np.maximum(np.linalg.norm(diff, axis=-1), 1e-12)[:, None]
        m = kind == _SELF
        if m.any():
            diff = pa[m] - state.centers[t_idx[m], other[m]]
            n[m] = diff / np.maximum(np.linalg.norm(diff, axis=-1), 1e-12)[:, None]
        m = kind == _BOX
        if m.any():
            _, n[m] = box_sdf(pa[m], w.box_T_world[other[m]], w.box_half[other[m]])
        n[kind == _TABLE] = (0.0, 0.0, 1.0)
        return n

    def active_set(
        self, state: SphereState, clear: Clearances, per_knot: int, margin_m: float
    ) -> ActiveSet:
        """The ``per_knot`` most critical pairs of every knot, with gradients w.r.t. q_t."""
        cand = self.candidates(state, clear)
        T, C = cand.distance.shape
        M = min(per_knot, C)
        score = cand.delta - cand.distance  # > 0: violated
        if M < C:
            pick = np.argpartition(-score, M - 1, axis=1)[:, :M]
        else:
            pick = np.tile(np.arange(C), (T, 1))

        def take(a: NDArray) -> NDArray:
            return np.take_along_axis(a, pick, axis=1)

        dist, delta, group, other = (
            take(a) for a in (cand.distance, cand.delta, cand.group, cand.other)
        )
        kind, sphere = cand.kind[pick], cand.sphere[pick]
        n = self._normals(state, kind, sphere, other)
        t_idx = np.arange(T)[:, None]
        J = state.jacobians  # (T, S, 3, 7)
        grad = np.einsum("tmi,tmij->tmj", n, J[t_idx, sphere])
        is_self = kind == _SELF
        if is_self.any():
            grad_b = np.einsum("tmi,tmij->tmj", n, J[t_idx, np.where(is_self, other, 0)])
            grad -= grad_b * is_self[..., None]
        active = dist < delta + margin_m
        if M < per_knot:  # pad to the fixed row count
            pad = ((0, 0), (0, per_knot - M))
            dist = np.pad(dist, pad, constant_values=_FAR_M)
            delta, active = np.pad(delta, pad), np.pad(active, pad)
            group = np.pad(group, pad, constant_values=SELF_GROUP)
            grad = np.pad(grad, (*pad, (0, 0)))
        return ActiveSet(dist, grad, delta, active, group)

    def clearance(self, q: NDArray[np.float64], clear: Clearances) -> NDArray[np.float64]:
        """Per configuration, the smallest ``d - delta`` over all pairs, ``(N,)``."""
        state = self.robot.evaluate(np.atleast_2d(q), with_jacobians=False)
        cand = self.candidates(state, clear)
        return np.min(cand.distance - cand.delta, axis=1)

    def min_distance(
        self, q: NDArray[np.float64], groups: tuple[int, ...] | None = None
    ) -> NDArray[np.float64]:
        """Per configuration, the smallest signed distance to the given groups (all if None)."""
        state = self.robot.evaluate(np.atleast_2d(q), with_jacobians=False)
        cand = self.candidates(state, Clearances(0.0, 0.0, 0.0))
        d = cand.distance
        if groups is not None:
            d = np.where(np.isin(cand.group, groups), d, np.inf)
        return d.min(axis=1)
