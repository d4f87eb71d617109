"""Compiled clearance checks: FK and every sphere-vs-world distance in one numba kernel.

``CollisionModel.clearance`` answers "how far is each configuration from violating its
clearances" for routing, IK results and plan audits. The numpy path builds every candidate
pair for a batch; this kernel walks the same pairs per configuration with culling (bounding
spheres around chunks of world spheres and around each primitive) and an optional early
exit, so a single check costs microseconds and a batch runs at hundreds of thousands of
configurations per second. It computes the same quantity as the numpy path, which stays the
reference (``tests/retarget/test_fast_clearance.py`` compares them).

numba is an optional extra (``.[fast]``, installed by ``make setup``). Without it,
``available()`` is False and callers use the numpy path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.robot.panda_constants import DH_A, DH_ALPHA, DH_D

numba: Any
try:  # an optional extra; the core never requires it
    import numba
except ImportError:  # pragma: no cover - exercised where the extra is absent
    numba = None

CHUNK = 8  # world spheres per culling chunk
_BOX, _CYLINDER, _CAPSULE, _CONVEX = 0, 1, 2, 3  # retarget.planner.collision.world's kind codes


def available() -> bool:
    return numba is not None


@dataclass(frozen=True)
class Packed:
    """Everything the kernel reads, for one robot/world/clearance state."""

    arrays: tuple[Any, ...]

    def __call__(
        self,
        Q: NDArray[np.float64],
        taper: NDArray[np.float64],
        stop_below: float = -np.inf,
        cap: float = np.inf,
    ) -> NDArray[np.float64]:
        """``min(clearance, cap)`` per row of ``Q (N, 7)``; ``taper (N,)`` is the tapered
        clearance per row. Past ``cap`` the kernel culls, so a cap makes checks cheaper."""
        out = np.empty(len(Q))
        KERNEL(Q, taper, stop_below, cap, out, *self.arrays)
        return out


def pack(
    T_world_base: NDArray[np.float64],
    local: NDArray[np.float64],
    radii: NDArray[np.float64],
    parent: NDArray[np.intp],
    carried: NDArray[np.bool_],
    world_centers: NDArray[np.float64],
    world_radii: NDArray[np.float64],
    world_taper: NDArray[np.bool_],
    world_group: NDArray[np.intp],
    prim_T: NDArray[np.float64],
    prim_size: NDArray[np.float64],
    prim_kind: NDArray[np.intp],
    prim_taper: NDArray[np.bool_],
    prim_group: NDArray[np.intp],
    planes: NDArray[np.float64],
    table_z: float | None,
    table_taper: bool,
    self_pairs: NDArray[np.intp],
    deltas: tuple[float, float, float],
    taper_attached_only: bool,
    body: NDArray[np.intp] | None = None,
) -> Packed:
    """Arrays for the kernel. ``local`` are the live spheres' centres in their parent frames
    (0 base, 1..7 links); ``*_taper`` flag the world shapes whose clearance is tapered;
    ``body`` numbers the rigid body each sphere is on (runs of one body are culled together
    by their bounding sphere; default: by parent frame)."""
    order = _chunk_order(world_centers, world_taper)
    wc, wr, wt = world_centers[order], world_radii[order], world_taper[order]
    wg = np.asarray(world_group)[order]
    starts = np.arange(0, len(wc) + CHUNK, CHUNK).clip(max=len(wc))
    starts = np.unique(np.append(starts, len(wc)))
    cc = np.zeros((len(starts) - 1, 3))
    cr = np.zeros(len(starts) - 1)
    for i in range(len(starts) - 1):
        a, b = starts[i], starts[i + 1]
        cc[i] = wc[a:b].mean(axis=0)
        cr[i] = float((np.linalg.norm(wc[a:b] - cc[i], axis=1) + wr[a:b]).max())
    size = np.asarray(prim_size, dtype=np.float64).reshape(-1, 3)
    kind = np.asarray(prim_kind, dtype=np.int64)
    bound = np.select(
        [kind == _BOX, kind == _CYLINDER, kind == _CAPSULE],
        [np.linalg.norm(size, axis=1), np.hypot(size[:, 0], size[:, 1]), size[:, 0] + size[:, 1]],
        default=size[:, 2],  # a convex piece keeps its bounding radius there
    )
    P = np.asarray(prim_T, dtype=np.float64).reshape(-1, 4, 4)
    dh = np.stack([DH_A, DH_D, DH_ALPHA], axis=1).astype(np.float64)
    robot = np.column_stack([local, radii, parent, carried]).astype(np.float64)
    world = np.column_stack([wc.reshape(-1, 3), wr, wt, wg]).astype(np.float64)
    chunks = np.column_stack([starts[:-1], starts[1:], cc, cr]).astype(np.float64)
    prims = np.column_stack(
        [P[:, :3, :3].reshape(-1, 9), P[:, :3, 3], size, kind, prim_taper, bound, prim_group]
    ).astype(np.float64)
    scalars = np.array(
        [
            0.0 if table_z is None else table_z,
            table_z is not None,
            table_taper,
            *deltas,
            taper_attached_only,
        ],
        dtype=np.float64,
    )
    groups, pairs, pgroups = _robot_groups(local, radii, parent, body, self_pairs)
    arrays = (
        np.ascontiguousarray(T_world_base, dtype=np.float64),
        np.ascontiguousarray(dh),
        np.ascontiguousarray(robot.reshape(-1, 6)),
        np.ascontiguousarray(world.reshape(-1, 6)),
        np.ascontiguousarray(chunks.reshape(-1, 6)),
        np.ascontiguousarray(prims.reshape(-1, 19)),
        pairs,
        scalars,
        groups,
        pgroups,
        np.ascontiguousarray(planes, dtype=np.float64).reshape(-1, 4),
    )
    return Packed(arrays)


def _robot_groups(
    local: NDArray[np.float64],
    radii: NDArray[np.float64],
    parent: NDArray[np.intp],
    body: NDArray[np.intp] | None,
    self_pairs: NDArray[np.intp],
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Runs of spheres on one body: ``(G, 7)`` rows of start, end, parent frame, bounding
    centre in that frame and radius; the self pairs sorted by their groups, and ``(K, 4)``
    rows of group a, group b, first and last+1 pair."""
    key = np.asarray(parent if body is None else body)
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if len(key) else np.zeros(0, int)
    ends = np.r_[starts[1:], len(key)].astype(int)
    groups = np.zeros((len(starts), 7))
    member = np.zeros(len(key), dtype=np.int64)
    for g, (a, b) in enumerate(zip(starts, ends, strict=True)):
        center = local[a:b].mean(axis=0)
        radius = float((np.linalg.norm(local[a:b] - center, axis=1) + radii[a:b]).max())
        groups[g] = (a, b, parent[a], *center, radius)
        member[a:b] = g
    pairs = np.asarray(self_pairs, dtype=np.int64).reshape(-1, 2)
    ga, gb = member[pairs[:, 0]], member[pairs[:, 1]]
    order = np.lexsort((gb, ga))
    pairs, ga, gb = pairs[order], ga[order], gb[order]
    cut = (
        np.flatnonzero(np.r_[True, (ga[1:] != ga[:-1]) | (gb[1:] != gb[:-1])])
        if len(pairs)
        else np.zeros(0, int)
    )
    last = np.r_[cut[1:], len(pairs)]
    pgroups = np.stack([ga[cut], gb[cut], cut, last], axis=1).astype(np.int64).reshape(-1, 4)
    return groups, np.ascontiguousarray(pairs), pgroups


def _chunk_order(centers: NDArray[np.float64], taper: NDArray[np.bool_]) -> NDArray[np.intp]:
    """World spheres sorted so consecutive ones are near each other (a Morton order on a
    1 cm grid), tapered and untapered apart, so chunks have small bounding spheres."""
    if len(centers) == 0:
        return np.zeros(0, dtype=np.intp)
    cells = np.floor((centers - centers.min(axis=0)) / 0.01).astype(np.int64).clip(0, 1023)
    code = np.zeros(len(centers), dtype=np.int64)
    for bit in range(10):
        for axis in range(3):
            code |= ((cells[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.lexsort((code, taper))


def _kernel_py(
    Q,
    taper,
    stop_below,
    cap,
    out,
    base,
    dh,
    robot,
    world,
    chunks,
    prims,
    pairs,
    sc,
    groups,
    pgroups,
    planes,
):
    S, G = robot.shape[0], groups.shape[0]
    table_z, has_table, table_taper = sc[0], sc[1] > 0.5, sc[2] > 0.5
    d_obst, d_table, d_self, attached_only = sc[3], sc[4], sc[5], sc[6] > 0.5
    F = np.empty((8, 4, 4))
    R = np.zeros((4, 4))
    R[3, 3] = 1.0
    C = np.empty((S, 3))
    GC = np.empty((G, 3))
    alive_c = np.empty(chunks.shape[0], dtype=np.int64)
    alive_p = np.empty(prims.shape[0], dtype=np.int64)
    for n in range(Q.shape[0]):
        sphere_centers(Q[n], base, dh, robot, F, R, C)
        group_centers(F, groups, GC)
        tv = taper[n]
        dmax = max(d_obst, tv)
        best = cap
        for g in range(G):
            if groups[g, 2] < 0.5:
                continue  # the base stands where it stands
            gx, gy, gz, gr = GC[g, 0], GC[g, 1], GC[g, 2], groups[g, 6]
            nc = 0  # world-sphere chunks and primitives this link might be near
            for c in range(chunks.shape[0]):
                dx, dy, dz = gx - chunks[c, 2], gy - chunks[c, 3], gz - chunks[c, 4]
                if math.sqrt(dx * dx + dy * dy + dz * dz) - chunks[c, 5] - gr - dmax < best:
                    alive_c[nc] = c
                    nc += 1
            npr = 0
            for b in range(prims.shape[0]):
                dx, dy, dz = gx - prims[b, 9], gy - prims[b, 10], gz - prims[b, 11]
                if math.sqrt(dx * dx + dy * dy + dz * dz) - prims[b, 17] - gr - dmax < best:
                    alive_p[npr] = b
                    npr += 1
            low = has_table and gz - gr - table_z - max(d_table, tv) < best
            for s in range(int(groups[g, 0]), int(groups[g, 1])):
                r = robot[s, 3]
                tapers = (not attached_only) or robot[s, 5] > 0.5
                x, y, z = C[s, 0], C[s, 1], C[s, 2]
                if low:
                    v = z - r - table_z - (tv if (table_taper and tapers) else d_table)
                    if v < best:
                        best = v
                for i in range(nc):
                    c = alive_c[i]
                    dx, dy, dz = x - chunks[c, 2], y - chunks[c, 3], z - chunks[c, 4]
                    if math.sqrt(dx * dx + dy * dy + dz * dz) - chunks[c, 5] - r - dmax >= best:
                        continue
                    for w in range(int(chunks[c, 0]), int(chunks[c, 1])):
                        dx, dy, dz = x - world[w, 0], y - world[w, 1], z - world[w, 2]
                        delta = tv if (world[w, 4] > 0.5 and tapers) else d_obst
                        v = math.sqrt(dx * dx + dy * dy + dz * dz) - r - world[w, 3] - delta
                        if v < best:
                            best = v
                for i in range(npr):
                    P = prims[alive_p[i]]
                    dx, dy, dz = x - P[9], y - P[10], z - P[11]
                    delta = tv if (P[16] > 0.5 and tapers) else d_obst
                    if math.sqrt(dx * dx + dy * dy + dz * dz) - P[17] - r - delta >= best:
                        continue
                    lx = P[0] * dx + P[3] * dy + P[6] * dz
                    ly = P[1] * dx + P[4] * dy + P[7] * dz
                    lz = P[2] * dx + P[5] * dy + P[8] * dz
                    v = _primitive_sdf(lx, ly, lz, int(P[15]), P[12], P[13], P[14], planes)
                    v = v - r - delta
                    if v < best:
                        best = v
            if best < stop_below:
                break
        if best >= stop_below:
            for k in range(pgroups.shape[0]):
                ga, gb = pgroups[k, 0], pgroups[k, 1]
                dx, dy, dz = GC[ga, 0] - GC[gb, 0], GC[ga, 1] - GC[gb, 1], GC[ga, 2] - GC[gb, 2]
                if (
                    math.sqrt(dx * dx + dy * dy + dz * dz)
                    - groups[ga, 6] - groups[gb, 6] - d_self >= best
                ):  # fmt: skip
                    continue
                for j in range(pgroups[k, 2], pgroups[k, 3]):
                    a, b = pairs[j, 0], pairs[j, 1]
                    dx, dy, dz = C[a, 0] - C[b, 0], C[a, 1] - C[b, 1], C[a, 2] - C[b, 2]
                    v = (
                        math.sqrt(dx * dx + dy * dy + dz * dz) - robot[a, 3] - robot[b, 3]
                        - d_self
                    )  # fmt: skip
                    if v < best:
                        best = v
        out[n] = best


def _group_centers_py(F, groups, GC):
    """Each sphere group's bounding-sphere centre in the world."""
    for g in range(groups.shape[0]):
        p = int(groups[g, 2])
        for k in range(3):
            GC[g, k] = (
                F[p, k, 0] * groups[g, 3] + F[p, k, 1] * groups[g, 4] + F[p, k, 2] * groups[g, 5]
            ) + F[p, k, 3]


def _sphere_centers_py(q, base, dh, robot, F, R, C):
    """World sphere centres ``C`` at one configuration (``F``, ``R``: scratch 4x4s; ``R``'s
    last row is (0, 0, 0, 1)): forward kinematics, F[0] base, F[1..7] links (Craig's DH)."""
    F[0] = base
    for i in range(7):
        ct, st = math.cos(q[i]), math.sin(q[i])
        a, d, al = dh[i, 0], dh[i, 1], dh[i, 2]
        ca, sa = math.cos(al), math.sin(al)
        R[0, 0], R[0, 1], R[0, 2], R[0, 3] = ct, -st, 0.0, a
        R[1, 0], R[1, 1], R[1, 2], R[1, 3] = st * ca, ct * ca, -sa, -sa * d
        R[2, 0], R[2, 1], R[2, 2], R[2, 3] = st * sa, ct * sa, ca, ca * d
        for r_ in range(3):
            for c_ in range(4):
                F[i + 1, r_, c_] = (
                    F[i, r_, 0] * R[0, c_]
                    + F[i, r_, 1] * R[1, c_]
                    + F[i, r_, 2] * R[2, c_]
                    + F[i, r_, 3] * R[3, c_]
                )
        F[i + 1, 3, 0], F[i + 1, 3, 1], F[i + 1, 3, 2], F[i + 1, 3, 3] = 0.0, 0.0, 0.0, 1.0
    for s in range(robot.shape[0]):
        p = int(robot[s, 4])
        for k in range(3):
            C[s, k] = (
                F[p, k, 0] * robot[s, 0] + F[p, k, 1] * robot[s, 1] + F[p, k, 2] * robot[s, 2]
            ) + F[p, k, 3]


def _primitive_sdf_py(lx, ly, lz, kind, s0, s1, s2, planes):
    if kind == _BOX:
        qx, qy, qz = abs(lx) - s0, abs(ly) - s1, abs(lz) - s2
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)
    if kind == _CYLINDER:
        dr = math.sqrt(lx * lx + ly * ly) - s0
        dz = abs(lz) - s1
        o_r, o_z = max(dr, 0.0), max(dz, 0.0)
        out = math.sqrt(o_r * o_r + o_z * o_z)
        return out if out > 0.0 else max(dr, dz)
    if kind == _CONVEX:  # the largest face-plane distance
        best = -1e18
        for j in range(int(s0), int(s1)):
            v = planes[j, 0] * lx + planes[j, 1] * ly + planes[j, 2] * lz - planes[j, 3]
            if v > best:
                best = v
        return best
    zc = min(max(lz, -s1), s1)  # capsule
    return math.sqrt(lx * lx + ly * ly + (lz - zc) * (lz - zc)) - s0


def jit(f):
    """numba.njit (cached) where numba is installed, else the function itself."""
    return f if numba is None else numba.njit(cache=True)(f)


_primitive_sdf = jit(_primitive_sdf_py)
sphere_centers = jit(_sphere_centers_py)
group_centers = jit(_group_centers_py)
KERNEL = jit(_kernel_py)
