"""Bad input to ``perceive`` gets a clear error before any stage runs, and writes nothing."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from demobridge.cli import main
from perception.calibration import StereoCalibration, save_calibration
from perception.errors import CalibrationError, PromptError, RecordingError
from perception.masks import Prompt
from perception.pipeline import PerceiveRequest, perceive
from perception.recording import open_recording


def _frames(folder: Path, count: int, size: tuple[int, int] = (64, 48)) -> None:
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(count):
        cv2.imwrite(
            str(folder / f"{i:03d}.png"), (rng.random((size[1], size[0], 3)) * 255).astype(np.uint8)
        )


def _calib(path: Path, size: tuple[int, int]) -> Path:
    save_calibration(StereoCalibration.rectified(60.0, size[0] / 2, size[1] / 2, 0.06, size), path)
    return path


def test_mismatched_frame_counts_and_sizes_are_named(tmp_path: Path) -> None:
    _frames(tmp_path / "l", 3)
    _frames(tmp_path / "r", 4, (80, 48))
    with pytest.raises(
        RecordingError, match=r"left has 3 frames, right has 4.*64x48 px, right are 80x48"
    ):
        open_recording(str(tmp_path / "l"), str(tmp_path / "r"))


def test_corrupt_video_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "left.mp4"
    bad.write_bytes(b"\x00\x01 not a video" * 100)
    with pytest.raises(RecordingError, match="corrupt"):
        open_recording(str(bad), str(bad))


def test_a_missing_view_is_named_as_missing(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"left\.mp4: no such file or folder"):
        open_recording(str(tmp_path / "left.mp4"), str(tmp_path / "right.mp4"))
    with pytest.raises(RecordingError, match="no images"):  # a glob that matches nothing
        open_recording(str(tmp_path / "*.png"), str(tmp_path / "*.png"))


def _request(tmp_path: Path, calib_size: tuple[int, int], prompt: Prompt) -> PerceiveRequest:
    _frames(tmp_path / "l", 3)
    _frames(tmp_path / "r", 3)
    return PerceiveRequest(
        left=str(tmp_path / "l"),
        right=str(tmp_path / "r"),
        calibration=_calib(tmp_path / "c.yaml", calib_size),
        prompts=(prompt,),
        out=tmp_path / "out",
    )


def test_calibration_for_other_images_is_refused(tmp_path: Path) -> None:
    request = _request(tmp_path, (640, 480), Prompt("mug", click=(10, 10)))
    with pytest.raises(CalibrationError, match=r"640x480 px images.*64x48 px"):
        perceive(request)
    assert not (tmp_path / "out").exists()


def test_prompt_outside_the_image_is_refused_before_work(tmp_path: Path) -> None:
    request = _request(tmp_path, (64, 48), Prompt("mug", click=(100, 10)))
    with pytest.raises(PromptError, match="outside the 64x48"):
        perceive(request)
    assert not (tmp_path / "out").exists()


def test_library_backend_without_a_mesh_names_the_object(tmp_path: Path) -> None:
    request = _request(tmp_path, (64, 48), Prompt("mug", click=(10, 10)))
    with pytest.raises(PromptError, match="--object NAME=MESH for mug"):
        perceive(request)


def test_cli_reports_bad_input_in_the_project_format(tmp_path: Path, capsys) -> None:
    request = _request(tmp_path, (640, 480), Prompt("mug", click=(10, 10)))
    code = main(
        [
            "perceive",
            "--left",
            request.left,
            "--right",
            request.right,
            "--calib",
            str(request.calibration),
            "--prompt",
            "mug=click:10,10",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    assert code == 2
    assert capsys.readouterr().err.startswith("demobridge: error: ")
    assert not (tmp_path / "out").exists()


def test_calibrate_json_reports_rms_pairs_and_baseline(
    shared_data: Path, tmp_path: Path, capsys
) -> None:
    import json

    folder = shared_data / "stereo" / "opencv"
    code = main(
        [
            "calibrate",
            "--left",
            str(folder / "left[0-9]*.jpg"),
            "--right",
            str(folder / "right[0-9]*.jpg"),
            "--board",
            "9x6",
            "--square-mm",
            "25",
            "--json",
            "--out",
            str(tmp_path / "c.yaml"),
        ]
    )
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"rms_px", "pairs_used", "baseline_m"} and out["pairs_used"] == 13
    assert (tmp_path / "c.yaml").is_file()
