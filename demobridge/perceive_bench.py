"""The end-to-end perception benchmark on rendered recordings with a hand in the way.

``python -m demobridge.perceive_bench [--data ../shared/data] [--work DIR] [--motions ...]
[--seed S] [--cup-mesh blue_cup|yellow_cup] [--hands synthetic|mediapipe]
[--hand-look real|capsule|none]`` renders
each motion (``demobridge.recording``: lift and place, a pour past 90 degrees, a release and
regrasp; kept in ``DIR/<motion>-s<seed>/recording`` and re-used when present), runs
``perceive`` on it, then ``retarget --scene --demo --place-robot auto``, and prints JSON per
motion: object ADD / ADD-S while the hand is within 5 cm and when nothing touches the object,
valid rates and the longest lost span, the hand's valid rate and 3D keypoint errors, the
table height error, the grasp and release frame errors of the detected holds, the furthest
stage the rollout reached, and ``perceive``'s wall time against the recording's duration.

``--hands synthetic`` feeds the true 2D hand keypoints (1 px noise) to isolate object tracking
from hand detection; ``--hands mediapipe`` runs MediaPipe on the rendered hand.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np

from demobridge.recording.score import hand_scores, object_scores
from demobridge_env.demo_io import load_demo
from demobridge_env.pose import Pose
from demobridge_env.scene.meshes import load_mesh


def _perceive(
    rec: Path, perc: Path, truth: Any, hands: str, extra: list[str]
) -> tuple[dict, float]:
    cmd = [
        sys.executable,
        "-m",
        "demobridge",
        "perceive",
        "--left",
        str(rec / "left"),
        "--right",
        str(rec / "right"),
        "--calib",
        str(rec / "calib.yaml"),
        "--prompts",
        str(rec / "prompts.json"),
        "--hands-backend",
        hands,
        "--out",
        str(perc),
        "--json",
        "--no-cache",
        "--fps",
        str(truth.fps),
        *extra,
    ]
    if hands == "synthetic":
        cmd += ["--hands-option", f"landmarks_file={rec / 'hand_landmarks_2d.npz'}"]
    for name, (visual, collision) in truth.meshes.items():
        cmd += ["--object", f"{name}={visual},{collision}"]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"perceive failed: {done.stderr[-2000:]}")
    return json.loads(done.stdout), time.perf_counter() - start


def _retarget(perc: Path, run_dir: Path) -> dict[str, Any]:
    cmd = [
        sys.executable,
        "-m",
        "demobridge",
        "retarget",
        "--scene",
        str(perc / "scene.yaml"),
        "--demo",
        str(perc / "demo.npz"),
        "--out",
        str(run_dir),
        "--json",
        "--no-video",
        "--place-robot",
        "auto",
    ]
    rt = subprocess.run(cmd, capture_output=True, text=True, check=False)
    summary = json.loads(rt.stdout) if rt.stdout.strip().startswith("{") else {}
    if not summary:
        summary = {"failure": rt.stderr[-500:]}
    return summary


def load_truth(rec: Path, data: Path, motion: str, seed: int, cup_mesh: str, hand: str) -> Any:
    from demobridge.recording import render_recording
    from demobridge.recording.render import read_truth

    if (rec / "truth.npz").is_file():
        return read_truth(rec)
    return render_recording(rec, data, motion, seed, cup_mesh=cup_mesh, hand=hand)


def score(rec: Path, perc: Path, truth: Any, qa: dict[str, Any]) -> dict[str, Any]:
    """The scores of the perceived demo in ``perc`` against the recording ``rec``."""
    demo = load_demo(perc / "demo.npz")
    T_cw_est = demo.T_world_camera.inverse().as_matrix()
    T_cw_true = truth.T_world_cam.inverse().as_matrix()
    kp_true = np.einsum("ij,tkj->tki", T_cw_true[:3, :3], truth.hand_keypoints) + T_cw_true[:3, 3]
    objects = {}
    for name, (visual, _) in truth.meshes.items():
        verts = np.asarray(load_mesh(visual).vertices)
        est = np.stack([T_cw_est @ Pose.from_array(p).as_matrix() for p in demo.object_poses[name]])
        true = np.einsum("ij,tjk->tik", T_cw_true, truth.T_world_object[name])
        hand_cam = np.where(truth.hand_visible[:, None, None], kp_true, np.nan)
        objects[name] = object_scores(
            verts, est, true, demo.object_valid[name], hand_cam, truth.hand_cover[name], truth.fps
        )
        objects[name]["lost_spans"] = qa["objects"][name]["lost_spans"]
    kp_est = np.einsum("ij,tkj->tki", T_cw_est[:3, :3], demo.hand_keypoints) + T_cw_est[:3, 3]
    result: dict[str, Any] = {
        "frames": qa["frames"],
        "duration_s": round(qa["frames"] / truth.fps, 2),
        "perceive_times_s": qa["times_s"],
        "table_height_error_mm": round(
            1e3 * abs(qa["camera_height_m"] - float(truth.T_world_cam.position[2])), 1
        ),
        "depth_density": round(qa["depth_density"], 3),
        "objects": objects,
        "hand": hand_scores(kp_est, demo.hand_valid, kp_true, _in_view(rec)),
        "notes": qa.get("notes", []),
    }
    return result


def run_motion(
    data: Path,
    work: Path,
    motion: str,
    seed: int = 0,
    cup_mesh: str = "blue_cup",
    hands: str = "synthetic",
    hand: str = "real",
    retarget: bool = True,
    extra: list[str] | None = None,
) -> dict[str, Any]:
    """Render (or re-use), perceive, score and retarget one motion; ``hand`` is the hand's
    look (``real``, ``capsule`` or ``none``: ``demobridge.recording.render_recording``)."""
    base = work / f"{motion}-s{seed}-{cup_mesh}{'' if hand == 'real' else '-' + hand}"
    rec, perc = base / "recording", base / f"perceived-{hands}"
    truth = load_truth(rec, data, motion, seed, cup_mesh, hand)
    qa, perceive_s = _perceive(rec, perc, truth, hands, extra or [])
    result = score(rec, perc, truth, qa)
    result.update(motion=motion, seed=seed, cup_mesh=cup_mesh, hands_backend=hands, hand_look=hand)
    result["perceive_wall_s"] = round(perceive_s, 1)
    result["perceive_per_duration"] = round(perceive_s * truth.fps / qa["frames"], 2)
    if retarget:
        summary = _retarget(perc, base / f"run-{hands}")
        result["events"] = _events(truth.holds, summary.get("holds", []))
        result["retarget_stage"] = summary.get("stage")
        result["retarget_success"] = bool(summary.get("success"))
        result["retarget_failure"] = None if summary.get("success") else summary.get("failure")
    return result


def _in_view(rec: Path) -> np.ndarray:
    """Frames where a detector could report the hand: the true landmarks are in one view."""
    with np.load(rec / "hand_landmarks_2d.npz") as f:
        return np.asarray(f["left_valid"] | f["right_valid"])


def _events(truth: list[tuple[str, int, int]], found: list[dict[str, Any]]) -> list[dict]:
    events, used = [], set()
    for obj, grasp, release in truth:
        cands = [
            (abs(h["grasp_frame"] - grasp), k)
            for k, h in enumerate(found)
            if h["object"] == obj and k not in used
        ]
        if not cands:
            events.append({"object": obj, "detected": False})
            continue
        k = min(cands)[1]
        used.add(k)
        events.append(
            {
                "object": obj,
                "grasp_error_frames": found[k]["grasp_frame"] - grasp,
                "release_error_frames": found[k]["release_frame"] - release,
            }
        )
    return events


def main(argv: list[str] | None = None) -> int:
    from demobridge.recording import MOTIONS
    from demobridge.recording.render import HAND_LOOKS

    parser = argparse.ArgumentParser(prog="python -m demobridge.perceive_bench")
    parser.add_argument("--data", default="../shared/data")
    parser.add_argument("--work", default="runs/perceive_bench")
    parser.add_argument("--motions", nargs="+", default=list(MOTIONS), choices=list(MOTIONS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cup-mesh", default="blue_cup", choices=["blue_cup", "yellow_cup"])
    parser.add_argument("--hands", default="synthetic", choices=["synthetic", "mediapipe"])
    parser.add_argument(
        "--hand-look", default="real", choices=list(HAND_LOOKS),
        help="the hand in the recording: a filmed hand warped onto the keypoints (real), the "
        "rendered capsule hand (capsule), or none",
    )  # fmt: skip
    parser.add_argument("--no-retarget", action="store_true")
    args = parser.parse_args(argv)
    results = []
    for motion in args.motions:
        hand, retarget = args.hand_look, not args.no_retarget
        results.append(
            run_motion(
                Path(args.data),
                Path(args.work),
                motion,
                args.seed,
                args.cup_mesh,
                args.hands,
                hand,
                retarget,
            )
        )
    print(json.dumps(results, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
