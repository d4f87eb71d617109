"""``perceive``: a stereo or RGB-D recording to ``scene.yaml``, ``demo.npz``,
``perception.json`` and ``overlay.mp4`` in one folder, stage by stage, each stage cached in
``DIR/cache``.

Stages: rectify (stereo) or read (RGB-D colour, undistorted) → depth (every frame: SGBM, or
the depth stream in metres) → table (reference frame) → masks (reference frame) → hands
(every frame) → geometry (a model and first pose per object) → objects (tracking) → outputs.
The sensing backends are ``perception.sensors``. Every input is checked before the first
stage runs; outputs are written to temporary files and renamed, so a failed run leaves no
half-written result. The frames are held in memory (about 1.8 MB per 640x480 stereo pair).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo_io import save_demo
from demobridge_env.pose import Pose
from demobridge_env.scene.spec import ObjectSpec, PartSpec
from perception import stages
from perception.cache import StageCache, make_key
from perception.errors import PromptError
from perception.geometry.library import load_library_mesh, mass_from_volume
from perception.masks import check_prompts
from perception.objects_stage import FrameSource, track_all
from perception.outputs import SceneParts, build_demo, table_extent, write_scene
from perception.overlay import draw_frame, write_video
from perception.request import PerceiveRequest, Progress, Run
from perception.sensors import open_sensor, source_name
from perception.skin import fit_skin_model
from perception.tracking import ObjectTrack

QA_FORMAT_VERSION = 1


def _no_progress(stage: str, total: int) -> Callable[[], None]:
    return lambda: None


def _check(request: PerceiveRequest, size: tuple[int, int], num_frames: int) -> None:
    check_prompts(request.prompts, size)
    if not 0 <= request.reference_frame < num_frames:
        raise PromptError(
            f"the reference frame {request.reference_frame} is not in the recording "
            f"(frames 0..{num_frames - 1})"
        )
    if request.config.geometry.backend == "library":
        missing = [p.name for p in request.prompts if p.name not in request.meshes]
        if missing:
            raise PromptError(
                "geometry backend 'library' needs a mesh per object: give --object NAME=MESH "
                f"for {', '.join(missing)} (or set geometry.backend: reconstruct)"
            )
    unknown = sorted(set(request.meshes) - {p.name for p in request.prompts})
    if unknown:
        raise PromptError(f"--object given for {', '.join(unknown)}, which has no prompt")


def perceive(request: PerceiveRequest, progress: Progress = _no_progress) -> dict[str, Any]:
    """Run every stage; returns the QA report (also written as ``perception.json``)."""
    cfg = request.config
    sensor = open_sensor(request)
    recording = sensor.recording
    _check(request, recording.size, recording.num_frames)
    meshes = {
        name: load_library_mesh(path, name, cfg.geometry.max_mesh_extent_m)
        for name, (path, _) in request.meshes.items()
    }
    run = Run(request, StageCache(request.out / "cache", request.use_cache), progress)
    K, ref = sensor.K, request.reference_frame
    base_key = sensor.base_key(request.fps)

    with run.stage(sensor.frames_stage):
        left, right = sensor.read(run)
    depth_key = make_key(base_key, cfg.depth)
    hands_key = make_key(depth_key, cfg.hands, "refined-v2")
    with ThreadPoolExecutor(1) as pool:  # the hand detector works beside the depth stage
        detecting = stages.start_hand_detection(run, hands_key, left, right, pool)
        with run.stage("depth"):
            depth = sensor.depth(run, depth_key, left, right)
        with run.stage("hands"):
            detections = detecting.result() if detecting is not None else None
            hands = stages.hands_stage(
                run, hands_key, left, right, sensor.projections, depth, detections
            )
    table_key = make_key(depth_key, cfg.table, ref)
    with run.stage("table"):
        T_world_cam, height_m, _ = stages.table_stage(run, table_key, depth[ref], K)
    masks_key = make_key(table_key, cfg.masks, [p.__dict__ for p in request.prompts])
    with run.stage("masks"):
        masks = stages.masks_stage(run, masks_key, left[ref], depth[ref], K, T_world_cam)
    kp_cam = np.asarray(hands["keypoints_cam"], np.float64)
    hand_world = T_world_cam.transform_points(np.nan_to_num(kp_cam).reshape(-1, 3))
    hand_world = hand_world.reshape(kp_cam.shape)
    hand_world[~hands["valid"]] = np.nan
    mesh_paths = {n: [str(p) for p in v if p] for n, v in request.meshes.items()}
    geo_key = make_key(masks_key, cfg.geometry, mesh_paths)
    with run.stage("geometry"):
        models, first, info = stages.geometry_stage(
            run, geo_key, meshes, masks, depth[ref], K, T_world_cam
        )
    with run.stage("objects"):
        use_silhouette = cfg.tracking.hand_silhouette
        source = FrameSource(depth, K, T_world_cam, hands, use_silhouette, images=left)
        if use_silhouette and cfg.tracking.hand_colour:  # before the first frame is asked for
            source.skin = fit_skin_model(left, source.landmarks, masks, ref)
        tracks = track_all(
            {n: m[0] for n, m in models.items()}, first, source, hand_world, cfg.tracking,
            2 * cfg.table.inlier_m, ref, recording.fps, progress,
        )  # fmt: skip
    with run.stage("outputs"):
        objects = _object_specs(request, models, tracks, first)
        camera = sensor.camera(T_world_cam)
        seen = np.vstack([t.T_world_object[t.valid, :3, 3] for t in tracks.values()])
        size, centre = table_extent(cfg.table.size_xy_m, seen)
        parts = SceneParts(
            name=f"perceived_{Path(source_name(request)).stem}"[:60].replace(" ", "_"),
            table_size_xy_m=size,
            objects=objects,
            robot_base=request.robot_base,
            table_center_xy_m=centre,
        )
        request.out.mkdir(parents=True, exist_ok=True)
        demo = build_demo(
            recording.fps,
            kp_cam,
            np.asarray(hands["valid"], bool),
            {n: t.T_world_object for n, t in tracks.items()},
            {n: t.valid for n, t in tracks.items()},
            T_world_cam,
            f"perceive:{source_name(request)}",
        )
        write_scene(parts, camera, request.out / "scene.yaml")
        save_demo(demo, request.out / "demo.npz")
        if request.overlay:
            _overlay(request, left, hands, models, tracks, T_world_cam, K, recording.fps)
    finite = np.isfinite(np.asarray(depth[:: max(1, len(depth) // 30)], np.float32))
    report = {
        "format_version": QA_FORMAT_VERSION,
        "frames": recording.num_frames,
        "sensor": sensor.kind,
        "depth_density": float(finite.mean()),
        "camera_height_m": float(height_m),
        "hand_detection_rate": {
            "left": float(np.mean(hands["left_detected"])),
            "right": float(np.mean(hands["right_detected"])),
        },
        "hand_valid_rate": float(np.mean(hands["valid"])),
        "hand_colour_model": source.skin.summary() if source.skin is not None else None,
        "hand_landmark_confidence": [round(float(c), 2) for c in np.mean(hands["confidence"], 0)],
        "objects": {
            n: {
                "fitness_median": float(np.median(t.fitness[t.valid])) if t.valid.any() else 0.0,
                "lost_spans": t.lost_spans(),
                "bridged_spans": t.bridged_spans(),
                "valid_rate": float(t.valid.mean()),
                "first_fit": {k: v for k, v in info[n].items() if k != "T_world_object"},
            }
            for n, t in tracks.items()
        },
        "notes": _notes(tracks, recording.fps, cfg.tracking.bridge_s),
        "times_s": run.times,
    }
    stages.write_json(request.out / "perception.json", report)
    return report


def _notes(tracks: dict[str, ObjectTrack], fps: float, bridge_s: float) -> list[str]:
    """A line per span an object was lost for longer than tracking can bridge."""
    notes = []
    for name, track in tracks.items():
        for a, b in track.lost_spans():
            if (b - a + 1) / fps > bridge_s:
                notes.append(
                    f"{name}: not tracked over frames {a}-{b} ({(b - a + 1) / fps:.1f} s, longer "
                    f"than tracking.bridge_s = {bridge_s} s); those frames are invalid"
                )
    return notes


def _scene_pose(track: ObjectTrack, reference: int, first: NDArray[np.float64]) -> NDArray:
    """The object's pose for the scene: tracked at the reference frame, or else at the valid
    frame nearest it (the demo starts there too: a first fit the tracker could not hold is
    not where the object stands), or else, never tracked, its first fit."""
    valid = np.flatnonzero(track.valid)
    if not len(valid):
        return first
    return np.asarray(track.T_world_object[valid[np.argmin(np.abs(valid - reference))]])


def _object_specs(
    request: PerceiveRequest,
    models: dict[str, stages.Model],
    tracks: dict[str, ObjectTrack],
    first: dict[str, NDArray[np.float64]],
) -> tuple[ObjectSpec, ...]:
    density = request.config.geometry.density_kg_m3
    out = []
    for name, (_, mesh, written) in models.items():
        visual, collision = request.meshes.get(name, (written, None))
        if visual is None:
            raise PromptError(f"{name}: no mesh")
        T = _scene_pose(tracks[name], request.reference_frame, first[name])
        part = PartSpec(
            kind="mesh",
            mesh=Path(visual).resolve(),
            collision_mesh=Path(collision).resolve() if collision else None,
        )
        pose = Pose.from_matrix(T)
        low = float((mesh.vertices @ pose.rotation_matrix().T)[:, 2].min() + pose.position[2])
        if low < 0.0:  # rest on the table top exactly: the scene check allows 1 mm
            pose = Pose(pose.position - [0.0, 0.0, low], pose.quat_wxyz)
        out.append(
            ObjectSpec(
                name=name,
                parts=(part,),
                T_world_object=pose,
                mass_kg=mass_from_volume(mesh, density),
            )
        )
    return tuple(out)


def _overlay(
    request: PerceiveRequest,
    left: list[NDArray[np.uint8]],
    hands: dict[str, Any],
    models: dict[str, stages.Model],
    tracks: dict[str, ObjectTrack],
    T_world_cam: Pose,
    K: NDArray[np.float64],
    fps: float,
) -> None:
    T_cam_world = T_world_cam.inverse().as_matrix()
    samples = {n: m[0].points[:: max(1, len(m[0].points) // 800)] for n, m in models.items()}

    def frames() -> Iterator[NDArray[np.uint8]]:
        for i, frame in enumerate(left):
            objs = [
                (samples[n], T_cam_world @ t.T_world_object[i], bool(t.valid[i]))
                for n, t in tracks.items()
            ]
            lm = hands["left_2d"][i] if hands["left_detected"][i] else None
            yield draw_frame(frame, K, lm, objs)

    write_video(frames(), request.out / "overlay.mp4", fps)
