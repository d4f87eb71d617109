"""The compiled side of ``CollisionModel``: packing its state for the numba kernels.

A ``Packed`` state is cached per (robot, world, masks, clearances) and rebuilt only when one
of them changes (the robot and the world count their changes in ``version``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from retarget.planner.collision import fast, fast_active
from retarget.planner.collision.pairs import (
    FAR_M,
    SELF_GROUP,
    TABLE_GROUP,
    ActiveSet,
    Clearances,
    padded_active_set,
)

if TYPE_CHECKING:
    from retarget.planner.collision.robot import RobotSpheres
    from retarget.planner.collision.world import WorldPool

CHECK_CAP_M = 0.06  # checkers report clearances above this as this (they cull beyond it);
# the motion check needs no more: its first samples are 4 cm of travel apart


class CompiledChecks:
    """Mixed into ``CollisionModel``: the compiled clearance, checker and active set."""

    robot: RobotSpheres
    world: WorldPool
    compiled: bool
    _packs: dict[tuple[object, ...], fast.Packed]

    def clearance(
        self, q: NDArray[np.float64], clear: Clearances, stop_below: float = -np.inf
    ) -> NDArray[np.float64]:
        raise NotImplementedError  # CollisionModel's

    def _active_set_compiled(
        self,
        clear: Clearances,
        per_knot: int,
        margin_m: float,
        q: NDArray[np.float64],
    ) -> ActiveSet:
        Q = np.atleast_2d(q)
        T = len(Q)
        _, d, delta, _, _, _, group, gradient = fast_active.active_pairs(
            self._pack(clear), Q, self._taper_rows(clear, T), margin_m, 4 * per_knot
        )
        K = d.shape[1]
        M = min(per_knot, K)
        pick = np.argpartition(d - delta, M - 1, axis=1)[:, :M] if M < K else np.arange(K)
        pick = np.broadcast_to(pick, (T, M))

        def take(a: NDArray) -> NDArray:
            return np.take_along_axis(a, pick, axis=1)

        dist, dl, gr = take(d), take(delta), take(group)
        grad = np.take_along_axis(gradient, pick[..., None], axis=1)
        live = np.isfinite(dist)
        dist = np.where(live, dist, FAR_M)
        dl = np.where(live, dl, 0.0)
        gr = np.where(live, gr, SELF_GROUP)
        return padded_active_set(dist, grad, dl, live, gr, per_knot)

    def _body_ids(self, idx: NDArray[np.intp]) -> NDArray[np.intp]:
        names = [self.robot.body_names[i] for i in idx]
        order = {name: k for k, name in enumerate(dict.fromkeys(names))}
        return np.array([order[name] for name in names], dtype=np.intp)

    @staticmethod
    def _taper_rows(clear: Clearances, n: int) -> NDArray[np.float64]:
        taper = np.zeros(n)
        if clear.taper_m is not None and clear.taper_groups:
            taper[:] = np.broadcast_to(np.asarray(clear.taper_m, dtype=np.float64), n)
        return taper

    def checker(self, clear: Clearances) -> Checker:
        """A fast clearance check for a fixed ``clear``, valid until the masks, the gripper
        or the world change (see ``Checker``)."""
        t0 = 0.0 if clear.taper_m is None else float(np.ravel(clear.taper_m)[0])
        if not self.compiled:
            return Checker(
                t0, None, lambda Q, rows: self.clearance(Q, replace(clear, taper_m=rows))
            )
        return Checker(t0, self._pack(clear), None)

    def _pack(self, clear: Clearances) -> fast.Packed:
        r, w = self.robot, self.world
        key = (
            r.version,
            w.version,
            w.group_active.tobytes(),
            clear.obstacle_m,
            clear.table_m,
            clear.self_m,
            clear.taper_groups,
            clear.taper_attached_only,
        )
        packed = self._packs.get(key)
        if packed is None:
            if len(self._packs) >= 16:
                self._packs.clear()
            idx, local, radii = r.live()
            taper = clear.taper_groups
            ws = np.flatnonzero(w.group_active[w.sphere_group])
            ps = np.flatnonzero(w.group_active[w.prim_group])
            packed = fast.pack(
                r.T_world_base,
                local,
                radii,
                r.parent[idx],
                idx >= r.n_robot,
                w.sphere_centers[ws],
                w.sphere_radii[ws],
                np.isin(w.sphere_group[ws], taper),
                w.sphere_group[ws],
                w.prim_T_world[ps],
                w.prim_size[ps],
                w.prim_kind[ps],
                np.isin(w.prim_group[ps], taper),
                w.prim_group[ps],
                w.planes,
                w.table_z,
                TABLE_GROUP in taper,
                _live_pairs(r.self_pairs, idx),
                (clear.obstacle_m, clear.table_m, clear.self_m),
                clear.taper_attached_only,
                self._body_ids(idx),
            )
            self._packs[key] = packed
        return packed


def _live_pairs(pairs: NDArray[np.intp], live: NDArray[np.intp]) -> NDArray[np.intp]:
    """Self pairs re-indexed into the live spheres (robot spheres are always live and first)."""
    pos = np.full(int(live.max(initial=0)) + 1, -1)
    pos[live] = np.arange(len(live))
    return pos[pairs].reshape(-1, 2)


@dataclass(frozen=True)
class Checker:
    """``check(Q, stop_below, taper=None) -> clearance (N,)``: the taper groups' clearance is
    ``taper (N,)`` per row, or else ``taper0`` (the clearances' first taper value). The
    compiled path (``packed``, also used whole by the motion check) stops early below
    ``stop_below`` and reports clearances above ``CHECK_CAP_M`` as the cap; without it,
    ``reference`` (the numpy path) computes them exactly."""

    taper0: float
    packed: fast.Packed | None
    reference: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]] | None

    def __call__(
        self, Q: NDArray[np.float64], stop_below: float, taper: NDArray | None = None
    ) -> NDArray[np.float64]:
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        rows = np.full(len(Q), self.taper0) if taper is None else np.asarray(taper, np.float64)
        if self.packed is not None:
            return self.packed(Q, rows, stop_below, CHECK_CAP_M)
        assert self.reference is not None
        return self.reference(Q, rows)
