"""Render a stereo test recording of a hand demonstration, with its ground truth.

A motion (``MOTIONS``: lift and place, a pour tilted past 90 degrees, a release and regrasp)
comes from a synthetic human demonstration (``tasks.synthetic.patterns``): a kinematic adult
hand at human speeds, with rests on the object. MuJoCo renders it with scanned YCB meshes on
the demo's object paths, a second object standing by, an untracked distractor, the hand
(``hand_body``) in front of the object while it holds it, a noise-textured table, lights that
change over the recording, motion blur (each frame averages renders over half the frame
interval) and sensor noise. The view looks over the person's side at the objects, about
0.7 m away, so the hand covers much of the object while holding it.

Written into ``out``: ``left/%04d.png``, ``right/%04d.png``, ``depth/%04d.png`` (the left
camera's true depth, 16-bit mm, for the RGB-D backend), ``calib.yaml``, ``intrinsics.yaml``
(the left camera, for RGB-D), ``prompts.json``, ``hand_landmarks_2d.npz`` (the true 2D
keypoints with 1 px noise, for the ``synthetic`` hand backend) and ``truth.npz``: object
poses (mesh frame), hand keypoints (world), the camera, the true holds and, per frame and
object, the share of its silhouette the hand covers.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge.recording import scene_xml
from demobridge.recording.hand_body import HAND_GROUP, HandBody, skin_texture
from demobridge.recording.layout import object_paths
from demobridge.recording.scene_xml import BASELINE_M, FOVY_DEG, HEIGHT, WIDTH
from demobridge_env.pose import Pose
from perception.calibration import StereoCalibration, save_calibration

MOTIONS = {"lift_place": "hand_rests", "pour": "tilt130", "regrasp": "regrasp"}
HAND_LOOKS = ("real", "capsule", "none")
HAND_VIDEO = "hands/human_hand_video.mp4"
PIXEL_NOISE_PX = 1.0
MIN_INSIDE = 11  # keypoints in the image for a detector to report the hand
SENSOR_NOISE = 2.0  # grey levels, per pixel and channel
COVER_CHECK_M = 0.25
BLUR_OFFSETS = (-0.25, 0.0, 0.25)  # sub-frame render times: half a frame's exposure


@dataclass(frozen=True)
class Truth:
    T_world_object: dict[str, NDArray[np.float64]]  # name -> (T, 4, 4), the mesh file's frame
    T_world_cam: Pose  # the left camera, OpenCV axes
    table_height_m: float
    holds: list[tuple[str, int, int]]  # object, grasp frame, release frame
    meshes: dict[str, tuple[Path, Path]]  # tracked name -> (visual, collision)
    hand_keypoints: NDArray[np.float64]  # (T, 21, 3) world
    hand_visible: NDArray[np.bool_]  # (T,) the hand is in view
    hand_cover: dict[str, NDArray[np.float64]]  # name -> (T,) share of its silhouette covered
    fps: float


def _project(K: NDArray, shift_m: float, pts_cam: NDArray) -> NDArray:
    uvw = pts_cam @ K.T
    uvw[..., 0] += K[0, 0] * shift_m
    return np.asarray(uvw[..., :2] / uvw[..., 2:])


def _hand_near(kp: NDArray, T: NDArray, valid: bool) -> bool:
    """Whether the hand is within ``COVER_CHECK_M`` of an object's origin (worth a cover
    measurement: farther, it cannot be in front of the object at this view's distances)."""
    return bool(valid) and float(np.linalg.norm(kp - T[:3, 3], axis=1).min()) < COVER_CHECK_M


def _interp_poses(track: NDArray, s: float) -> NDArray:
    """``track (T, 4, 4)`` at fractional frame ``i + s`` for every frame ``i``."""
    n = len(track)
    out = np.empty_like(track)
    for i in range(n):
        j = int(np.clip(i + np.sign(s), 0, n - 1))
        a, b = Pose.from_matrix(track[i]), Pose.from_matrix(track[j])
        out[i] = a.interpolate(b, abs(s)).as_matrix()
    return out


def _interp_points(track: NDArray, s: float) -> NDArray:
    j = np.clip(np.arange(len(track)) + int(np.sign(s)), 0, len(track) - 1)
    return np.asarray(track + abs(s) * (track[j] - track))


def render_recording(
    out: Path,
    data: Path,
    motion: str = "lift_place",
    seed: int = 0,
    cup_mesh: str = "blue_cup",
    hand: str | bool = "real",
    progress: Callable[[int, int], None] | None = None,
    frames: range | None = None,
    fps: float | None = None,
) -> Truth:
    """Render ``motion`` (one of ``MOTIONS``) for ``seed`` into ``out`` from the YCB meshes
    under ``data/meshes`` (``cup_mesh`` picks the cup's scan). ``hand`` is how the hand
    looks: ``real`` (a filmed hand from ``data/hands``, warped onto the keypoints:
    ``real_hand``; its landmarks come from MediaPipe in the hands venv, cached beside
    ``out``), ``capsule`` (the rendered ``hand_body``) or ``none`` (the earlier, unoccluded
    recording; ``True``/``False`` mean capsule/none). ``frames`` renders only those (a
    preview); ``fps`` renders the same motion at another frame rate."""
    if motion not in MOTIONS:
        raise ValueError(f"unknown motion {motion!r}; valid motions: {', '.join(MOTIONS)}")
    look = {True: "capsule", False: "none"}.get(hand, hand) if isinstance(hand, bool) else hand
    if look not in HAND_LOOKS:
        raise ValueError(f"unknown hand look {hand!r}; valid: {', '.join(HAND_LOOKS)}")
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from tasks.synthetic.patterns import pattern_demo

    case = pattern_demo(MOTIONS[motion], seed, fps=fps)
    demo = case.clean
    n = demo.num_frames
    out.mkdir(parents=True, exist_ok=True)
    assets = out / "assets"
    assets.mkdir(exist_ok=True)
    paths = object_paths(case, data / "meshes", cup_mesh, seed)
    scene_xml.noise_png(assets / "table.png", seed + 1, 512, 2.0, (150, 120, 90))
    textures = paths.textures(assets, seed)
    skin_texture(assets / "skin.png", seed)
    hand_kp = np.asarray(demo.hand_keypoints, np.float64)
    body = HandBody.build(hand_kp[demo.hand_valid], assets) if look == "capsule" else None
    eye, target = paths.camera_eye_target()
    R_cam = scene_xml.look_at_cv(eye, target)
    real = _real_hand(data, out, eye, R_cam) if look == "real" else None
    parts = scene_xml.SceneParts(assets, paths.visual, textures, eye, R_cam, body)
    model = mujoco.MjModel.from_xml_string(scene_xml.mjcf(parts))
    mdata = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, HEIGHT, WIDTH)
    key_id, fill_id = model.light("key").id, model.light("fill").id
    key0, fill0 = model.light_diffuse[key_id].copy(), model.light_diffuse[fill_id].copy()
    pos0 = model.light_pos[key_id].copy()
    sub_objects = {
        s: {k: _interp_poses(v, s) for k, v in paths.poses.items()} for s in BLUR_OFFSETS
    }
    sub_hand = {s: _interp_points(hand_kp, s) for s in BLUR_OFFSETS}
    rng = np.random.default_rng((seed, 7))
    cover: dict[str, NDArray[np.float64]] = {name: np.zeros(n) for name in paths.tracked}
    for d in ("left", "right", "depth"):
        (out / d).mkdir(exist_ok=True)
    shown, hidden = mujoco.MjvOption(), mujoco.MjvOption()
    shown.geomgroup[HAND_GROUP] = 1
    hidden.geomgroup[HAND_GROUP] = 0
    geom_of = {name: model.body(name).geomadr[0] for name in paths.tracked}

    def pose_frame(s: float, i: int) -> None:
        for name, track in sub_objects[s].items():
            mid = model.body(name).mocapid[0]
            mdata.mocap_pos[mid] = track[i][:3, 3]
            mdata.mocap_quat[mid] = Pose.from_matrix(track[i]).quat_wxyz
        if body is not None:
            kp = sub_hand[s][i] if demo.hand_valid[i] else hand_kp[i] + 10.0  # out of view
            for name, pos, quat in body.mocap_poses(kp):
                mid = model.body(name).mocapid[0]
                mdata.mocap_pos[mid], mdata.mocap_quat[mid] = pos, quat
        mujoco.mj_forward(model, mdata)

    for i in frames if frames is not None else range(n):
        key, fill, offset = scene_xml.light_schedule(i / demo.fps, seed)
        model.light_diffuse[key_id], model.light_diffuse[fill_id] = key * key0, fill * fill0
        model.light_pos[key_id] = pos0 + offset
        acc = {v: np.zeros((HEIGHT, WIDTH, 3)) for v in ("left", "right")}
        drawn = real is not None and bool(demo.hand_valid[i])
        scene_depth: dict[str, NDArray[np.float32]] = {}
        if drawn:  # the scene's depth mid-exposure, for drawing the filmed hand
            pose_frame(0.0, i)
            scene_depth = {v: _depth(renderer, mdata, v, shown) for v in acc}
        covered, depth_m = None, scene_depth.get("left")
        for s in BLUR_OFFSETS:
            pose_frame(s, i)
            for view in acc:
                renderer.update_scene(mdata, camera=view, scene_option=shown)
                rgb = renderer.render()
                if drawn and real is not None:  # the filmed hand, in front of what it covers
                    rgb, cov, dep = real.draw(view, i, rgb, scene_depth[view], sub_hand[s][i], key)
                    if s == 0.0 and view == "left":
                        covered, depth_m = cov, dep
                acc[view] += rgb
        for view, img in acc.items():
            noisy = img / len(BLUR_OFFSETS) + rng.normal(0.0, SENSOR_NOISE, img.shape)
            rgb = np.clip(np.round(noisy), 0, 255).astype(np.uint8)
            cv2.imwrite(str(out / view / f"{i:04d}.png"), rgb[:, :, ::-1])
        pose_frame(0.0, i)
        if depth_m is None:
            depth_m = _depth(renderer, mdata, "left", shown)
        depth_mm = np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(out / "depth" / f"{i:04d}.png"), depth_mm)
        near = [n for n in geom_of if _hand_near(hand_kp[i], paths.poses[n][i], demo.hand_valid[i])]
        if covered is not None and near:  # the filmed hand's share of each silhouette
            renderer.enable_segmentation_rendering()
            renderer.update_scene(mdata, camera="left", scene_option=hidden)
            whole = renderer.render()[:, :, 0]
            renderer.disable_segmentation_rendering()
            for name in near:
                mine = whole == geom_of[name]
                cover[name][i] = (mine & covered).sum() / mine.sum() if mine.any() else 0.0
        elif body is not None and near:  # the share of each silhouette the hand covers
            renderer.enable_segmentation_rendering()
            renderer.update_scene(mdata, camera="left", scene_option=shown)
            seen = renderer.render()[:, :, 0]
            renderer.update_scene(mdata, camera="left", scene_option=hidden)
            whole = renderer.render()[:, :, 0]
            renderer.disable_segmentation_rendering()
            for name in near:
                total = int((whole == geom_of[name]).sum())
                cover[name][i] = 1.0 - (seen == geom_of[name]).sum() / total if total else 0.0
        if progress is not None:
            progress(i + 1, n)
    renderer.close()
    return _write_truth(out, case, paths, eye, R_cam, hand_kp, demo.hand_valid, cover, seed)


def _depth(renderer: Any, mdata: Any, view: str, option: Any) -> NDArray[np.float32]:
    """The view's depth map in metres (as posed now)."""
    renderer.enable_depth_rendering()
    renderer.update_scene(mdata, camera=view, scene_option=option)
    depth = np.asarray(renderer.render(), np.float32)
    renderer.disable_depth_rendering()
    return depth


def _real_hand(data: Path, out: Path, eye: NDArray, R_cam: NDArray) -> Any:
    from demobridge.recording.real_hand import RealHand, load_atlas

    video = data / HAND_VIDEO
    if not video.is_file():
        raise FileNotFoundError(f"the real hand look needs the hand video {video}")
    atlas = load_atlas(video, cache=out.parent / "hand_atlas_landmarks.npz")
    T_world_cam = Pose.from_matrix(np.block([[R_cam, eye[:, None]], [np.zeros((1, 3)), 1.0]]))
    return RealHand(atlas, _intrinsics(), T_world_cam.inverse(), BASELINE_M)


def _intrinsics() -> NDArray[np.float64]:
    fy = (HEIGHT / 2) / np.tan(np.radians(FOVY_DEG / 2))
    return np.array([[fy, 0.0, WIDTH / 2], [0.0, fy, HEIGHT / 2], [0.0, 0.0, 1.0]])


def _write_truth(
    out: Path,
    case,
    paths,
    eye: NDArray,
    R_cam: NDArray,
    hand_kp: NDArray,
    hand_valid: NDArray,
    cover: dict[str, NDArray[np.float64]],
    seed: int,
) -> Truth:
    K = _intrinsics()
    fy = float(K[1, 1])
    calib = StereoCalibration(
        K,
        np.zeros(5),
        K.copy(),
        np.zeros(5),
        np.eye(3),
        np.array([-BASELINE_M, 0.0, 0.0]),
        (WIDTH, HEIGHT),
    )
    save_calibration(calib, out / "calib.yaml")
    (out / "intrinsics.yaml").write_text(
        f"fx: {fy}\nfy: {fy}\ncx: {WIDTH / 2}\ncy: {HEIGHT / 2}\n"
        f"width: {WIDTH}\nheight: {HEIGHT}\ndepth_scale_m: 0.001\n"
    )
    T_world_cam = Pose.from_matrix(np.block([[R_cam, eye[:, None]], [np.zeros((1, 3)), 1.0]]))
    T_cam_world = T_world_cam.inverse()
    write_landmarks(out, K, T_cam_world, hand_kp, hand_valid, seed)
    _write_prompts(out, paths, K, T_cam_world)
    holds = [(h.object_name, h.grasp_frame, h.release_frame) for h in case.holds]
    tracked = {k: paths.poses[k] for k in paths.tracked}
    meshes = {k: (paths.visual[k], paths.collision[k]) for k in paths.tracked}
    arrays: dict[str, Any] = {
        **tracked,
        "T_world_cam": T_world_cam.as_matrix(),
        "holds": json.dumps(holds),
        "hand_keypoints": hand_kp,
        "hand_visible": hand_valid,
        "fps": case.fps,
        "meshes": json.dumps({k: [str(a), str(b)] for k, (a, b) in meshes.items()}),
        **{f"cover_{k}": v for k, v in cover.items()},
    }
    np.savez(out / "truth.npz", **arrays)
    return Truth(tracked, T_world_cam, 0.0, holds, meshes, hand_kp, hand_valid, cover, case.fps)


def write_landmarks(
    out: Path, K: NDArray, T_cam_world: Pose, hand_kp: NDArray, hand_valid: NDArray, seed: int
) -> None:
    """``hand_landmarks_2d.npz``: the true keypoints in both views with ``PIXEL_NOISE_PX``
    noise. A view has the hand, as a detector would report it, when at least ``MIN_INSIDE``
    of the 21 keypoints are inside the image (MediaPipe places the rest beyond the border);
    it reports all 21, wherever they fall."""
    kp_cam = T_cam_world.transform_points(hand_kp.reshape(-1, 3)).reshape(hand_kp.shape)
    rng = np.random.default_rng(seed + 1)
    landmarks: dict[str, NDArray] = {}
    for view, shift in (("left", 0.0), ("right", -BASELINE_M)):
        uv = _project(K, shift, kp_cam) + rng.normal(0.0, PIXEL_NOISE_PX, hand_kp.shape[:2] + (2,))
        inside = ((uv >= 0) & (uv < [WIDTH, HEIGHT])).all(axis=2)
        ok = hand_valid & (inside.sum(axis=1) >= MIN_INSIDE)
        uv[~ok] = np.nan
        landmarks[view], landmarks[f"{view}_valid"] = uv, ok
    np.savez(out / "hand_landmarks_2d.npz", allow_pickle=False, **landmarks)


def _write_prompts(out: Path, paths, K: NDArray, T_cam_world: Pose) -> None:
    from demobridge_env.scene.meshes import load_mesh

    objects = {}
    for name in paths.tracked:
        T = paths.poses[name][0]
        v = np.asarray(load_mesh(paths.visual[name]).vertices) @ T[:3, :3].T + T[:3, 3]
        uv = _project(K, 0.0, T_cam_world.transform_points(v))
        lo, hi = uv.min(axis=0) - 8, uv.max(axis=0) + 8
        objects[name] = {"box": [int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])]}
    (out / "prompts.json").write_text(json.dumps({"frame": 0, "objects": objects}))


def read_truth(out: Path) -> Truth:
    """The ground truth of a recording rendered into ``out`` earlier."""
    with np.load(out / "truth.npz") as f:
        meshes = {k: (Path(a), Path(b)) for k, (a, b) in json.loads(str(f["meshes"])).items()}
        holds = [tuple(h) for h in json.loads(str(f["holds"]))]
        return Truth(
            {k: f[k] for k in meshes},
            Pose.from_matrix(f["T_world_cam"]),
            0.0,
            holds,
            meshes,
            f["hand_keypoints"],
            f["hand_visible"],
            {k: f[f"cover_{k}"] for k in meshes},
            float(f["fps"]),
        )
