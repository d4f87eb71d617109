"""The compiled active set: every pair near its clearance, per knot, with unit normals.

``CollisionModel.active_set`` needs, for each knot of a trajectory, the pairs closest to
violating their clearance and the direction that separates them. The numpy path builds every
candidate pair for the whole trajectory; this kernel walks the same pairs with culling and
keeps only those within ``margin`` of their clearance (at most ``capacity`` per knot; when
more qualify, the least critical are dropped), so the SQP's linearisation costs a few
milliseconds. Gradients are then ``normal . J`` from the sphere Jacobians, as before.

Kinds and groups follow ``retarget.planner.collision.distance``: 0 world sphere, 1 primitive,
2 table, 3 self pair; group ``-1`` table, ``-2`` self.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from retarget.planner.collision import fast

NEAREST = 3  # world spheres kept per robot sphere (the numpy path's k nearest)


def active_pairs(
    packed: fast.Packed,
    Q: NDArray[np.float64],
    taper: NDArray[np.float64],
    margin: float,
    capacity: int,
) -> tuple[NDArray, ...]:
    """Per knot, up to ``capacity`` pairs with ``d - delta < margin``.

    Returns ``(count (T,), d, delta (T, K), sphere, other, kind, group (T, K) int,
    gradient (T, K, 7))``: d(distance)/dq; entries past ``count`` are padding."""
    T = len(Q)
    d = np.full((T, capacity), np.inf)
    delta = np.zeros((T, capacity))
    ints = np.zeros((4, T, capacity), dtype=np.int64)
    normal = np.zeros((T, capacity, 3))
    grad = np.zeros((T, capacity, 7))
    count = np.zeros(T, dtype=np.int64)
    _ACTIVE(
        np.ascontiguousarray(Q, dtype=np.float64),
        taper,
        margin,
        d,
        delta,
        ints,
        normal,
        grad,
        count,
        *packed.arrays,
    )
    return count, d, delta, ints[0], ints[1], ints[2], ints[3], grad


def _push(n, v_d, v_delta, s, o, k, g, nx, ny, nz, d, delta, ints, normal, count, worst):
    """Store a pair for knot ``n``; when full, it replaces the least critical pair if it is
    more critical (``worst[n]`` caches that pair's slot)."""
    cap = d.shape[1]
    slot = count[n]
    if slot >= cap:
        slot = worst[n]
        if v_d - v_delta >= d[n, slot] - delta[n, slot]:
            return
    else:
        count[n] += 1
    d[n, slot], delta[n, slot] = v_d, v_delta
    ints[0, n, slot], ints[1, n, slot], ints[2, n, slot], ints[3, n, slot] = s, o, k, g
    normal[n, slot, 0], normal[n, slot, 1], normal[n, slot, 2] = nx, ny, nz
    if count[n] >= cap:  # full: find the least critical pair again
        best, at = -1e18, 0
        for j in range(cap):
            gap = d[n, j] - delta[n, j]
            if gap > best:
                best, at = gap, j
        worst[n] = at


def _sdf_grad_py(lx, ly, lz, kind, s0, s1, s2, planes):
    """Signed distance and outward unit normal (local frame) of a box, cylinder, capsule or
    convex piece (planes ``s0 .. s1``)."""
    if kind == 0:
        qx, qy, qz = abs(lx) - s0, abs(ly) - s1, abs(lz) - s2
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        out = math.sqrt(ox * ox + oy * oy + oz * oz)
        sx = 1.0 if lx >= 0 else -1.0
        sy = 1.0 if ly >= 0 else -1.0
        sz = 1.0 if lz >= 0 else -1.0
        if out > 0.0:
            return out, sx * ox / out, sy * oy / out, sz * oz / out
        if qx >= qy and qx >= qz:
            return qx, sx, 0.0, 0.0
        if qy >= qz:
            return qy, 0.0, sy, 0.0
        return qz, 0.0, 0.0, sz
    if kind == 1:
        rho = math.sqrt(lx * lx + ly * ly)
        rx, ry = (lx / rho, ly / rho) if rho > 1e-12 else (1.0, 0.0)
        sz = 1.0 if lz >= 0 else -1.0
        dr, dz = rho - s0, abs(lz) - s1
        o_r, o_z = max(dr, 0.0), max(dz, 0.0)
        out = math.sqrt(o_r * o_r + o_z * o_z)
        if out > 0.0:
            return out, o_r * rx / out, o_r * ry / out, o_z * sz / out
        if dr > dz:
            return dr, rx, ry, 0.0
        return dz, 0.0, 0.0, sz
    if kind == 3:
        best, at = -1e18, int(s0)
        for j in range(int(s0), int(s1)):
            v = planes[j, 0] * lx + planes[j, 1] * ly + planes[j, 2] * lz - planes[j, 3]
            if v > best:
                best, at = v, j
        return best, planes[at, 0], planes[at, 1], planes[at, 2]
    zc = min(max(lz, -s1), s1)
    vx, vy, vz = lx, ly, lz - zc
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n < 1e-12:
        return -s0, 1.0, 0.0, 0.0
    return n - s0, vx / n, vy / n, vz / n


def _active_py(
    Q, taper, margin, d, delta, ints, normal, grad, count,
    base, dh, robot, world, chunks, prims, pairs, sc, groups, pgroups, planes,
):  # fmt: skip
    S = robot.shape[0]
    table_z, has_table, table_taper = sc[0], sc[1] > 0.5, sc[2] > 0.5
    d_obst, d_table, d_self, attached_only = sc[3], sc[4], sc[5], sc[6] > 0.5
    F = np.empty((8, 4, 4))
    R = np.zeros((4, 4))
    R[3, 3] = 1.0
    C = np.empty((S, 3))
    worst = np.zeros(Q.shape[0], dtype=np.int64)
    near_gap = np.empty(NEAREST)
    near_w = np.empty(NEAREST, dtype=np.int64)
    G = groups.shape[0]
    GC = np.empty((G, 3))
    alive_c = np.empty(chunks.shape[0], dtype=np.int64)
    alive_p = np.empty(prims.shape[0], dtype=np.int64)
    member = np.empty(S, dtype=np.int64)
    for g in range(G):
        for s in range(int(groups[g, 0]), int(groups[g, 1])):
            member[s] = g
    for n in range(Q.shape[0]):
        fast.sphere_centers(Q[n], base, dh, robot, F, R, C)
        fast.group_centers(F, groups, GC)
        tv = taper[n]
        reach = max(d_obst, tv) + margin
        last_group, nc, npr = -1, 0, 0
        for s in range(S):
            if robot[s, 4] < 0.5:
                continue
            g = member[s]
            if g != last_group:  # the chunks and primitives this sphere's body may be near
                last_group, nc, npr = g, 0, 0
                gx, gy, gz, gr = GC[g, 0], GC[g, 1], GC[g, 2], groups[g, 6]
                for c in range(chunks.shape[0]):
                    dx, dy, dz = gx - chunks[c, 2], gy - chunks[c, 3], gz - chunks[c, 4]
                    if math.sqrt(dx * dx + dy * dy + dz * dz) - chunks[c, 5] - gr < reach:
                        alive_c[nc] = c
                        nc += 1
                for b in range(prims.shape[0]):
                    dx, dy, dz = gx - prims[b, 9], gy - prims[b, 10], gz - prims[b, 11]
                    if math.sqrt(dx * dx + dy * dy + dz * dz) - prims[b, 17] - gr < reach:
                        alive_p[npr] = b
                        npr += 1
            r = robot[s, 3]
            tapers = (not attached_only) or robot[s, 5] > 0.5
            x, y, z = C[s, 0], C[s, 1], C[s, 2]
            if has_table:
                dl = tv if (table_taper and tapers) else d_table
                v = z - r - table_z
                if v - dl < margin:
                    _push(
                        n, v, dl, s, -1, 2, -1, 0.0, 0.0, 1.0, d, delta, ints, normal, count, worst
                    )  # fmt: skip
            # world spheres: the NEAREST most critical per robot sphere (sphere covers are
            # dense, and rows spent on one robot sphere leave the others unconstrained)
            for j in range(NEAREST):
                near_gap[j], near_w[j] = 1e18, -1
            for i in range(nc):
                c = alive_c[i]
                dx, dy, dz = x - chunks[c, 2], y - chunks[c, 3], z - chunks[c, 4]
                if math.sqrt(dx * dx + dy * dy + dz * dz) - chunks[c, 5] - r >= reach:
                    continue
                for w in range(int(chunks[c, 0]), int(chunks[c, 1])):
                    dx, dy, dz = x - world[w, 0], y - world[w, 1], z - world[w, 2]
                    dl = tv if (world[w, 4] > 0.5 and tapers) else d_obst
                    gap = math.sqrt(dx * dx + dy * dy + dz * dz) - r - world[w, 3] - dl
                    if gap < margin and gap < near_gap[NEAREST - 1]:
                        j = NEAREST - 1
                        while j > 0 and near_gap[j - 1] > gap:
                            near_gap[j], near_w[j] = near_gap[j - 1], near_w[j - 1]
                            j -= 1
                        near_gap[j], near_w[j] = gap, w
            for j in range(NEAREST):
                w = near_w[j]
                if w < 0:
                    break
                dx, dy, dz = x - world[w, 0], y - world[w, 1], z - world[w, 2]
                dl = tv if (world[w, 4] > 0.5 and tapers) else d_obst
                dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                inv = 1.0 / max(dist, 1e-12)
                _push(
                    n, dist - r - world[w, 3], dl, s, w, 0, int(world[w, 5]),
                    dx * inv, dy * inv, dz * inv, d, delta, ints, normal, count, worst,
                )  # fmt: skip
            for i in range(npr):
                b = alive_p[i]
                P = prims[b]
                dx, dy, dz = x - P[9], y - P[10], z - P[11]
                dl = tv if (P[16] > 0.5 and tapers) else d_obst
                if math.sqrt(dx * dx + dy * dy + dz * dz) - P[17] - r - dl >= margin:
                    continue
                lx = P[0] * dx + P[3] * dy + P[6] * dz
                ly = P[1] * dx + P[4] * dy + P[7] * dz
                lz = P[2] * dx + P[5] * dy + P[8] * dz
                sdf, gx, gy, gz = _sdf_grad(lx, ly, lz, int(P[15]), P[12], P[13], P[14], planes)
                v = sdf - r
                if v - dl < margin:
                    _push(
                        n, v, dl, s, b, 1, int(P[18]),
                        P[0] * gx + P[1] * gy + P[2] * gz,
                        P[3] * gx + P[4] * gy + P[5] * gz,
                        P[6] * gx + P[7] * gy + P[8] * gz,
                        d, delta, ints, normal, count, worst,
                    )  # fmt: skip
        for k in range(pairs.shape[0]):
            a, b = pairs[k, 0], pairs[k, 1]
            dx, dy, dz = C[a, 0] - C[b, 0], C[a, 1] - C[b, 1], C[a, 2] - C[b, 2]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            v = dist - robot[a, 3] - robot[b, 3]
            if v - d_self < margin:
                inv = 1.0 / max(dist, 1e-12)
                _push(
                    n, v, d_self, a, b, 3, -2, dx * inv, dy * inv, dz * inv,
                    d, delta, ints, normal, count, worst,
                )  # fmt: skip
        for j in range(count[n]):  # gradients of the pairs kept
            _gradient(F, C, robot, ints[0, n, j], normal[n, j], 1.0, grad[n, j])
            if ints[2, n, j] == 3:
                _gradient(F, C, robot, ints[1, n, j], normal[n, j], -1.0, grad[n, j])


def _gradient_py(F, C, robot, s, nrm, sign, out):
    """``out += sign * nrm . d C[s] / dq``: joint i turns about link i+1's z axis through its
    origin, and moves the spheres of the links after it."""
    parent = int(robot[s, 4])
    for i in range(parent):
        ax, ay, az = F[i + 1, 0, 2], F[i + 1, 1, 2], F[i + 1, 2, 2]
        lx, ly, lz = C[s, 0] - F[i + 1, 0, 3], C[s, 1] - F[i + 1, 1, 3], C[s, 2] - F[i + 1, 2, 3]
        cx, cy, cz = ay * lz - az * ly, az * lx - ax * lz, ax * ly - ay * lx
        out[i] += sign * (nrm[0] * cx + nrm[1] * cy + nrm[2] * cz)


_push = fast.jit(_push)
_gradient = fast.jit(_gradient_py)
_sdf_grad = fast.jit(_sdf_grad_py)
_ACTIVE = fast.jit(_active_py)
