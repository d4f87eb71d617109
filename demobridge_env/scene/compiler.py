"""SceneSpec → ``mujoco.MjSpec`` → ``mujoco.MjModel``: table, Panda, objects, cameras, lights.

The Panda's MJCF is the root of the model, so its names stay unprefixed (``joint1``,
``actuator1``, ``hand``; the loader keeps scene names from clashing with them); its base is
moved to ``spec.robot.T_world_base``. Object meshes are put into the MjSpec directly and the
Panda's asset folders are made absolute, so the MJCF text loads from any working directory.

Keyframes of the Panda's MJCF are kept (MuJoCo puts the objects at their spec poses in them).
The model adds a keyframe ``init``: the arm at ``q_init`` (``Q_HOME`` when not given), the
fingers open, every object at its spec pose, and each position servo's control at its joint's
position, so the scene holds still when reset to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.checks import MIN_OFFSCREEN_SIZE, TABLE_BODY_NAME
from demobridge_env.scene.loader import validate_scene
from demobridge_env.scene.meshes import HullParams
from demobridge_env.scene.mjcf_objects import add_object
from demobridge_env.scene.spec import CameraSpec, SceneSpec, TableSpec
from demobridge_env.yaml_safe import FILE_ERRORS

TIMESTEP_S = 0.002
INIT_KEYFRAME = "init"
# The floor sits this far below a table top at z = 0 (a table top higher up stands on z = 0).
TABLE_STANDARD_HEIGHT_M = 0.75
_TABLE_RGBA = (0.62, 0.5, 0.38, 1.0)
_FLOOR_RGBA = (0.35, 0.37, 0.4, 1.0)
_LEG_HALF_WIDTH_M = 0.025


@dataclass(frozen=True)
class CompiledScene:
    """A compiled scene and where its objects and cameras live in the model."""

    spec: SceneSpec
    model: mujoco.MjModel
    mjcf: str  # the MJCF text (MjSpec.to_xml), for debugging and saving
    object_body_ids: dict[str, int]
    object_qpos_adr: dict[str, int]  # graspable objects' free joints: 7 values, pos + quat wxyz
    object_qvel_adr: dict[str, int]  # their 6 velocity values
    camera_names: tuple[str, ...]  # MuJoCo camera names in the model, stereo pairs expanded


def compile_scene(
    spec: SceneSpec,
    hull_params: HullParams | None = None,
    hull_cache_dir: Path | None = None,
) -> CompiledScene:
    """Validate ``spec`` and compile it; raises ``InvalidSceneError`` or ``DemoBridgeError``.

    ``hull_params`` and ``hull_cache_dir`` tune and locate the convex decomposition of
    concave collision meshes (defaults: ``HullParams()``, ``meshes.hull_cache_dir()``).
    """
    validate_scene(spec)
    try:
        mj = _robot_root(spec)
        _set_physics_options(mj)
        _add_table(mj, spec.table)
        for obj in spec.objects:
            add_object(mj, obj, hull_params, hull_cache_dir)
        camera_names = tuple(name for cam in spec.cameras for name in _add_camera(mj, cam))
        _set_lights_and_visual(mj, spec.cameras)
        key = mj.add_key(name=INIT_KEYFRAME)  # filled in once the qpos layout is known
        model = _compile(mj, spec)
        _fill_init_keyframe(key, model, spec)
    except FILE_ERRORS as exc:  # mesh and hull work on files: the last line of defence
        raise DemoBridgeError(
            f"scene {spec.name!r} ({spec.source}) failed to compile: "
            f"{type(exc).__name__}: {str(exc)[:300]}"
        ) from exc
    object_body_ids = {o.name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, o.name)
                       for o in spec.objects}  # fmt: skip
    free_joints = {o.name: model.joint(f"{o.name}/free").id for o in spec.objects if o.graspable}
    return CompiledScene(
        spec=spec,
        model=model,
        mjcf=mj.to_xml(),
        object_body_ids=object_body_ids,
        object_qpos_adr={n: int(model.jnt_qposadr[j]) for n, j in free_joints.items()},
        object_qvel_adr={n: int(model.jnt_dofadr[j]) for n, j in free_joints.items()},
        camera_names=camera_names,
    )


def _compile(mj: mujoco.MjSpec, spec: SceneSpec) -> mujoco.MjModel:
    try:
        return mj.compile()
    except ValueError as exc:  # MuJoCo reports compile errors as ValueError
        raise DemoBridgeError(
            f"scene {spec.name!r} ({spec.source}) failed to compile: {exc}"
        ) from exc


def _robot_root(spec: SceneSpec) -> mujoco.MjSpec:
    try:
        mj = mujoco.MjSpec.from_file(str(pc.PANDA_XML))
    except ValueError as exc:
        raise DemoBridgeError(f"cannot load the Panda MJCF {pc.PANDA_XML}: {exc}") from exc
    mj.modelname = spec.name
    mj.meshdir = str((pc.PANDA_DIR / mj.meshdir).resolve())
    mj.texturedir = str((pc.PANDA_DIR / mj.texturedir).resolve())
    base = mj.body(pc.LINK_NAMES[0])
    if base is None:
        raise DemoBridgeError(f"{pc.PANDA_XML} has no body {pc.LINK_NAMES[0]!r}")
    T_world_link0 = spec.robot.T_world_base @ Pose(np.array(base.pos), np.array(base.quat))
    base.pos = T_world_link0.position
    base.quat = T_world_link0.quat_wxyz
    return mj


def _set_physics_options(mj: mujoco.MjSpec) -> None:
    mj.option.timestep = TIMESTEP_S
    mj.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    mj.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    mj.option.impratio = 10.0
    mj.option.gravity = [0.0, 0.0, -9.81]


def _add_table(mj: mujoco.MjSpec, table: TableSpec) -> None:
    half_x, half_y = table.size_xy_m[0] / 2, table.size_xy_m[1] / 2
    half_t = table.thickness_m / 2
    cx, cy = table.center_xy_m
    body = mj.worldbody.add_body(name=TABLE_BODY_NAME, pos=[cx, cy, table.height_m - half_t])
    body.add_geom(
        name="table/top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half_x, half_y, half_t],
        rgba=_TABLE_RGBA,
        friction=[table.friction, 0.005, 0.0001],
    )
    floor_z = min(0.0, table.height_m - TABLE_STANDARD_HEIGHT_M)
    leg_half = (table.height_m - table.thickness_m - floor_z) / 2
    if leg_half > 0.005:
        inset = 2 * _LEG_HALF_WIDTH_M
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            body.add_geom(
                name=f"table/leg{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[_LEG_HALF_WIDTH_M, _LEG_HALF_WIDTH_M, leg_half],
                pos=[sx * (half_x - inset), sy * (half_y - inset), -half_t - leg_half],
                rgba=_TABLE_RGBA,
                contype=0,
                conaffinity=0,
            )
    mj.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        pos=[0.0, 0.0, floor_z],
        rgba=_FLOOR_RGBA,
    )


def _add_camera(mj: mujoco.MjSpec, cam: CameraSpec) -> tuple[str, ...]:
    pose = cam.T_world_camera
    names = cam.mujoco_names()
    if cam.kind == "stereo":
        half = (cam.baseline_m or 0.0) / 2
        x_axis = pose.rotation_matrix()[:, 0]
        positions = [pose.position - half * x_axis, pose.position + half * x_axis]
    else:
        positions = [pose.position]
    for name, position in zip(names, positions, strict=True):
        mj.worldbody.add_camera(
            name=name,
            pos=position,
            quat=pose.quat_wxyz,
            fovy=cam.fovy_deg,
            resolution=[cam.width, cam.height],
        )
    return names


def _set_lights_and_visual(mj: mujoco.MjSpec, cameras: tuple[CameraSpec, ...]) -> None:
    """Two shadowless directional lights and no offscreen multisampling: fast CPU rendering."""
    for light in mj.lights:
        light.castshadow = False
    for name, direction, diffuse in (
        ("key", (-0.4, 0.3, -1.0), 0.6),
        ("fill", (0.5, -0.6, -0.8), 0.3),
    ):
        mj.worldbody.add_light(
            name=f"light/{name}",
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            dir=direction,
            pos=[0.0, 0.0, 2.0],
            diffuse=[diffuse] * 3,
            specular=[0.1] * 3,
            castshadow=False,
        )
    mj.visual.headlight.ambient = [0.3] * 3
    mj.visual.headlight.diffuse = [0.3] * 3
    mj.visual.quality.shadowsize = 0
    mj.visual.quality.offsamples = 0
    mj.visual.global_.offwidth = max([MIN_OFFSCREEN_SIZE[0], *(c.width for c in cameras)])
    mj.visual.global_.offheight = max([MIN_OFFSCREEN_SIZE[1], *(c.height for c in cameras)])


def _fill_init_keyframe(key: mujoco.MjsKey, model: mujoco.MjModel, spec: SceneSpec) -> None:
    """Write the ``init`` keyframe into the compiled model and the spec (for the MJCF text)."""
    qpos = model.qpos0.copy()
    q_arm = spec.robot.q_init if spec.robot.q_init is not None else pc.Q_HOME
    for name, q in zip(pc.JOINT_NAMES, q_arm, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = q
    for name in pc.FINGER_JOINT_NAMES:
        qpos[model.jnt_qposadr[model.joint(name).id]] = pc.FINGER_MAX_M
    for obj in spec.objects:
        if obj.graspable:
            adr = model.jnt_qposadr[model.joint(f"{obj.name}/free").id]
            qpos[adr : adr + 7] = obj.T_world_object.as_array()
    ctrl = np.zeros(model.nu)
    for i in range(model.nu):
        # A position servo on a joint holds still when its target is the joint's position.
        if (
            model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
            and model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE
        ):
            q = qpos[model.jnt_qposadr[model.actuator_trnid[i, 0]]]
            lo, hi = model.actuator_ctrlrange[i]
            ctrl[i] = np.clip(q, lo, hi) if model.actuator_ctrllimited[i] else q
    key_id = model.key(INIT_KEYFRAME).id
    model.key_qpos[key_id] = qpos
    model.key_ctrl[key_id] = ctrl
    key.qpos = qpos
    key.ctrl = ctrl
