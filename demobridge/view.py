"""``demobridge view RUN_DIR``: a run folder as a Rerun recording, to scrub through in 3-D.

The recording (``RUN_DIR/run.rrd``; open it with ``rerun RUN_DIR/run.rrd``) holds, on two
timelines (``step``: the rollout's control steps; ``demo_frame``: the demonstration's frames):

- ``world/bodies/<body>``: the robot's links and the objects as meshes, moving over the steps;
- ``world/tcp/executed``: the executed TCP path; ``world/plans/attempt_<n>``: every planned
  TCP path, one per attempt, labelled with its phase, option and outcome;
- ``demo/hand`` and ``demo/objects/<name>``: the demonstrated hand keypoints (with bones)
  and object tracks, frame by frame, and each object's whole track;
- ``events``: the detected grasp and release of every hold, on the demo timeline;
- ``attempts``: every attempt's outcome and failure reason, where it began in the rollout;
- ``camera/<name>``: the scene camera images every few steps.

Rerun is an optional dependency (the ``lerobot`` extra installs it); the core never imports it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import trimesh
from numpy.typing import NDArray
from tqdm import tqdm

from demobridge_env.demo_io import load_demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.robot.kinematics import tcp_transform
from retarget.rollout import load_rollout

RECORDING = "run.rrd"
BONES = (
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10),
    (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (0, 17), (17, 18),
    (18, 19), (19, 20),
)  # fmt: skip
OUTCOME_LEVEL = {"committed": "INFO", "backtracked": "WARN"}


def _geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        return trimesh.Trimesh(model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=(8, 8))
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=1, radius=size[0])
    return None  # planes and height fields: the table is a box


def body_meshes(model: mujoco.MjModel) -> dict[int, tuple[trimesh.Trimesh, NDArray[np.float32]]]:
    """Per body, its geoms (the visual ones where it has any) as one mesh in the body frame,
    with a colour."""
    out = {}
    for body in range(1, model.nbody):
        geoms = np.flatnonzero(model.geom_bodyid == body)
        visual = [g for g in geoms if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0]
        parts, colours = [], []
        for g in visual or list(geoms):
            part = _geom_mesh(model, int(g))
            if part is None:
                continue
            T = np.eye(4)
            T[:3, :3] = _quat_matrix(model.geom_quat[g])
            T[:3, 3] = model.geom_pos[g]
            parts.append(part.apply_transform(T))
            colours.append(model.geom_rgba[g])
        mesh = trimesh.util.concatenate(parts) if parts else None
        if isinstance(mesh, trimesh.Trimesh):
            out[body] = (mesh, np.mean(colours, axis=0).astype(np.float32))
    return out


def _quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=np.float64))
    return R.reshape(3, 3)


def _log_demo(rec: Any, rr: Any, run_dir: Path, report: dict[str, Any]) -> None:
    demo_path = run_dir / "demo.npz"
    if not demo_path.is_file():
        return
    demo = load_demo(demo_path)
    for name, poses in demo.object_poses.items():
        track = poses[demo.object_valid[name], :3]
        rec.log(f"demo/objects/{name}/track", rr.LineStrips3D([track]), static=True)
    for k in range(demo.num_frames):
        rec.set_time("demo_frame", sequence=k)
        if demo.hand_valid[k]:
            kp = demo.hand_keypoints[k]
            rec.log("demo/hand", rr.Points3D(kp, radii=0.004))
            rec.log("demo/hand/bones", rr.LineStrips3D([kp[list(b)] for b in BONES]))
        for name, poses in demo.object_poses.items():
            if demo.object_valid[name][k]:
                rec.log(f"demo/objects/{name}", rr.Points3D(poses[k : k + 1, :3], radii=0.01))
    for h in report.get("events", {}).get("holds", []):
        for key, what in (("grasp_frame", "grasp"), ("release_frame", "release")):
            rec.set_time("demo_frame", sequence=int(h[key]))
            rec.log("events", rr.TextLog(f"{what} {h['object']} (frame {h[key]})"))


def _log_plans(rec: Any, rr: Any, run_dir: Path, report: dict[str, Any], base: Any) -> None:
    attempts = {a["number"]: a for a in report.get("attempts", [])}
    with np.load(run_dir / "trajectory.npz") as traj:
        keys = sorted(k for k in traj.files if k.startswith("attempt/"))
        paths: dict[int, list[NDArray[np.float64]]] = {}
        for key in keys:
            number = int(key.split("/")[1])
            tcp = base.as_matrix() @ tcp_transform(traj[key])
            paths.setdefault(number, []).append(tcp[:, :3, 3])
    for number, strips in paths.items():
        a = attempts.get(number, {})
        label = f"#{number} {a.get('phase', '')}: {a.get('option', '')} ({a.get('outcome', '')})"
        rec.log(
            f"world/plans/attempt_{number}", rr.LineStrips3D(strips, labels=[label]), static=True
        )


def write_recording(run_dir: Path, out: Path | None = None, images_every: int = 5) -> Path:
    """Write ``run_dir``'s recording to ``out`` (default ``run_dir/run.rrd``)."""
    try:
        import rerun as rr
    except ImportError:
        raise DemoBridgeError(
            "demobridge view needs rerun-sdk (pip install rerun-sdk, or the lerobot extra)"
        ) from None
    report_path = run_dir / "report.json"
    if not (run_dir / "rollout.npz").is_file() or not report_path.is_file():
        raise DemoBridgeError(f"{run_dir} is not a run folder (no rollout.npz and report.json)")
    report = json.loads(report_path.read_text())
    rollout = load_rollout(run_dir)
    out = out or run_dir / RECORDING
    rec = rr.RecordingStream("demobridge", recording_id=str(run_dir.resolve()))
    rec.save(str(out))
    env: DemoBridgeEnv = rollout.make_env(render_mode="rgb_array").unwrapped  # type: ignore[assignment]
    env.reset(seed=rollout.reset_seed, options=rollout.reset_options or None)
    model, data = env.model, env.data
    meshes = body_meshes(model)
    for body, (mesh, rgba) in meshes.items():
        rec.log(
            f"world/bodies/{model.body(body).name}",
            rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                      albedo_factor=rgba),
            static=True,
        )  # fmt: skip
    base = env.compiled.spec.robot.T_world_base
    _log_plans(rec, rr, run_dir, report, base)
    _log_demo(rec, rr, run_dir, report)
    for a in report.get("attempts", []):
        rec.set_time("step", sequence=int(a.get("start_step", 0)))
        why = f": {a['reason']}" if a.get("reason") else ""
        level = OUTCOME_LEVEL.get(a["outcome"], "ERROR")
        rec.log("attempts", rr.TextLog(f"#{a['number']} {a['phase']}, {a['option']}: "
                                       f"{a['outcome']}{why}", level=level))  # fmt: skip
    tcp_path = []
    cameras = list(env.compiled.camera_names)
    for i in tqdm(range(rollout.num_steps + 1), desc="recording", unit="step"):
        env.set_state(rollout.state(i))
        rec.set_time("step", sequence=i)
        for body in meshes:
            rec.log(
                f"world/bodies/{model.body(body).name}",
                rr.Transform3D(translation=data.xpos[body], quaternion=_xyzw(data.xquat[body])),
            )
        tcp_path.append(env.view.tcp_pose().position)
        rec.log("world/tcp", rr.Points3D(tcp_path[-1:], radii=0.008))
        if images_every and i % images_every == 0:
            for cam in cameras:
                env.render_camera = cam
                frame = env.render()
                if frame is not None:
                    rec.log(f"camera/{cam}", rr.Image(frame).compress(jpeg_quality=85))
    rec.log("world/tcp/executed", rr.LineStrips3D([np.array(tcp_path)]), static=True)
    rec.flush()
    env.close()
    return out


def _xyzw(q_wxyz: NDArray[np.float64]) -> Any:
    import rerun as rr

    return rr.Quaternion(xyzw=[q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]])
