"""Signed distances and their gradients for the robot's spheres against the active world.

For each knot, every candidate pair (robot sphere vs world sphere, exact primitive (box,
cylinder, capsule), or table; and robot
sphere pairs on non-adjacent links) gets a signed distance ``d`` and a required clearance
``delta``. The active set keeps the ``M`` pairs per knot with the largest ``delta - d``, so a
QP built on it always has ``T * M`` collision rows with 7 nonzeros each. Normals and gradients
are computed only for the pairs that are kept.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from retarget.planner.collision import fast
from retarget.planner.collision.compiled import CompiledChecks
from retarget.planner.collision.pairs import (
    PAIR_BOX,
    PAIR_SELF,
    PAIR_TABLE,
    PAIR_WORLD_SPHERE,
    SELF_GROUP,
    TABLE_GROUP,
    ActiveSet,
    Candidates,
    Clearances,
    padded_active_set,
)
from retarget.planner.collision.robot import RobotSpheres, SphereState
from retarget.planner.collision.sdf import box_sdf, primitive_sdf  # noqa: F401 (re-exported)
from retarget.planner.collision.world import WorldPool


class CollisionModel(CompiledChecks):
    """The robot's spheres (plus any carried object) against a world pool."""

    def __init__(self, robot: RobotSpheres, world: WorldPool, k_nearest: int = 3) -> None:
        self.robot = robot
        self.world = world
        self.k_nearest = k_nearest
        self._tree_key: tuple[bytes, bytes] | None = None
        self._tree: cKDTree | None = None
        self._tree_ids: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self.compiled = fast.available()  # False: the numpy path (the reference)
        self._packs: dict[tuple[object, ...], fast.Packed] = {}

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
            add(d, w.sphere_group[nn], nn, PAIR_WORLD_SPHERE, spheres[:, None])

        boxes = np.flatnonzero(w.group_active[w.prim_group])
        if len(boxes):
            B = len(boxes)
            pts = np.repeat(c.reshape(-1, 3), B, axis=0)
            sdf, _ = primitive_sdf(
                pts,
                np.tile(w.prim_T_world[boxes], (T * S, 1, 1)),
                np.tile(w.prim_size[boxes], (T * S, 1)),
                np.tile(w.prim_kind[boxes], T * S),
                w.planes,
            )
            d = sdf.reshape(T, S, B) - r[None, :, None]
            add(d, w.prim_group[boxes], boxes, PAIR_BOX, spheres[:, None])

        if w.table_z is not None:
            d = c[..., 2] - r[None, :] - w.table_z
            add(d, np.array(TABLE_GROUP), np.array(-1), PAIR_TABLE, spheres)

        pairs = self.robot.self_pairs
        if len(pairs):
            d = np.linalg.norm(c[:, pairs[:, 0]] - c[:, pairs[:, 1]], axis=-1)
            d -= r[pairs[:, 0]] + r[pairs[:, 1]]
            add(d, np.array(SELF_GROUP), pairs[:, 1], PAIR_SELF, pairs[:, 0])

        dist_all = np.concatenate(dist, axis=1)
        group_all = np.concatenate(group, axis=1)
        kind_all, sphere_all = np.concatenate(kind), np.concatenate(sphere)
        # The base link cannot move: its contact with what it stands on is not the planner's.
        fixed = self.robot.parent[state.index[sphere_all]] == 0
        dist_all[:, fixed & (kind_all != PAIR_SELF)] = np.inf
        delta = np.full(dist_all.shape, clear.obstacle_m)
        delta[group_all == TABLE_GROUP] = clear.table_m
        delta[group_all == SELF_GROUP] = clear.self_m
        if clear.taper_groups and clear.taper_m is not None:
            mask = np.isin(group_all, clear.taper_groups)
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
        m = kind == PAIR_WORLD_SPHERE
        if m.any():
            diff = pa[m] - w.sphere_centers[other[m]]
            n[m] = diff / np.maximum(np.linalg.norm(diff, axis=-1), 1e-12)[:, None]
        m = kind == PAIR_SELF
        if m.any():
            diff = pa[m] - state.centers[t_idx[m], other[m]]
            n[m] = diff / np.maximum(np.linalg.norm(diff, axis=-1), 1e-12)[:, None]
        m = kind == PAIR_BOX
        if m.any():
            o = other[m]
            _, n[m] = primitive_sdf(
                pa[m], w.prim_T_world[o], w.prim_size[o], w.prim_kind[o], w.planes
            )
        n[kind == PAIR_TABLE] = (0.0, 0.0, 1.0)
        return n

    def active_set(
        self,
        state: SphereState | None,
        clear: Clearances,
        per_knot: int,
        margin_m: float,
        q: NDArray[np.float64] | None = None,
    ) -> ActiveSet:
        """The ``per_knot`` most critical pairs of every knot, with gradients w.r.t. q_t.

        Given the configurations ``q``, the compiled kernel finds the pairs and ``state``
        (the spheres with Jacobians, which the numpy path needs) may be None."""
        if self.compiled and q is not None:
            return self._active_set_compiled(clear, per_knot, margin_m, q)
        if state is None:
            if q is None:
                raise ValueError("active_set needs the sphere state or the configurations q")
            state = self.robot.evaluate(np.atleast_2d(q))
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
        is_self = kind == PAIR_SELF
        if is_self.any():
            grad_b = np.einsum("tmi,tmij->tmj", n, J[t_idx, np.where(is_self, other, 0)])
            grad -= grad_b * is_self[..., None]
        return padded_active_set(dist, grad, delta, dist < delta + margin_m, group, per_knot)

    def clearance(
        self, q: NDArray[np.float64], clear: Clearances, stop_below: float = -np.inf
    ) -> NDArray[np.float64]:
        """Per configuration, the smallest ``d - delta`` over all pairs, ``(N,)``.

        With ``stop_below``, the compiled path may stop early at a configuration once some
        pair is below it, and report that pair's value (still below ``stop_below``)."""
        Q = np.atleast_2d(q)
        if self.compiled:
            taper = self._taper_rows(clear, len(Q))
            return self._pack(clear)(np.ascontiguousarray(Q, dtype=np.float64), taper, stop_below)
        state = self.robot.evaluate(Q, with_jacobians=False)
        cand = self.candidates(state, clear)
        return np.min(cand.distance - cand.delta, axis=1)

    def min_distance(
        self, q: NDArray[np.float64], groups: tuple[int, ...] | None = None
    ) -> NDArray[np.float64]:
        """Per configuration, the smallest signed distance to the given groups (all if None)."""
        if self.compiled and groups is None:
            return self.clearance(q, Clearances(0.0, 0.0, 0.0))
        if self.compiled and groups is not None:  # other groups and self pairs pushed away
            others = tuple(
                g for g in (*range(len(self.world.groups)), TABLE_GROUP) if g not in groups
            )
            clear = Clearances(0.0, 0.0, -1e9, others, np.array([-1e9]))
            return self.clearance(q, clear)
        state = self.robot.evaluate(np.atleast_2d(q), with_jacobians=False)
        cand = self.candidates(state, Clearances(0.0, 0.0, 0.0))
        d = cand.distance
        if groups is not None:
            d = np.where(np.isin(cand.group, groups), d, np.inf)
        return d.min(axis=1)
