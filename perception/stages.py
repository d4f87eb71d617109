"""The stage bodies of ``perception.pipeline``: each computes its outputs or loads them from
the stage cache when its key matches."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from perception.depth import backproject, depth_from_disparity, make_depth_backend
from perception.geometry.fit import fit_on_table
from perception.geometry.icp import ObjectModel
from perception.geometry.reconstruct import reconstruct
from perception.masks import make_mask_backend
from perception.table import fit_table_plane, world_from_table
from perception.visibility import VIOLATION_SLACK, FrameView, visibility

if TYPE_CHECKING:
    from perception.hands.tracker import Detections
    from perception.request import Run
    from perception.rgbd import RGBDRecording

Model = tuple[ObjectModel, trimesh.Trimesh, Path | None]  # model, mesh, written mesh file


def depth_stage(
    run: Run,
    key: str,
    left: Sequence[NDArray[np.uint8]],
    right: Sequence[NDArray[np.uint8]],
    focal_px: float,
    baseline_m: float,
) -> NDArray[np.float16]:
    """Depth (T, H, W) m, float16, NaN where unknown."""
    cfg = run.request.config.depth
    if run.cache.hit("depth", key) is not None:
        return np.load(run.cache.path("depth", "npy"), mmap_mode="r")
    backend = make_depth_backend(cfg)
    tick = run.progress("depth", len(left))
    out = np.empty((len(left), *left[0].shape[:2]), np.float16)
    for i, (a, b) in enumerate(zip(left, right, strict=True)):
        disp = backend.disparity(a, b)
        out[i] = depth_from_disparity(disp, focal_px, baseline_m, cfg.min_depth_m, cfg.max_depth_m)
        tick()
    return _store_depth(run, key, out)


def _store_depth(run: Run, key: str, depth: NDArray[np.float16]) -> NDArray[np.float16]:
    path = run.cache.path("depth", "npy")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, depth)
    run.cache.store("depth", key, {}, ["npy"])
    return depth


def rgbd_depth_stage(run: Run, key: str, recording: RGBDRecording) -> NDArray[np.float16]:
    """The RGB-D depth stream as depth (T, H, W) m, float16, NaN where unknown."""
    cfg = run.request.config.depth
    if run.cache.hit("depth", key) is not None:
        return np.load(run.cache.path("depth", "npy"), mmap_mode="r")
    tick = run.progress("depth", recording.num_frames)
    w, h = recording.size
    out = np.empty((recording.num_frames, h, w), np.float16)
    for i, frame in enumerate(recording.depth_frames(cfg.min_depth_m, cfg.max_depth_m)):
        out[i] = frame
        tick()
    return _store_depth(run, key, out)


def table_stage(
    run: Run, key: str, depth: NDArray[np.float16], K: NDArray[np.float64]
) -> tuple[Pose, float, float]:
    """``T_world_cam``, the camera's height above the table (m) and the plane's inlier share."""
    hit = run.cache.hit("table", key)
    if hit is not None:
        return Pose.from_array(hit["T_world_cam"]), hit["height_m"], hit["inliers"]
    plane = fit_table_plane(backproject(np.asarray(depth, np.float32), K), run.request.config.table)
    T = world_from_table(plane, K)
    record = {
        "T_world_cam": T.as_array().tolist(),
        "height_m": plane.offset,
        "inliers": plane.inlier_fraction,
    }
    run.cache.store("table", key, record, [])
    return T, plane.offset, plane.inlier_fraction


def _above_table_image(
    depth: NDArray[np.float32], K: NDArray[np.float64], T_world_cam: Pose, inlier_m: float
) -> NDArray[np.bool_]:
    ok = np.isfinite(depth)
    pts = backproject(depth, K)
    z = T_world_cam.transform_points(pts)[:, 2]
    above = np.zeros(depth.shape, bool)
    above[ok] = z > inlier_m
    return above


def masks_stage(
    run: Run,
    key: str,
    image: NDArray[np.uint8],
    depth: NDArray[np.float16],
    K: NDArray[np.float64],
    T_world_cam: Pose,
) -> dict[str, NDArray[np.bool_]]:
    names = [p.name for p in run.request.prompts]
    if run.cache.hit("masks", key) is not None:
        with np.load(run.cache.path("masks", "npz")) as data:
            return {n: data[n] for n in names}
    d = np.asarray(depth, np.float32)
    above = _above_table_image(d, K, T_world_cam, 2 * run.request.config.table.inlier_m)
    backend = make_mask_backend(run.request.config.masks)
    masks = {p.name: backend.mask(image, d, above, p) for p in run.request.prompts}
    path = run.cache.path("masks", "npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, allow_pickle=False, **masks)
    run.cache.store("masks", key, {}, ["npz"])
    return masks


def start_hand_detection(
    run: Run,
    key: str,
    left: Sequence[NDArray[np.uint8]],
    right: Sequence[NDArray[np.uint8]] | None,
    pool: Executor,
) -> Future[Detections] | None:
    """The hand detector's 2D landmarks, computing in ``pool`` (the detector runs in its own
    process, so this overlaps the depth stage); None when the hands stage is cached."""
    if run.cache.hit("hands", key) is not None:
        return None
    from perception.hands.tracker import detect_hands

    cfg = run.request.config.hands
    return pool.submit(detect_hands, left, right, cfg.backend, cfg.options)


def hands_stage(
    run: Run,
    key: str,
    left: Sequence[NDArray[np.uint8]],
    right: Sequence[NDArray[np.uint8]] | None,
    projections: tuple[NDArray[np.float64], NDArray[np.float64] | None],
    depth: NDArray[np.float16],
    detections: Detections | None = None,
) -> dict[str, Any]:
    """The hand in both rectified views (``right`` None: the colour view only, lifted with
    the depth map); ``detections`` from ``start_hand_detection`` when it ran."""
    names = ("keypoints_cam", "valid", "left_2d", "right_2d", "left_detected", "right_detected",
             "confidence")  # fmt: skip
    if run.cache.hit("hands", key) is not None:
        with np.load(run.cache.path("hands", "npz")) as data:
            return {n: data[n] for n in names}
    from perception.hands import track_hands

    cfg = run.request.config.hands
    tracks = track_hands(
        left,
        right,
        *projections,
        depth_at=lambda i: np.asarray(depth[i], np.float32),
        backend=cfg.backend,
        options=cfg.options,
        detections=detections,
    )
    out = {
        "keypoints_cam": tracks.keypoints_cam,
        "valid": tracks.valid,
        "left_2d": tracks.landmarks_2d["left"],
        "right_2d": tracks.landmarks_2d["right"],
        "left_detected": tracks.detected["left"],
        "right_detected": tracks.detected["right"],
        "confidence": tracks.confidence,
    }
    path = run.cache.path("hands", "npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, allow_pickle=False, **out)
    run.cache.store("hands", key, {}, ["npz"])
    return out


def geometry_stage(
    run: Run,
    key: str,
    meshes: dict[str, trimesh.Trimesh],
    masks: dict[str, NDArray[np.bool_]],
    depth: NDArray[np.float16],
    K: NDArray[np.float64],
    T_world_cam: Pose,
) -> tuple[dict[str, Model], dict[str, NDArray[np.float64]], dict[str, dict[str, Any]]]:
    """A model per object, its first pose ``T_world_object`` and a record of how it was made."""
    cfg = run.request.config.geometry
    hit = run.cache.hit("geometry", key)
    models: dict[str, Model] = {}
    first: dict[str, NDArray[np.float64]] = {}
    info: dict[str, dict[str, Any]] = {}
    mesh_dir = run.request.out / "meshes"
    d = np.asarray(depth, np.float32)
    for name, mask in masks.items():
        written: Path | None = None
        if cfg.backend == "reconstruct":
            written = mesh_dir / f"{name}.obj"
        if hit is not None:
            mesh = _load_mesh(written) if written else meshes[name]
            first[name] = np.asarray(hit["objects"][name]["T_world_object"])
            info[name] = hit["objects"][name]
        else:
            pts = T_world_cam.transform_points(backproject(d, K, mask))
            if cfg.backend == "reconstruct":
                rec = reconstruct(pts, name, cfg.round_ratio)
                mesh, first[name] = rec.mesh, rec.T_world_object
                mesh_dir.mkdir(parents=True, exist_ok=True)
                mesh.export(written)
                info[name] = {"rule": rec.rule, "fitness": 1.0, "residual_m": 0.0}
            else:
                mesh = meshes[name]
                model = ObjectModel.from_mesh(mesh, cfg.model_points)
                view = FrameView(d, K, T_world_cam.inverse().as_matrix())
                fit = fit_on_table(model, pts, cfg, name, penalty=_free_space(model, view))
                first[name] = fit.T_world_object
                info[name] = {"fitness": fit.fitness, "residual_m": fit.residual_m}
            info[name]["T_world_object"] = first[name].tolist()
        models[name] = (ObjectModel.from_mesh(mesh, cfg.model_points), mesh, written)
    if hit is None:
        files: list[str] = []
        run.cache.store("geometry", key, {"objects": info}, files)
    return models, first, info


def _free_space(model: ObjectModel, view: FrameView) -> Callable[[NDArray[np.float64]], float]:
    """The free-space violation beyond its slack, as ``perception.tracking`` weighs it."""

    def penalty(T: NDArray[np.float64]) -> float:
        return max(0.0, visibility(model, T, view).violation - VIOLATION_SLACK)

    return penalty


def _load_mesh(path: Path) -> trimesh.Trimesh:
    from demobridge_env.scene.meshes import load_mesh

    return load_mesh(path)


def write_json(path: Path, data: dict[str, Any]) -> None:
    from perception.cache import write_atomic

    write_atomic(path, json.dumps(data, indent=2, allow_nan=False).encode())
