"""Antipodal grasp candidates: geometry, collision (audited with MuJoCo), ranking, bad input."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from demobridge_env.errors import InvalidConfigError, MeshLoadError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.meshes import CACHE_ENV_VAR
from demobridge_env.scene.spec import ObjectSpec, PartSpec
from retarget.grasps import (
    GraspCandidate,
    GraspConfig,
    candidates,
    grasp_candidates,
    object_geometry,
)
from retarget.grasps.raycast import moller_trumbore, ray_hits
from retarget.hand_gripper import hand_to_gripper
from tasks import cup_stack, mug_on_plate, pour_milk
from tasks.synthetic.demos import synthetic_demo

TASK_OBJECTS = {
    "mug": (mug_on_plate.MugOnPlate, "mug"),
    "cup_large": (cup_stack.CupStack, "cup_large"),
    "carton": (pour_milk.PourMilk, "carton"),
}
GRIPPER_BODIES = ("link7", "hand", *pc.FINGER_BODY_NAMES)


@pytest.fixture(autouse=True)
def _grasp_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Each test gets its own, empty disk cache."""
    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path / "cache"))
    return tmp_path / "cache"


def _task_object(name: str) -> tuple[ObjectSpec, float]:
    task_cls, obj_name = TASK_OBJECTS[name]
    scene = task_cls().scene()
    return scene.object(obj_name), scene.table.height_m


@pytest.fixture(scope="module", params=sorted(TASK_OBJECTS))
def task_grasps(request: pytest.FixtureRequest) -> tuple[ObjectSpec, float, list[GraspCandidate]]:
    obj, table_z = _task_object(request.param)
    return obj, table_z, grasp_candidates(obj, obj.T_world_object, table_z=table_z, seed=3)


def _part_sdf(part: PartSpec, p_object: np.ndarray) -> np.ndarray:
    """Exact signed distance to a box or cylinder part (written here, apart from the code)."""
    T = part.T_object_part.as_matrix()
    q = (p_object - T[:3, 3]) @ T[:3, :3]
    if part.kind == "box":
        d = np.abs(q) - np.asarray(part.size)
        return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)
    if part.kind == "cylinder":
        r, h = part.size
        d = np.stack([np.hypot(q[..., 0], q[..., 1]) - r, np.abs(q[..., 2]) - h], axis=-1)
        return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)
    raise AssertionError(f"test SDF has no {part.kind}")


def _union_sdf(obj: ObjectSpec, p: np.ndarray) -> np.ndarray:
    return np.min([_part_sdf(part, p) for part in obj.parts], axis=0)


def test_candidates_are_antipodal_on_the_surface_and_fit_the_gripper(
    task_grasps: tuple[ObjectSpec, float, list[GraspCandidate]],
) -> None:
    obj, _, grasps = task_grasps
    cfg = GraspConfig()
    assert len(grasps) >= 10
    cos_cone = 1.0 / np.sqrt(1.0 + cfg.friction_coefficient**2)
    for g in grasps:
        T = g.T_object_tcp.as_matrix()
        c1, c2 = g.contacts_object
        y = T[:3, 1]
        # On the closing axis, either side of the TCP, width apart.
        np.testing.assert_allclose(0.5 * (c1 + c2), T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(c2 - c1, g.width_m * y, atol=1e-9)
        assert cfg.min_width_m <= g.width_m <= pc.GRIPPER_MAX_OPENING_M - 2 * cfg.finger_clearance_m
        assert g.opening_m == pytest.approx(g.width_m + 2 * cfg.finger_clearance_m)
        assert g.opening_m <= pc.GRIPPER_MAX_OPENING_M
        # Contacts on the union's surface, normals outward and anti-parallel within the cone.
        sdf = _union_sdf(obj, g.contacts_object)
        assert np.all(np.abs(sdf) < 5e-4), sdf
        n1, n2 = g.normals_object
        assert n1 @ -y >= cos_cone - 1e-9 and n2 @ y >= cos_cone - 1e-9
        # Each normal is a true outward normal there (creases between parts included): a
        # step out along it leaves the solid, a step in enters it. (Not more: next to the
        # overlapping staves of a cup the surface has sub-millimetre notches.)
        step = 5e-4
        out = _union_sdf(obj, g.contacts_object + step * g.normals_object)
        into = _union_sdf(obj, g.contacts_object - step * g.normals_object)
        assert np.all(out > 0) and np.all(into < 0), (out, into)
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)


def _audit_model(obj: ObjectSpec, T_world_object: Pose, table_z: float) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(pc.PANDA_XML))
    body = spec.worldbody.add_body(
        name="audit_object", pos=T_world_object.position, quat=T_world_object.quat_wxyz
    )
    kinds = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}
    for part in obj.parts:
        size = np.zeros(3)
        size[: len(part.size)] = part.size
        body.add_geom(
            type=kinds[part.kind],
            size=size,
            pos=part.T_object_part.position,
            quat=part.T_object_part.quat_wxyz,
        )
    spec.worldbody.add_geom(
        name="audit_table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[2.0, 2.0, 0.05],
        pos=[0.0, 0.0, table_z - 0.05],
    )
    return spec.compile()


def _min_distances(
    model: mujoco.MjModel, grasps: list[GraspCandidate], T_world_object: Pose
) -> tuple[np.ndarray, np.ndarray]:
    """Per grasp, the gripper's least signed distance to the object and to the table, with
    the real panda.xml geoms moved rigidly so that the TCP site sits at the grasp."""
    data = mujoco.MjData(model)
    gripper = [
        g for g in range(model.ngeom)
        if model.body(model.geom_bodyid[g]).name in GRIPPER_BODIES and model.geom_contype[g]
    ]  # fmt: skip
    obj_body = model.body("audit_object").id
    obj_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == obj_body]
    table = model.geom("audit_table").id
    site = model.site(pc.TCP_SITE).id
    fingers = [model.joint(j).qposadr[0] for j in pc.FINGER_JOINT_NAMES]
    to_object, to_table = [], []
    fromto = np.zeros(6)
    for grasp in grasps:
        data.qpos[:7] = pc.Q_HOME
        data.qpos[fingers] = grasp.opening_m / 2
        mujoco.mj_kinematics(model, data)
        T_now = np.eye(4)
        T_now[:3, :3], T_now[:3, 3] = data.site_xmat[site].reshape(3, 3), data.site_xpos[site]
        delta = grasp.T_world_tcp(T_world_object).as_matrix() @ np.linalg.inv(T_now)
        for g in gripper:
            data.geom_xpos[g] = delta[:3, :3] @ data.geom_xpos[g] + delta[:3, 3]
            data.geom_xmat[g] = (delta[:3, :3] @ data.geom_xmat[g].reshape(3, 3)).ravel()
        to_object.append(
            min(mujoco.mj_geomDistance(model, data, g, o, 0.05, fromto)
                for g in gripper for o in obj_geoms)
        )  # fmt: skip
        to_table.append(min(mujoco.mj_geomDistance(model, data, g, table, 0.05, fromto)
                            for g in gripper))  # fmt: skip
    return np.array(to_object), np.array(to_table)


def test_candidates_are_collision_free_by_mujoco_geom_distance(
    task_grasps: tuple[ObjectSpec, float, list[GraspCandidate]],
) -> None:
    obj, table_z, grasps = task_grasps
    model = _audit_model(obj, obj.T_world_object, table_z)
    to_object, to_table = _min_distances(model, grasps, obj.T_world_object)
    # The filter works on a 1.5 mm voxel grid of the object: allow that much.
    assert to_object.min() > -0.0015, to_object.min()
    assert to_table.min() >= GraspConfig().table_clearance_m - 1e-6


def test_a_raised_table_removes_grasps_that_reach_below_it() -> None:
    obj, table_z = _task_object("carton")
    # Sink the carton into the table up to 12 cm: only grasps on its top 6 cm can remain.
    high_table = table_z + 0.12
    grasps = grasp_candidates(obj, obj.T_world_object, table_z=high_table, seed=0)
    assert grasps
    model = _audit_model(obj, obj.T_world_object, high_table)
    _, to_table = _min_distances(model, grasps, obj.T_world_object)
    assert to_table.min() >= GraspConfig().table_clearance_m - 1e-6
    low = grasp_candidates(obj, obj.T_world_object, table_z=table_z, seed=0, max_candidates=10_000)
    assert len(low) > len(
        grasp_candidates(obj, obj.T_world_object, table_z=high_table, seed=0, max_candidates=10_000)
    )


@pytest.mark.parametrize(("task", "seed"), [("mug_on_plate", 0), ("pour_milk", 2)])
def test_ranking_puts_grasps_near_the_demonstrated_tcp_first(task: str, seed: int) -> None:
    _, truth = synthetic_demo(task, seed)
    name = truth.held_object
    frame = truth.grasp_frame[name]
    T_world_demo = hand_to_gripper(truth.demo.hand_keypoints[frame]).pose(0)
    obj = next(o for o in _task_object_for(task) if o.name == name)
    T_world_object = Pose.from_array(truth.demo.object_poses[name][frame])
    grasps = grasp_candidates(obj, T_world_object, T_world_demo, seed=1, max_candidates=10_000)
    scores = np.array([g.score for g in grasps])
    assert np.all(np.diff(scores) >= 0)
    cfg = GraspConfig()
    demo = T_world_demo.as_matrix()

    def distance(g: GraspCandidate) -> float:
        T = g.T_world_tcp(T_world_object).as_matrix()
        approach = np.arccos(np.clip(T[:3, 2] @ demo[:3, 2], -1, 1))
        return float(np.linalg.norm(T[:3, 3] - demo[:3, 3]) + cfg.angle_weight_m_per_rad * approach)

    distances = np.array([distance(g) for g in grasps])
    assert distances[0] < np.median(distances)
    top = grasps[0].T_world_tcp(T_world_object).as_matrix()
    # The best grasp is close to what the hand did, and closes the same way round.
    assert np.linalg.norm(top[:3, 3] - demo[:3, 3]) < 0.03
    assert top[:3, 2] @ demo[:3, 2] > np.cos(np.deg2rad(30))
    assert top[:3, 1] @ demo[:3, 1] > 0


def _task_object_for(task: str) -> tuple[ObjectSpec, ...]:
    classes = {"mug_on_plate": mug_on_plate.MugOnPlate, "pour_milk": pour_milk.PourMilk}
    return classes[task]().scene().objects


def test_same_seed_gives_the_same_candidates_and_another_seed_differs() -> None:
    obj, table_z = _task_object("mug")
    a = grasp_candidates(obj, obj.T_world_object, table_z=table_z, seed=5)
    b = grasp_candidates(obj, obj.T_world_object, table_z=table_z, seed=5)
    c = grasp_candidates(obj, obj.T_world_object, table_z=table_z, seed=6)
    assert [g.T_object_tcp.as_array().tolist() for g in a] == [
        g.T_object_tcp.as_array().tolist() for g in b
    ]
    assert [g.width_m for g in a] == [g.width_m for g in b]
    assert [g.T_object_tcp.as_array().tolist() for g in a] != [
        g.T_object_tcp.as_array().tolist() for g in c
    ]


def test_mesh_part_object_gives_antipodal_candidates(tmp_path: Path) -> None:
    path = tmp_path / "block.obj"
    trimesh.creation.box(extents=[0.05, 0.04, 0.10]).export(path)
    obj = ObjectSpec(
        name="block",
        parts=(PartSpec(kind="mesh", mesh=path, T_object_part=Pose(np.array([0, 0, 0.05]))),),
        T_world_object=Pose(np.array([0.5, 0.0, 0.0])),
        mass_kg=0.1,
    )
    grasps = grasp_candidates(obj, obj.T_world_object, seed=0)
    assert grasps
    widths = np.array([g.width_m for g in grasps])
    # Only the 50 mm and 40 mm spans fit; the 100 mm one does not.
    assert np.all(np.isclose(widths, 0.05, atol=1e-6) | np.isclose(widths, 0.04, atol=1e-6))
    inside = object_geometry(obj).contains(np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.2]]))
    assert inside.tolist() == [True, False]


def test_missing_mesh_file_raises_mesh_load_error(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.obj"
    obj = ObjectSpec(
        name="ghost", parts=(PartSpec(kind="mesh", mesh=missing),), T_world_object=Pose(),
        mass_kg=0.1,
    )  # fmt: skip
    with pytest.raises(MeshLoadError, match=r"ghost.*nowhere\.obj"):
        grasp_candidates(obj, obj.T_world_object)


def test_ray_hits_a_cube_at_its_faces() -> None:
    cube = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    origins = np.array([[-1.0, 0.03, 0.02], [0.01, 0.023, 0.0], [0.0, 0.5, 0.0]])
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    ray, _, t = ray_hits(cube.triangles, origins, dirs, 5.0)
    assert sorted(t[ray == 0].round(9).tolist()) == [0.9, 1.1]
    assert t[ray == 1].round(9).tolist() == [0.1]
    assert not np.any(ray == 2)


def test_grid_ray_hits_match_a_test_of_every_face() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    mesh.vertices += 0.004 * np.random.default_rng(0).standard_normal(mesh.vertices.shape)
    rng = np.random.default_rng(1)
    origins = rng.uniform(-0.08, 0.08, size=(300, 3))
    dirs = rng.standard_normal((300, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ray, face, t = ray_hits(mesh.triangles, origins, dirs, 0.07)
    tri = mesh.triangles
    r_all, f_all = np.meshgrid(np.arange(300), np.arange(len(tri)), indexing="ij")
    hit, t_all = moller_trumbore(tri[f_all.ravel()], origins[r_all.ravel()],
                                 dirs[r_all.ravel()], 0.07)  # fmt: skip
    assert len(ray) > 100
    np.testing.assert_array_equal(ray, r_all.ravel()[hit])
    np.testing.assert_array_equal(face, f_all.ravel()[hit])
    np.testing.assert_allclose(t, t_all[hit], rtol=0, atol=1e-12)


def _mesh_object(path: Path, scale: float = 1.0) -> ObjectSpec:
    return ObjectSpec(
        name="scan",
        parts=(PartSpec(kind="mesh", mesh=path, scale=(scale,) * 3),),
        T_world_object=Pose(np.array([0.5, 0.0, 0.0])),
        mass_kg=0.1,
    )


def test_a_mesh_of_overlapping_pieces_is_solid_where_they_overlap(tmp_path: Path) -> None:
    # Two closed boxes sharing x in [-0.01, 0.01], as in a convex decomposition: the crossing
    # parity would call the overlap empty.
    a = trimesh.creation.box(extents=[0.06, 0.03, 0.04])
    a.apply_translation([-0.02, 0.0, 0.02])
    b = a.copy()
    b.apply_translation([0.04, 0.0, 0.0])
    path = tmp_path / "pieces.obj"
    trimesh.util.concatenate([a, b]).export(path)
    geometry = object_geometry(_mesh_object(path))
    probes = np.array([[0.0, 0.0, 0.02], [-0.04, 0.0, 0.02], [0.045, 0.0, 0.03], [0.0, 0.0, 0.05]])
    assert geometry.contains(probes).tolist() == [True, True, True, False]
    assert geometry.union_occupancy.contains(probes).tolist() == [True, True, True, False]
    # The faces buried in the other box are not outer surface: no sample lands on them.
    points, _, _ = geometry.sample_outer_surface(2000, 5e-4, seed=0)
    assert len(points) > 0
    buried = (np.abs(points[:, 0]) < 0.0095) & (np.abs(points[:, 1]) < 0.0145)
    buried &= (points[:, 2] > 0.0005) & (points[:, 2] < 0.0395)
    assert not buried.any()


def test_mesh_grasps_are_cached_on_disk_and_keyed_by_file_and_scale(
    tmp_path: Path, _grasp_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "block.obj"
    trimesh.creation.box(extents=[0.05, 0.04, 0.10]).export(path)
    obj = _mesh_object(path)
    first = grasp_candidates(obj, obj.T_world_object, seed=0)
    entries = sorted(_grasp_cache.glob("grasps/*.npz"))
    assert len(entries) == 1
    # A hit needs no geometry.
    with monkeypatch.context() as patch:
        patch.setattr(candidates, "object_geometry", None)
        again = grasp_candidates(obj, obj.T_world_object, seed=0)
    assert [g.T_object_tcp.as_array().tolist() for g in again] == [
        g.T_object_tcp.as_array().tolist() for g in first
    ]
    grasp_candidates(_mesh_object(path, scale=0.9), obj.T_world_object, seed=0)
    trimesh.creation.box(extents=[0.05, 0.03, 0.10]).export(path)
    narrow = grasp_candidates(obj, obj.T_world_object, seed=0)
    assert len(list(_grasp_cache.glob("grasps/*.npz"))) == 3
    assert min(g.width_m for g in narrow) == pytest.approx(0.03, abs=1e-6)
    # An unreadable entry is reported and computed again.
    for entry in _grasp_cache.glob("grasps/*.npz"):
        entry.write_bytes(b"not an npz")
    with pytest.warns(RuntimeWarning, match="unreadable grasp cache"):
        rebuilt = grasp_candidates(obj, obj.T_world_object, seed=0)
    assert [g.width_m for g in rebuilt] == [g.width_m for g in narrow]


def test_config_file_loads_and_rejects_bad_values(tmp_path: Path) -> None:
    assert GraspConfig.load() == GraspConfig()
    bad = tmp_path / "grasps.yaml"
    bad.write_text("format_version: 1\nfriction: 0.5\n")
    with pytest.raises(InvalidConfigError, match="friction: unknown key"):
        GraspConfig.load(bad)
    bad.write_text("format_version: 1\nfriction_coefficient: -1\nnum_approaches: 0\n")
    with pytest.raises(InvalidConfigError, match=r"num_approaches must be >= 1.*friction_coeff"):
        GraspConfig.load(bad)
