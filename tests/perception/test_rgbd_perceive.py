"""``perceive`` on an RGB-D recording end to end: a rendered lift-and-place with the hand in
front of the mug, scored against the truth (in the camera frame, as ``perceive_bench`` does)."""

import json
from pathlib import Path

import numpy as np
import pytest

from demobridge.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("hand_recording")]


def test_rgbd_perceive_tracks_the_mug_within_a_centimetre(
    hand_recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from demobridge.recording.render import read_truth
    from demobridge.recording.score import add_mm
    from demobridge_env.demo_io import load_demo
    from demobridge_env.pose import Pose
    from demobridge_env.scene.meshes import load_mesh

    (rec,) = hand_recording.glob("*/recording")
    out = tmp_path / "perceived"
    truth = read_truth(rec)
    objects = [f"{n}={v},{c}" for n, (v, c) in truth.meshes.items()]
    code = main(
        ["perceive", "--rgb", str(rec / "left"), "--depth", str(rec / "depth"),
         "--intrinsics", str(rec / "intrinsics.yaml"), "--prompts", str(rec / "prompts.json"),
         "--hands-backend", "synthetic",
         "--hands-option", f"landmarks_file={rec / 'hand_landmarks_2d.npz'}",
         *[a for o in objects for a in ("--object", o)],
         "--fps", str(truth.fps), "--out", str(out), "--json"]
    )  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["sensor"] == "rgbd" and "read" in report["times_s"]
    assert report["hand_detection_rate"]["right"] == 0.0
    for name in ("scene.yaml", "demo.npz", "perception.json", "overlay.mp4"):
        assert (out / name).is_file()

    demo = load_demo(out / "demo.npz")
    T_cw_est = demo.T_world_camera.inverse().as_matrix()
    T_cw_true = truth.T_world_cam.inverse().as_matrix()
    visual, _ = truth.meshes["mug"]
    est = np.stack([T_cw_est @ Pose.from_array(p).as_matrix() for p in demo.object_poses["mug"]])
    true = np.einsum("ij,tjk->tik", T_cw_true, truth.T_world_object["mug"])
    valid = np.asarray(demo.object_valid["mug"], bool)
    add = add_mm(np.asarray(load_mesh(visual).vertices), est, true)[valid]
    assert valid.mean() > 0.9, valid.mean()
    assert np.median(add) < 10.0, (np.median(add), np.percentile(add, 90))
