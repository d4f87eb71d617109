"""SceneSpec → MuJoCo: bodies, masses, cameras, lights, the robot, keyframe and resting physics."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from demobridge_env.errors import InvalidSceneError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.compiler import INIT_KEYFRAME, CompiledScene, compile_scene
from demobridge_env.scene.spec import (
    CameraSpec,
    ObjectSpec,
    PartSpec,
    RobotSpec,
    SceneSpec,
    TableSpec,
)

TABLE = TableSpec(size_xy_m=(1.2, 0.8), height_m=0.1, center_xy_m=(0.45, 0.0))
TOP_Z = TABLE.height_m


def _yaw(theta: float) -> np.ndarray:
    return np.array([np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)])


def _box(name: str, xy: tuple[float, float], half: float, z_gap: float = 0.0, **kw) -> ObjectSpec:
    return ObjectSpec(
        name=name,
        parts=(PartSpec(kind="box", size=(half, half, half)),),
        T_world_object=Pose(np.array([xy[0], xy[1], TOP_Z + half + z_gap])),
        mass_kg=kw.pop("mass_kg", 0.2),
        **kw,
    )


@pytest.fixture(autouse=True)
def _hull_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DEMOBRIDGE_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def compiled() -> CompiledScene:
    """A scene with a free box, a static two-part object, a free cylinder and two cameras."""
    spec = SceneSpec(
        name="compiler_test",
        table=TABLE,
        robot=RobotSpec(
            T_world_base=Pose(np.array([0.0, 0.0, TOP_Z]), _yaw(0.3)),
            q_init=(0.1, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8),
        ),
        objects=(
            _box("cube", (0.5, -0.2), 0.025, z_gap=0.004, mass_kg=0.25),
            ObjectSpec(
                name="stand",
                parts=(
                    PartSpec(
                        kind="box",
                        size=(0.05, 0.05, 0.01),
                        T_object_part=Pose(np.array([0.0, 0.0, 0.01])),
                    ),
                    PartSpec(
                        kind="capsule",
                        size=(0.01, 0.05),
                        T_object_part=Pose(np.array([0.0, 0.0, 0.07])),
                    ),
                ),
                T_world_object=Pose(np.array([0.6, 0.25, TOP_Z])),
                mass_kg=2.0,
                graspable=False,
            ),
            ObjectSpec(
                name="can",
                parts=(PartSpec(kind="cylinder", size=(0.03, 0.06)),),
                T_world_object=Pose(np.array([0.4, 0.2, TOP_Z + 0.06]), _yaw(1.0)),
                mass_kg=0.35,
                friction=0.7,
            ),
        ),
        cameras=(
            CameraSpec(name="front", T_world_camera=Pose(np.array([1.4, 0.0, 0.6]))),
            CameraSpec(
                name="eyes",
                kind="stereo",
                baseline_m=0.12,
                T_world_camera=Pose(np.array([0.5, -0.9, 0.6]), np.array([0.8, 0.6, 0.0, 0.0])),
                width=800,
                height=600,
            ),
        ),
    )
    return compile_scene(spec)


def _reset(compiled: CompiledScene) -> mujoco.MjData:
    data = mujoco.MjData(compiled.model)
    mujoco.mj_resetDataKeyframe(compiled.model, data, compiled.model.key(INIT_KEYFRAME).id)
    mujoco.mj_forward(compiled.model, data)
    return data


def test_physics_options_are_set(compiled: CompiledScene) -> None:
    opt = compiled.model.opt
    assert opt.timestep == 0.002
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert opt.impratio == 10.0
    np.testing.assert_array_equal(opt.gravity, [0.0, 0.0, -9.81])


def test_model_has_the_robot_joints_and_actuators(compiled: CompiledScene) -> None:
    model = compiled.model
    for name in (*pc.JOINT_NAMES, *pc.FINGER_JOINT_NAMES):
        assert model.joint(name).name == name
    actuators = [model.actuator(i).name for i in range(model.nu)]
    assert actuators == list(pc.ACTUATOR_NAMES)
    for name in (*pc.LINK_NAMES, *pc.FINGER_BODY_NAMES):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0
    for site in (pc.FLANGE_SITE, pc.TCP_SITE):
        assert model.site(site).name == site


def test_robot_base_is_placed_at_its_pose(compiled: CompiledScene) -> None:
    data = _reset(compiled)
    link0 = compiled.model.body("link0").id
    T = compiled.spec.robot.T_world_base
    np.testing.assert_allclose(data.xpos[link0], T.position, atol=1e-12)
    np.testing.assert_allclose(data.xmat[link0].reshape(3, 3), T.rotation_matrix(), atol=1e-12)


def test_graspable_objects_are_free_and_static_ones_fixed(compiled: CompiledScene) -> None:
    model = compiled.model
    for name in ("cube", "can"):
        body = compiled.object_body_ids[name]
        assert model.body_jntnum[body] == 1
        joint = model.body_jntadr[body]
        assert model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE
        assert model.joint(f"{name}/free").id == joint
        assert compiled.object_qpos_adr[name] == model.jnt_qposadr[joint]
        assert compiled.object_qvel_adr[name] == model.jnt_dofadr[joint]
    stand = compiled.object_body_ids["stand"]
    assert model.body_jntnum[stand] == 0
    assert model.body_weldid[stand] == 0, "a static object is welded to the world"
    assert "stand" not in compiled.object_qpos_adr
    assert model.body(stand).name == "stand"


def test_object_mass_equals_mass_kg(compiled: CompiledScene) -> None:
    for obj in compiled.spec.objects:
        mass = compiled.model.body_mass[compiled.object_body_ids[obj.name]]
        assert mass == pytest.approx(obj.mass_kg, rel=0.01), obj.name


def test_cylinder_inertia_matches_the_closed_form(compiled: CompiledScene) -> None:
    m, r, h = 0.35, 0.03, 0.12
    expected = sorted([m * (3 * r**2 + h**2) / 12] * 2 + [m * r**2 / 2])
    inertia = compiled.model.body_inertia[compiled.object_body_ids["can"]]
    np.testing.assert_allclose(sorted(inertia), expected, rtol=1e-6)


def test_init_keyframe_holds_q_init_open_fingers_and_object_poses(compiled: CompiledScene) -> None:
    model = compiled.model
    data = _reset(compiled)
    for name, q in zip(pc.JOINT_NAMES, compiled.spec.robot.q_init or (), strict=True):
        assert data.qpos[model.jnt_qposadr[model.joint(name).id]] == pytest.approx(q)
    for name in pc.FINGER_JOINT_NAMES:
        assert data.qpos[model.jnt_qposadr[model.joint(name).id]] == pytest.approx(0.04)
    adr = compiled.object_qpos_adr["can"]
    np.testing.assert_allclose(
        data.qpos[adr : adr + 7], compiled.spec.object("can").T_world_object.as_array()
    )
    np.testing.assert_allclose(data.ctrl[:7], compiled.spec.robot.q_init)
    assert data.ctrl[7] == pytest.approx(0.04)


def test_robot_holds_its_initial_posture(compiled: CompiledScene) -> None:
    model = compiled.model
    data = _reset(compiled)
    mujoco.mj_step(model, data, nstep=250)
    adr = [model.jnt_qposadr[model.joint(n).id] for n in pc.JOINT_NAMES]
    np.testing.assert_allclose(data.qpos[adr], compiled.spec.robot.q_init, atol=0.01)


def test_stereo_camera_expands_into_a_pair_one_baseline_apart(compiled: CompiledScene) -> None:
    model = compiled.model
    assert compiled.camera_names == ("front", "eyes_left", "eyes_right")
    data = _reset(compiled)
    left, right = model.camera("eyes_left").id, model.camera("eyes_right").id
    cam = compiled.spec.cameras[1]
    R = cam.T_world_camera.rotation_matrix()
    np.testing.assert_allclose(
        data.cam_xpos[right] - data.cam_xpos[left], 0.12 * R[:, 0], atol=1e-9
    )
    np.testing.assert_allclose(
        (data.cam_xpos[right] + data.cam_xpos[left]) / 2, cam.T_world_camera.position, atol=1e-9
    )
    for cid in (left, right):
        np.testing.assert_allclose(data.cam_xmat[cid].reshape(3, 3), R, atol=1e-9)
        assert model.cam_fovy[cid] == cam.fovy_deg
        np.testing.assert_array_equal(model.cam_resolution[cid], [800, 600])


def test_lights_cast_no_shadows_and_offscreen_rendering_is_cheap(compiled: CompiledScene) -> None:
    model = compiled.model
    assert model.nlight >= 1
    assert not model.light_castshadow.any()
    assert model.vis.quality.shadowsize == 0
    assert model.vis.quality.offsamples == 0
    assert model.vis.global_.offwidth >= 800 and model.vis.global_.offheight >= 600


def test_primitive_dropped_above_the_table_comes_to_rest_on_it(compiled: CompiledScene) -> None:
    model = compiled.model
    data = _reset(compiled)
    mujoco.mj_step(model, data, nstep=500)  # 1 s
    for name, half_height in (("cube", 0.025), ("can", 0.06)):
        adr, vadr = compiled.object_qpos_adr[name], compiled.object_qvel_adr[name]
        assert data.qpos[adr + 2] == pytest.approx(TOP_Z + half_height, abs=1e-3), name
        assert np.linalg.norm(data.qvel[vadr : vadr + 6]) < 1e-3, name
    np.testing.assert_allclose(
        data.qpos[compiled.object_qpos_adr["cube"] :][:2], [0.5, -0.2], atol=1e-3
    )


def test_mjcf_text_loads_back_into_the_same_model(compiled: CompiledScene) -> None:
    reloaded = mujoco.MjModel.from_xml_string(compiled.mjcf)
    model = compiled.model
    assert (reloaded.nq, reloaded.nbody, reloaded.ngeom, reloaded.ncam, reloaded.nkey) == (
        model.nq, model.nbody, model.ngeom, model.ncam, model.nkey
    )  # fmt: skip
    # MJCF text keeps 6 significant digits.
    np.testing.assert_allclose(reloaded.body_mass, model.body_mass, rtol=1e-5)


def test_mesh_object_has_a_visual_mesh_and_colliding_hulls(tmp_path: Path) -> None:
    path = tmp_path / "block.obj"
    trimesh.creation.box(extents=(0.04, 0.06, 0.08)).export(path)
    spec = SceneSpec(
        name="mesh",
        table=TABLE,
        objects=(
            ObjectSpec(
                name="block",
                parts=(PartSpec(kind="mesh", mesh=path, scale=(1.0, 1.0, 0.5)),),
                T_world_object=Pose(np.array([0.5, 0.0, TOP_Z + 0.02 + 0.003])),
                mass_kg=0.15,
            ),
        ),
    )
    compiled = compile_scene(spec)
    model = compiled.model
    body = compiled.object_body_ids["block"]
    geoms = [model.geom(i) for i in range(model.ngeom) if model.geom_bodyid[i] == body]
    visual = [g for g in geoms if g.name.endswith("/visual")]
    hulls = [g for g in geoms if "/hull" in g.name]
    assert len(visual) == 1 and visual[0].contype == 0 and visual[0].conaffinity == 0
    assert visual[0].group == 2 and visual[0].type == mujoco.mjtGeom.mjGEOM_MESH
    assert len(hulls) == 1 and hulls[0].group == 3 and hulls[0].contype == 1
    assert hulls[0].condim == 4
    assert model.body_mass[body] == pytest.approx(0.15, rel=0.01)
    # Box inertia from the hull: I_x = m (b^2 + c^2) / 12 with the z extent scaled to 4 cm.
    m, a, b, c = 0.15, 0.04, 0.06, 0.04
    expected = sorted([m * (b**2 + c**2) / 12, m * (a**2 + c**2) / 12, m * (a**2 + b**2) / 12])
    np.testing.assert_allclose(sorted(model.body_inertia[body]), expected, rtol=1e-3)
    data = _reset(compiled)
    mujoco.mj_step(model, data, nstep=400)
    adr = compiled.object_qpos_adr["block"]
    assert data.qpos[adr + 2] == pytest.approx(TOP_Z + 0.02, abs=1e-3)


def test_invalid_spec_is_rejected_before_compiling() -> None:
    spec = SceneSpec(name="bad", objects=(_box("hand", (0.5, 0.0), 0.02),), source="code")
    with pytest.raises(InvalidSceneError, match="'hand' is taken by the robot"):
        compile_scene(spec)


def test_floor_lies_below_the_table(compiled: CompiledScene) -> None:
    model = compiled.model
    data = _reset(compiled)
    floor = model.geom("floor").id
    top = model.geom("table/top").id
    assert data.geom_xpos[floor][2] < data.geom_xpos[top][2] - model.geom_size[top][2]
    assert data.geom_xpos[top][2] + model.geom_size[top][2] == pytest.approx(TOP_Z)


# YCB scans from the shared data folder: (mass in kg, whether the shape is concave).
YCB_OBJECTS = {
    "mug": (0.12, True),
    "plate": (0.28, True),
    "bowl": (0.15, True),
    "blue_cup": (0.05, True),
    "yellow_cup": (0.05, True),
    "pitcher": (0.18, True),
}
# At rest: slower than 5 mm/s and 0.05 rad/s.
REST_LIN_MPS, REST_ANG_RADPS = 0.005, 0.05


@pytest.fixture(scope="session")
def ycb_meshes(shared_data: Path) -> Path:
    folder = shared_data / "meshes"
    if not folder.is_dir():
        pytest.skip(f"YCB meshes not found at {folder}")
    return folder


@pytest.fixture(scope="session")
def ycb_hull_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One decomposition per mesh for the whole session (CoACD takes ~20 s a mesh)."""
    return tmp_path_factory.mktemp("ycb_hulls")


@pytest.mark.slow
@pytest.mark.parametrize("name", list(YCB_OBJECTS))
def test_ycb_object_dropped_on_the_table_comes_to_rest_upright(
    name: str, ycb_meshes: Path, ycb_hull_cache: Path, tmp_path: Path
) -> None:
    from demobridge_env.scene.loader import load_scene
    from demobridge_env.scene.meshes import load_mesh

    folder = ycb_meshes / name
    z_bottom = float(load_mesh(folder / "collision.obj").bounds[0, 2])
    mass, concave = YCB_OBJECTS[name]
    drop_m = 0.01
    scene = tmp_path / "scene.yaml"
    scene.write_text(
        "format_version: 1\n"
        f"name: ycb_{name}\n"
        "table: {height_m: 0.0}\n"
        "objects:\n"
        f"  - name: {name}\n"
        f"    shape: {{type: mesh, mesh: {folder / 'textured.obj'}, "
        f"collision_mesh: {folder / 'collision.obj'}}}\n"
        f"    pose: {{position: [0.55, 0.0, {drop_m - z_bottom}]}}\n"
        f"    mass_kg: {mass}\n"
    )
    compiled = compile_scene(load_scene(scene), hull_cache_dir=ycb_hull_cache)
    model = compiled.model
    body = compiled.object_body_ids[name]
    hulls = [
        i for i in range(model.ngeom) if model.geom_bodyid[i] == body and model.geom_group[i] == 3
    ]
    if concave:
        assert len(hulls) > 1, f"{name} is concave but got {len(hulls)} hull"
    assert model.body_mass[body] == pytest.approx(mass, rel=0.01)

    data = _reset(compiled)
    mujoco.mj_step(model, data, nstep=round(2.0 / model.opt.timestep))
    adr, vadr = compiled.object_qpos_adr[name], compiled.object_qvel_adr[name]
    lin = np.linalg.norm(data.qvel[vadr : vadr + 3])
    ang = np.linalg.norm(data.qvel[vadr + 3 : vadr + 6])
    assert lin < REST_LIN_MPS and ang < REST_ANG_RADPS, f"{name} still moving: {lin}, {ang}"
    pose = Pose.from_array(data.qpos[adr : adr + 7])
    tilt = np.degrees(np.arccos(np.clip(pose.rotation_matrix()[2, 2], -1.0, 1.0)))
    assert tilt < 5.0, f"{name} tipped over by {tilt:.1f} deg"
    # It rests on the table on its bottom: no sinking through, no floating.
    assert pose.position[2] == pytest.approx(-z_bottom, abs=0.001)
    np.testing.assert_allclose(pose.position[:2], [0.55, 0.0], atol=0.02)
