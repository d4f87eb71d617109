"""The bundled stereo recording that ``make demo`` perceives, and the demo's main job on it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from demobridge.demo_recording import RECORDING, run_recording_demo
from demobridge.recording.meshes import MESHES, write_meshes
from demobridge_env.paths import assets_dir
from perception.calibration import load_calibration
from perception.masks import load_prompts
from perception.recording import open_recording

REC = assets_dir() / RECORDING
MAX_BUNDLE_BYTES = 5_000_000


def test_the_bundle_is_small_and_complete() -> None:
    size = sum(p.stat().st_size for p in REC.rglob("*") if p.is_file())
    assert size < MAX_BUNDLE_BYTES
    recording = open_recording(str(REC / "left.mp4"), str(REC / "right.mp4"))
    calibration = load_calibration(REC / "calib.yaml")
    assert recording.size == calibration.size
    assert 0.03 < calibration.baseline_m < 0.2
    assert recording.num_frames >= 100  # long enough to lift and put down
    _, prompts = load_prompts(REC / "prompts.json")
    for prompt in prompts:  # every prompted object comes with its meshes
        for name in ("textured.obj", "collision.obj"):
            assert (REC / "meshes" / prompt.name / name).is_file(), (prompt.name, name)
    landmarks = np.load(REC / "hand_landmarks_2d.npz")
    assert len(landmarks[landmarks.files[0]]) == recording.num_frames


def test_the_views_decode_to_the_same_frames_in_both() -> None:
    recording = open_recording(str(REC / "left.mp4"), str(REC / "right.mp4"))
    left, right = next(iter(recording.pairs()))
    assert left.shape == right.shape == (recording.size[1], recording.size[0], 3)
    # a stereo pair, not one view twice: the views differ, but not by much
    diff = np.abs(left.astype(int) - right.astype(int)).mean()
    assert 1.0 < diff < 40.0


@pytest.mark.parametrize("name", sorted(MESHES))
def test_the_project_meshes_are_closed_and_textured(name: str, tmp_path: Path) -> None:
    write_meshes(tmp_path)
    visual = trimesh.load(tmp_path / "meshes" / name / "textured.obj", force="mesh")
    collision = trimesh.load(tmp_path / "meshes" / name / "collision.obj", force="mesh")
    assert collision.is_watertight and collision.volume > 0
    assert visual.visual.uv is not None and len(visual.visual.uv) == len(visual.vertices)
    # the two describe one object: the same box within 2 mm, standing on z = 0
    assert np.allclose(visual.bounds, collision.bounds, atol=2e-3)
    assert abs(collision.bounds[0, 2]) < 1e-9


@pytest.mark.slow
def test_the_demo_runs_the_main_job_to_a_dataset(tmp_path: Path) -> None:
    lines: list[str] = []
    result = run_recording_demo(tmp_path, echo=lines.append)
    assert result.success, "\n".join(lines)
    assert [s.name for s in result.stages] == ["perceive", "retarget", "export"]
    report = json.loads((tmp_path / "perceived" / "perception.json").read_text())
    assert min(o["valid_rate"] for o in report["objects"].values()) > 0.7
    info = json.loads((tmp_path / "lerobot" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and info["total_frames"] > 100
