"""Grasp candidates on a real scanned mesh: the top-ranked grasp of the YCB mug, for a
top-down demo grasp above its handle, is a rim or handle grasp, and the Panda holds the mug
with it through a 10 cm lift in MuJoCo (which collides with the scan's CoACD hulls)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demobridge.scripted import ScriptedController, Waypoint, top_down_grasp
from demobridge_env.pose import Pose
from demobridge_env.registration import make_scene_env
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.meshes import CACHE_ENV_VAR, load_mesh
from demobridge_env.scene.spec import ObjectSpec, PartSpec, SceneSpec, TableSpec
from retarget.grasps import grasp_candidates

C45 = float(np.sqrt(0.5))
LIFT_M = 0.10
RIM_BAND_M = 0.025  # a rim contact lies this close below the mug's top
HANDLE_BEYOND_M = 0.005  # a handle contact lies this far outside the body's radius


def _mug_scene(folder: Path) -> SceneSpec:
    collision = folder / "collision.obj"
    z_bottom = float(load_mesh(collision).bounds[0, 2])
    mug = ObjectSpec(
        name="mug",
        parts=(PartSpec(kind="mesh", mesh=folder / "textured.obj", collision_mesh=collision),),
        # Turned a quarter about z, so that the handle (the scan's -x) points along world -y.
        T_world_object=Pose(np.array([0.5, 0.0, -z_bottom]), np.array([C45, 0.0, 0.0, C45])),
        mass_kg=0.12,
    )
    return SceneSpec(name="ycb_mug", table=TableSpec(height_m=0.0), objects=(mug,))


@pytest.mark.slow
def test_top_ranked_ycb_mug_grasp_is_a_rim_or_handle_grasp_that_holds_through_a_lift(
    shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = shared_data / "meshes" / "mug"
    if not folder.is_dir():
        pytest.skip(f"YCB mug not found at {folder}")
    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path / "cache"))  # hulls and grasps
    env = make_scene_env(_mug_scene(folder))
    env.reset(seed=0)
    spec = env.compiled.spec.object("mug")
    T_world_mug = env.view.object_pose("mug")
    # The body is round, as wide as the scan's y extent; the handle sticks out along -x.
    (x_lo, y_lo, _), (x_hi, y_hi, top_z) = load_mesh(folder / "collision.obj").bounds
    radius = 0.5 * (y_hi - y_lo)
    axis_xy = np.array([x_hi - radius, 0.5 * (y_lo + y_hi)])
    assert x_lo < axis_xy[0] - radius - 0.02  # (the handle is where this test expects it)
    # A top-down demo grasp above the handle, closing across it, ranks the candidates.
    R = T_world_mug.rotation_matrix()
    handle_top = np.array([0.5 * (x_lo + axis_xy[0] - radius), axis_xy[1], top_z - 0.01])
    demo = top_down_grasp(T_world_mug.position + R @ handle_top, R[:, 1])
    grasps = grasp_candidates(spec, T_world_mug, demo, table_z=0.0, seed=0)
    assert grasps, "no grasp of the YCB mug"
    best = grasps[0]

    # What the mug offers to an 80 mm gripper: its rim or its handle, not its body.
    contacts = best.contacts_object
    on_rim = bool(np.all(contacts[:, 2] > top_z - RIM_BAND_M))
    off_axis = np.linalg.norm(contacts[:, :2] - axis_xy, axis=1)
    on_handle = bool(np.all(off_axis > radius + HANDLE_BEYOND_M))
    assert on_rim or on_handle, f"contacts {contacts.round(3).tolist()} are on neither"
    assert best.width_m < pc.GRIPPER_MAX_OPENING_M

    T_grasp = best.T_world_tcp(T_world_mug)
    approach = T_grasp.rotation_matrix()[:, 2]
    T_pre = Pose(T_grasp.position - 0.10 * approach, T_grasp.quat_wxyz)
    T_lift = Pose(T_grasp.position + [0.0, 0.0, LIFT_M], T_grasp.quat_wxyz)
    open_cmd = 1.0 - best.opening_m / pc.GRIPPER_MAX_OPENING_M
    controller = ScriptedController(env)

    def run(waypoints: list[Waypoint]) -> None:
        for action in controller.actions(waypoints):
            env.step(action)

    run([Waypoint(T_pre, open_cmd, 1.5), Waypoint(T_grasp, open_cmd, 1.0)])
    # The check works on the scan, the physics on its CoACD hulls (up to a voxel fatter): a
    # finger may brush the mug on the way in, but not knock it over or away.
    T_world_mug_now = env.view.object_pose("mug")
    pushed = np.linalg.norm(T_world_mug_now.position - T_world_mug.position)
    tilt = np.degrees(np.arccos(np.clip(T_world_mug_now.rotation_matrix()[2, 2], -1.0, 1.0)))
    assert pushed < 0.01 and tilt < 10.0, f"the approach pushed the mug {pushed * 1e3:.1f} mm"
    run([Waypoint(None, 1.0, 0.6)])
    z_closed = env.view.object_pose("mug").position[2]
    T_tcp_mug_closed = env.view.tcp_pose().inverse() @ env.view.object_pose("mug")
    run([Waypoint(T_lift, 1.0, 1.0), Waypoint(None, 1.0, 1.0)])
    T_tcp_mug_held = env.view.tcp_pose().inverse() @ env.view.object_pose("mug")

    lifted = env.view.object_pose("mug").position[2] - z_closed
    slip = np.linalg.norm(T_tcp_mug_held.position - T_tcp_mug_closed.position)
    assert lifted > LIFT_M - 0.01, f"the mug rose {lifted * 1e3:.1f} mm"
    assert slip < 0.005, f"the mug slipped {slip * 1e3:.1f} mm in the gripper"
    assert env.view.is_grasped("mug")
