"""Fixtures for the UI tests: a project store with two runs (one failed), and a small
synthetic stereo recording whose ground-truth object mask is known."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from demobridge.store import Store

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "assets" / "demos" / "mug_on_plate_synthetic_seed0.npz"
FOCAL_PX, BASELINE_M = 500.0, 0.06
WIDTH, HEIGHT = 480, 360
TABLE_SHIFT_PX, BOX_SHIFT_PX = 38, 44  # disparities: the table at 0.79 m, the box at 0.68 m
BOX = (316, 146, 364, 194)  # x0, y0, x1, y1 (px, exclusive ends) in the left image; smaller
# than masks.click_box_px (60), so that a click prompt seeds a box around all of it


@dataclass(frozen=True)
class Recording:
    folder: Path
    truth: np.ndarray  # (H, W) bool, the box's pixels in the left image


def _texture(rng: np.random.Generator, tint: tuple[int, int, int]) -> np.ndarray:
    import cv2

    noise = rng.random((HEIGHT, WIDTH + 64)).astype(np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), 1.0)
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    return np.clip(noise[..., None] * 120 + np.array(tint, np.float32) * 0.6, 0, 255).astype(
        np.uint8
    )


def write_recording(folder: Path, frames: int = 2) -> Recording:
    """A camera looking straight down at a textured table with a red box standing on it:
    rectified left/right image folders, ``calib.yaml``, and the box's true mask."""
    import cv2

    from perception.calibration import StereoCalibration, save_calibration

    rng = np.random.default_rng(0)
    table, box = _texture(rng, (120, 120, 110)), _texture(rng, (230, 40, 30))
    x0, y0, x1, y1 = BOX
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH]
    in_box = (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)
    left = np.where(in_box[..., None], box[:, :WIDTH], table[:, :WIDTH])
    xr_box = xs + BOX_SHIFT_PX  # the left-image column a right-image pixel sees
    hits_box = (xr_box >= x0) & (xr_box < x1) & (ys >= y0) & (ys < y1)
    right = np.where(
        hits_box[..., None],
        box[ys, np.clip(xr_box, 0, WIDTH + 63)],
        table[ys, np.clip(xs + TABLE_SHIFT_PX, 0, WIDTH + 63)],
    )
    for side, image in (("left", left), ("right", right)):
        (folder / side).mkdir(parents=True, exist_ok=True)
        for i in range(frames):
            cv2.imwrite(str(folder / side / f"{i:04d}.png"), image[:, :, ::-1])
    K = np.array([[FOCAL_PX, 0, WIDTH / 2], [0, FOCAL_PX, HEIGHT / 2], [0, 0, 1.0]])
    calib = StereoCalibration(
        K, np.zeros(5), K.copy(), np.zeros(5), np.eye(3), np.array([-BASELINE_M, 0, 0]),
        (WIDTH, HEIGHT),
    )  # fmt: skip
    save_calibration(calib, folder / "calib.yaml")
    return Recording(folder, in_box)


def _report(success: bool) -> dict:
    """A report.json in the coordinator's format (retarget.coordinator.report)."""
    grasp = {"phase": "grasp mug", "stage": "grasp", "steps": 133, "hold": 0, "start_step": 0}
    attempts = [
        {**grasp, "number": 1, "option": "candidate 1 of 6, demonstrated path",
         "outcome": "plan_failed", "reason": "planning failed in stage 'seat_ik'",
         "plan_time_s": 0.4, "steps": 0, "stage": None},
        {**grasp, "number": 2, "option": "candidate 2 of 6, demonstrated path",
         "outcome": "committed" if success else "check_failed",
         "reason": "" if success else "the gripper lost the mug", "plan_time_s": 0.7},
    ]  # fmt: skip
    if success:
        attempts.append(
            {"phase": "transport mug", "number": 3, "option": "demonstrated path",
             "outcome": "committed", "reason": "", "stage": "place", "plan_time_s": 0.3,
             "steps": 43, "hold": 0, "start_step": 133}
        )  # fmt: skip
    return {
        "task": "mug_on_plate", "env_id": "demobridge/MugOnPlate-v0", "success": success,
        "failure": None if success else "grasp mug: every option failed",
        "attempts": attempts,
        "events": {"holds": [{"object": "mug", "grasp_frame": 66, "release_frame": 129}]},
        "times_s": {"events": 0.03, "planning": 1.4, "total": 2.0},
        "holds": [{"object": "mug", "grasp_frame": 66, "release_frame": 129,
                   "stage": "place" if success else "reach"}],
        "path_fidelity": {"ndtw": 0.56, "max_deviation_m": 0.058} if success else {},
        "format_version": 1, "stage": "place" if success else "reach",
        "stages": {"reach": True, "grasp": success, "transport": success, "place": success},
    }  # fmt: skip


def _video(path: Path) -> None:
    import imageio.v2 as imageio

    frames = [np.full((48, 64, 3), 20 * k, np.uint8) for k in range(10)]
    imageio.mimwrite(str(path), frames, fps=10, macro_block_size=1)


@pytest.fixture
def ui_store(tmp_path: Path) -> Path:
    """A store with scene mug_on_plate, two demos, run 1 validated (with a video), run 2
    failed, and a synthetic recording ``rec1``. Run folders hold a report, no rollout."""
    root = tmp_path / "store"
    with Store.init(root) as store:
        scene = store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0")
        for name, success in (("good", True), ("bad", False)):
            copy = store.demos_dir / f"{name}.npz"
            shutil.copyfile(DEMO, copy)
            demo = store.add_demo(scene, name, "file", copy)
            run_id, _ = store.add_run(demo, "retarget", 0, {"planner": {}, "coordinator": {}})
            run_dir = Path(store.run(run_id).run_dir or "")
            run_dir.mkdir(parents=True)
            report = _report(success)
            (run_dir / "report.json").write_text(json.dumps(report))
            if success:
                _video(run_dir / "rollout.mp4")
            store.start_run(run_id)
            store.finish_run(
                run_id, "validated" if success else "failed", stage=report["stage"],
                failure=report["failure"], attempts=len(report["attempts"]),
                times=report["times_s"],
            )  # fmt: skip
    write_recording(root / "recordings" / "rec1")
    return root


@pytest.fixture
def truth_box() -> tuple[int, int, int, int]:
    """The box's pixels in the recording ``rec1``: x0, y0, x1, y1 (exclusive ends)."""
    return BOX


@pytest.fixture
def recording_writer():  # type: ignore[no-untyped-def]
    """:func:`write_recording`, for tests that build their own store."""
    return write_recording
