"""The planner's world for a compiled scene: objects as sphere sets, static ones as boxes.

Geometry comes from the compiled MuJoCo model (the same geoms the physics uses, convex hulls
of meshes included), so the planner and the simulator see one scene:

- a graspable object becomes its own group of spheres sampled on the surface of the convex
  hull of its geoms, each sphere inset along the hull's normal so it stays inside the hull.
  The hull is conservative (a mug's opening and the space in its handle count as solid),
  which suits routing; grasping and placing finish with straight moves that the simulator
  checks.
- a static object becomes its exact shapes, in a group named after it: each box, cylinder,
  capsule or sphere geom as that primitive, each mesh geom (a convex piece of the compiler's
  decomposition) as a convex piece; an ellipsoid as its bounding box.
- the table is the half-space below its top.
"""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from demobridge_env.pose import Pose
from demobridge_env.scene.compiler import CompiledScene
from retarget.planner.audit import Primitive
from retarget.planner.collision.world import ObjectSpheres, WorldPool

SPHERE_RADIUS_M = 0.01  # largest sphere radius on a graspable object's hull
SPHERE_SPACING = 0.8  # no two sphere feet closer than this many radii; every surface point
# then lies within 0.8 r of a foot, so on a face (a radius clear of its edges) the union of
# spheres dips at most 0.28 r inside the hull; edges and corners are rounded off by r
MAX_OBJECT_SPHERES = 120  # fits the robot's attachment slot
_RING = 16  # points per circle when a round geom is turned into hull points
G = mujoco.mjtGeom
_EXACT = {
    int(G.mjGEOM_BOX): "box",
    int(G.mjGEOM_CYLINDER): "cylinder",
    int(G.mjGEOM_CAPSULE): "capsule",
    int(G.mjGEOM_SPHERE): "sphere",
}


def _circle(radius: float, z: float) -> NDArray[np.float64]:
    a = np.linspace(0.0, 2 * np.pi, _RING, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.full(_RING, z)], axis=1)


def geom_points_local(model: mujoco.MjModel, g: int) -> NDArray[np.float64]:
    """Points whose convex hull is geom ``g`` (circles approximated), in the geom's frame."""
    kind, size = model.geom_type[g], model.geom_size[g]
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_BOX:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return signs * size
    if kind == G.mjGEOM_CYLINDER:
        return np.concatenate([_circle(size[0], -size[1]), _circle(size[0], size[1])])
    if kind == G.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        return np.concatenate([_circle(r, z) for z in (-h - r, -h, h, h + r)])
    if kind == G.mjGEOM_SPHERE:
        r = size[0]
        return np.concatenate([_circle(r, 0.0), [[0, 0, r], [0, 0, -r]]])
    if kind == G.mjGEOM_ELLIPSOID:
        return np.concatenate([_circle(1.0, 0.0) * size, [[0, 0, size[2]], [0, 0, -size[2]]]])
    if kind == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        start, count = model.mesh_vertadr[m], model.mesh_vertnum[m]
        return np.array(model.mesh_vert[start : start + count], dtype=np.float64)
    raise ValueError(f"geom {g} has a type the planner's world does not model: {kind}")


def _geom_pose_in_body(model: mujoco.MjModel, g: int) -> Pose:
    return Pose(model.geom_pos[g].copy(), model.geom_quat[g].copy())


def _collision_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def object_hull(compiled: CompiledScene, name: str) -> trimesh.Trimesh:
    """The convex hull of an object's collision geoms, in the object's (body) frame."""
    model = compiled.model
    body = compiled.object_body_ids[name]
    points = [
        _geom_pose_in_body(model, g).transform_points(geom_points_local(model, g))
        for g in _collision_geoms(model, body)
    ]
    if not points:
        raise ValueError(f"object {name!r} has no collision geometry")
    return trimesh.convex.convex_hull(np.concatenate(points))


def hull_spheres(
    hull: trimesh.Trimesh,
    radius_m: float = SPHERE_RADIUS_M,
    max_spheres: int = MAX_OBJECT_SPHERES,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most ``max_spheres`` spheres inset in ``hull`` that cover its surface.

    Returns centres ``(K, 3)`` and radii. Larger objects get larger spheres (up to 0.45 of
    the hull's smallest extent), and past that, sparser ones.
    """
    r_cap = 0.45 * float(np.min(hull.extents))
    r = min(radius_m, r_cap)
    spacing = SPHERE_SPACING * r
    points, faces = trimesh.sample.sample_surface(
        hull, max(64, int(np.ceil(16 * hull.area / spacing**2))), seed=seed
    )
    points = np.asarray(points)
    keep = _thin(points, spacing)
    while len(keep) > max_spheres:
        r = min(1.15 * r, r_cap)
        spacing = max(SPHERE_SPACING * r, 1.15 * spacing)
        keep = _thin(points, spacing)
    centers = points[keep] - r * hull.face_normals[faces[keep]]
    return _inside(hull, np.asarray(centers, dtype=np.float64), r), np.full(len(keep), r)


def _inside(hull: trimesh.Trimesh, centers: NDArray[np.float64], r: float) -> NDArray[np.float64]:
    """``centers`` pushed in until every sphere of radius ``r`` is inside all face planes.

    Inset along its own face's normal only, a sphere whose foot is near an edge pokes out
    of the neighbouring face by up to ``r``; each step moves it off the worst such plane."""
    n = hull.face_normals
    limit = np.einsum("ij,ij->i", n, hull.triangles[:, 0]) - r
    rows = np.arange(len(centers))
    for _ in range(50):
        excess = centers @ n.T - limit  # (K, F), > 0: the sphere crosses that plane
        worst = excess.argmax(axis=1)
        over = excess[rows, worst]
        if over.max(initial=0.0) <= 1e-12:
            break
        centers = centers - np.maximum(over, 0.0)[:, None] * n[worst]
    return centers


def _thin(points: NDArray[np.float64], spacing: float) -> NDArray[np.intp]:
    """Greedy thinning: keep a point unless a kept one lies within ``spacing`` of it."""
    tree = cKDTree(points)
    taken = np.zeros(len(points), dtype=bool)
    removed = np.zeros(len(points), dtype=bool)
    for i in range(len(points)):
        if removed[i]:
            continue
        taken[i] = True
        removed[tree.query_ball_point(points[i], spacing)] = True
    return np.flatnonzero(taken)


def _box_of_geom(model: mujoco.MjModel, g: int, T_world_body: Pose) -> tuple[Pose, NDArray]:
    """An oriented box around geom ``g``, in the world."""
    local = geom_points_local(model, g)
    lo, hi = local.min(axis=0), local.max(axis=0)
    T_body_geom = _geom_pose_in_body(model, g)
    center_body = T_body_geom.transform_points(((lo + hi) / 2)[None])[0]
    T_world_box = T_world_body @ Pose(center_body, T_body_geom.quat_wxyz)
    return T_world_box, (hi - lo) / 2


def build_world(
    compiled: CompiledScene,
    object_poses: dict[str, Pose],
    radius_m: float = SPHERE_RADIUS_M,
) -> WorldPool:
    """The planner world of ``compiled`` with its objects at ``object_poses`` (world frame).

    Every graspable object needs a pose; static objects are placed where the scene says.
    """
    model = compiled.model
    objects: dict[str, ObjectSpheres] = {}
    primitives: list[tuple[str, Primitive]] = []
    convex: list[tuple[str, Pose, NDArray[np.float64]]] = []
    for spec in compiled.spec.objects:
        body = compiled.object_body_ids[spec.name]
        if spec.graspable:
            centers, radii = hull_spheres(object_hull(compiled, spec.name), radius_m)
            objects[spec.name] = ObjectSpheres(centers, radii, object_poses[spec.name])
            continue
        for g in _collision_geoms(model, body):
            pose = spec.T_world_object @ _geom_pose_in_body(model, g)
            kind, size = int(model.geom_type[g]), model.geom_size[g]
            if kind == G.mjGEOM_MESH:
                convex.append((spec.name, pose, geom_points_local(model, g)))
            elif kind in _EXACT:
                primitives.append((spec.name, Primitive(_EXACT[kind], tuple(size), pose)))
            else:
                T_box, half = _box_of_geom(model, g, spec.T_world_object)
                primitives.append((spec.name, Primitive("box", tuple(half), T_box)))
    table_z = compiled.spec.table.height_m
    return WorldPool.build(table_z=table_z, objects=objects, primitives=primitives, convex=convex)
