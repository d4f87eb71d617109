"""Demo files: round trips, validation (every problem at once), atomic saves, and importers."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from demobridge_env.demo import HAND_KEYPOINT_NAMES, Demo
from demobridge_env.demo_import import estimate_wrist_pose, load_hamer_foundationpose
from demobridge_env.demo_io import (
    check_objects,
    demo_header,
    load_demo,
    save_demo,
    validate_demo,
)
from demobridge_env.errors import DemoBridgeError, InvalidDemoError
from demobridge_env.pose import Pose

NUM_FRAMES = 16
# 90 degrees about world z: camera (x, y, z) maps to world (-y, x, z), then shifted.
T_WORLD_CAMERA = Pose(np.array([1.0, 2.0, 3.0]), np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]))


def _random_quats(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _poses(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    return np.concatenate([rng.uniform(-1, 1, size=(n, 3)), _random_quats(rng, n)], axis=1)


@pytest.fixture
def demo() -> Demo:
    """Two objects; hand gaps at frames 3-4 (NaN) and 9 (finite); a mug gap at frame 7 (NaN)."""
    rng = np.random.default_rng(0)
    hand_valid = np.ones(NUM_FRAMES, dtype=bool)
    hand_valid[[3, 4, 9]] = False
    keypoints = rng.uniform(-0.5, 0.5, size=(NUM_FRAMES, 21, 3))
    wrist = _poses(rng, NUM_FRAMES)
    keypoints[[3, 4]] = np.nan
    wrist[[3, 4]] = np.nan
    mug, mug_valid = _poses(rng, NUM_FRAMES), np.ones(NUM_FRAMES, dtype=bool)
    mug[7], mug_valid[7] = np.nan, False
    return Demo(
        t=np.arange(NUM_FRAMES) / 15.0 + 0.5,
        hand_keypoints=keypoints,
        wrist_pose=wrist,
        object_poses={"mug": mug, "plate": _poses(rng, NUM_FRAMES)},
        hand_valid=hand_valid,
        object_valid={"mug": mug_valid, "plate": np.ones(NUM_FRAMES, dtype=bool)},
        T_world_camera=T_WORLD_CAMERA,
        source="synthetic:test",
        fps=15.0,
    )


@pytest.fixture
def demo_file(tmp_path: Path, demo: Demo) -> Path:
    path = tmp_path / "demo.npz"
    save_demo(demo, path)
    return path


def _raw(path: Path) -> dict[str, Any]:
    """The file's arrays, with the header parsed from JSON."""
    with np.load(path, allow_pickle=False) as archive:
        arrays: dict[str, Any] = {key: archive[key] for key in archive.files}
    arrays["header"] = json.loads(str(arrays["header"][()]))
    return arrays


def _write_raw(path: Path, arrays: dict[str, Any]) -> Path:
    arrays = dict(arrays)
    if isinstance(arrays.get("header"), dict):
        arrays["header"] = np.array(json.dumps(arrays["header"]))
    np.savez(path, **arrays)
    return path


def _problems_of(path: Path) -> tuple[str, ...]:
    with pytest.raises(InvalidDemoError) as info:
        load_demo(path)
    assert info.value.source == str(path)
    assert all(line.startswith(f"{path}:") for line in info.value.problems)
    return info.value.problems


def _broken(tmp_path: Path, demo_file: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    arrays = _raw(demo_file)
    edit(arrays)
    return _write_raw(tmp_path / "broken.npz", arrays)


def test_save_then_load_roundtrip_keeps_arrays_masks_and_header(demo: Demo, demo_file: Path):
    loaded = load_demo(demo_file)
    np.testing.assert_array_equal(loaded.t, demo.t)
    np.testing.assert_array_equal(loaded.hand_valid, demo.hand_valid)
    valid = demo.hand_valid
    np.testing.assert_array_equal(loaded.hand_keypoints[valid], demo.hand_keypoints[valid])
    np.testing.assert_array_equal(loaded.wrist_pose[valid], demo.wrist_pose[valid])
    # A gap holding finite values keeps them; one holding NaN becomes neutral.
    np.testing.assert_array_equal(loaded.hand_keypoints[9], demo.hand_keypoints[9])
    np.testing.assert_array_equal(loaded.hand_keypoints[[3, 4]], 0.0)
    np.testing.assert_array_equal(loaded.wrist_pose[3], [0, 0, 0, 1, 0, 0, 0])
    assert list(loaded.object_poses) == ["mug", "plate"] == list(loaded.object_valid)
    for name in ("mug", "plate"):
        np.testing.assert_array_equal(loaded.object_valid[name], demo.object_valid[name])
        ok = demo.object_valid[name]
        np.testing.assert_array_equal(loaded.object_poses[name][ok], demo.object_poses[name][ok])
    np.testing.assert_array_equal(loaded.object_poses["mug"][7], [0, 0, 0, 1, 0, 0, 0])
    assert np.isfinite(loaded.hand_keypoints).all() and np.isfinite(loaded.wrist_pose).all()
    np.testing.assert_allclose(loaded.T_world_camera.as_array(), T_WORLD_CAMERA.as_array())
    assert (loaded.source, loaded.fps, loaded.num_frames) == ("synthetic:test", 15.0, NUM_FRAMES)
    validate_demo(loaded)


def test_file_layout_has_the_documented_arrays_and_header(demo_file: Path):
    arrays = _raw(demo_file)
    assert set(arrays) == {
        "header",
        "t",
        "hand_keypoints",
        "wrist_pose",
        "hand_valid",
        "object_pose/mug",
        "object_valid/mug",
        "object_pose/plate",
        "object_valid/plate",
    }
    assert arrays["hand_valid"].dtype == np.bool_ and arrays["wrist_pose"].shape == (16, 7)
    header = arrays["header"]
    assert header["format_version"] == 1
    assert header["units"] == {"length": "m", "time": "s", "quaternion": "wxyz"}
    assert header["keypoint_order"] == "mediapipe_hand_21"
    assert header["keypoint_names"][0] == "wrist" and header["keypoint_names"][20] == "pinky_tip"
    assert len(header["keypoint_names"]) == 21
    assert header["frame"] == "world"
    assert header["camera_pose"]["position"] == [1.0, 2.0, 3.0]
    np.testing.assert_allclose(header["camera_pose"]["quat_wxyz"], [0.5**0.5, 0, 0, 0.5**0.5])
    assert (header["source"], header["fps"], header["objects"]) == (
        "synthetic:test",
        15.0,
        ["mug", "plate"],
    )


def test_save_twice_overwrites_and_leaves_no_temp_files(tmp_path: Path, demo: Demo):
    path = tmp_path / "demo.npz"
    save_demo(demo, path)
    faster = replace(demo, fps=60.0, t=demo.t / 4)
    save_demo(faster, path)
    assert load_demo(path).fps == 60.0
    assert [p.name for p in tmp_path.iterdir()] == ["demo.npz"]


def test_interrupted_save_leaves_the_existing_demo_intact(
    tmp_path: Path, demo: Demo, demo_file: Path, monkeypatch: pytest.MonkeyPatch
):
    before = demo_file.read_bytes()

    def savez_then_crash(file: Any, *args: Any, **kwargs: Any) -> None:
        file.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", savez_then_crash)
    with pytest.raises(OSError, match="disk full"):
        save_demo(replace(demo, fps=60.0), demo_file)
    monkeypatch.undo()
    assert demo_file.read_bytes() == before
    assert load_demo(demo_file).fps == 15.0
    assert [p.name for p in tmp_path.iterdir()] == ["demo.npz"]


def test_nans_in_valid_frames_name_the_array_and_first_frames(tmp_path: Path, demo_file: Path):
    def edit(a: dict[str, Any]) -> None:
        a["hand_keypoints"][[10, 11, 12], 5, 1] = np.nan
        a["object_pose/plate"][2] = np.inf

    problems = _problems_of(_broken(tmp_path, demo_file, edit))
    assert len(problems) == 2
    assert problems[0].endswith(
        "hand_keypoints: non-finite values in 3 valid frame(s), first 10, 11, 12"
    )
    assert "object_pose/plate: non-finite values in 1 valid frame(s), first 2" in problems[1]


def test_mismatched_lengths_and_shapes_are_all_reported(tmp_path: Path, demo_file: Path):
    def edit(a: dict[str, Any]) -> None:
        a["wrist_pose"] = a["wrist_pose"][:-1]
        a["object_valid/mug"] = np.ones(NUM_FRAMES + 2, dtype=bool)
        a["hand_keypoints"] = a["hand_keypoints"][:, :20]
        a["hand_valid"] = a["hand_valid"].astype(np.uint8)

    problems = _problems_of(_broken(tmp_path, demo_file, edit))
    text = "\n".join(problems)
    assert len(problems) == 4, text
    assert "wrist_pose: has 15 frames, expected T = 16" in text
    assert "object_valid/mug: has 18 frames, expected T = 16" in text
    assert "hand_keypoints: expected shape (T, 21, 3)" in text and "(16, 20, 3)" in text
    assert "hand_valid: expected shape (T,) of bool" in text and "uint8" in text


def _set(key: str, index: Any, value: Any) -> Callable[[dict[str, Any]], None]:
    return lambda arrays: arrays[key].__setitem__(index, value)


def _drop(key: str, in_header: bool = False) -> Callable[[dict[str, Any]], None]:
    return lambda arrays: (arrays["header"] if in_header else arrays).pop(key)


MM_UNITS = {"length": "mm", "time": "s", "quaternion": "wxyz"}
BAD_INPUTS = {
    "non_unit_quaternion": (
        _set("wrist_pose", (5, 3), 2.0),
        "wrist_pose: non-unit quaternion in 1",
    ),
    "t_not_increasing": (_set("t", 6, 0.5), "t: must be strictly increasing; it is not at 1 frame"),
    "fps_zero": (_set("header", "fps", 0), "header.fps: must be > 0, got 0"),
    "hand_never_valid": (_set("hand_valid", slice(None), False), "hand_valid: no valid frame"),
    "object_never_valid": (
        _set("object_valid/plate", slice(None), False),
        "object_valid/plate: no valid frame: object 'plate' is never tracked",
    ),
    "format_version_2": (
        _set("header", "format_version", 2),
        "header.format_version: unsupported version 2; supported: 1",
    ),
    "format_version_missing": (
        _drop("format_version", in_header=True),
        "header.format_version: missing required key; supported versions: 1",
    ),
    "unknown_header_key": (_set("header", "colour", "red"), "header.colour: unknown key; valid"),
    "missing_header_key": (_drop("camera_pose", in_header=True), "header.camera_pose: missing"),
    "wrong_units": (_set("header", "units", MM_UNITS), "header.units: must be"),
    "wrong_keypoint_names": (
        _set("header", "keypoint_names", list(HAND_KEYPOINT_NAMES)[::-1]),
        "header.keypoint_names: must be the 21 MediaPipe names",
    ),
    "object_not_in_header": (
        lambda a: a.__setitem__("object_pose/cup", a["object_pose/mug"]),
        "object_pose/cup: object 'cup' is not listed in header.objects (listed: mug, plate)",
    ),
    "missing_mask": (_drop("object_valid/mug"), "object_valid/mug: missing"),
    "unknown_array": (lambda a: a.update(extra=np.zeros(3)), "extra: unknown array; valid arrays"),
    "missing_header": (_drop("header"), "header: missing"),
}


@pytest.mark.parametrize(("edit", "expected"), BAD_INPUTS.values(), ids=BAD_INPUTS.keys())
def test_each_bad_input_gives_one_error_naming_the_problem(
    tmp_path: Path, demo_file: Path, edit: Callable[[dict[str, Any]], None], expected: str
):
    problems = _problems_of(_broken(tmp_path, demo_file, edit))
    assert len(problems) == 1, problems
    assert expected in problems[0]


def test_a_single_frame_demo_is_rejected(tmp_path: Path, demo_file: Path):
    def edit(a: dict[str, Any]) -> None:
        for key in list(a):
            if key != "header":
                a[key] = a[key][:1]

    problems = _problems_of(_broken(tmp_path, demo_file, edit))
    assert [p.split(": ", 1)[1] for p in problems] == ["t: a demo needs at least 2 frames, got 1"]


def test_several_problems_come_in_one_error(tmp_path: Path, demo_file: Path):
    def edit(a: dict[str, Any]) -> None:
        a["header"]["format_version"] = 7
        a["header"]["fps"] = -1.0
        a["hand_keypoints"][0] = np.nan
        a["object_valid/mug"][:] = False

    problems = _problems_of(_broken(tmp_path, demo_file, edit))
    assert len(problems) == 4
    assert any("format_version" in p for p in problems) and any("fps" in p for p in problems)


def test_truncated_file_is_an_invalid_demo_naming_the_file(tmp_path: Path, demo_file: Path):
    data = demo_file.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    (problem,) = _problems_of(truncated)
    assert "not a valid .npz demo file" in problem


def test_corrupt_array_bytes_are_an_invalid_demo(tmp_path: Path, demo_file: Path):
    data = bytearray(demo_file.read_bytes())
    start = data.index(b"hand_keypoints.npy") + 300  # inside that member's data
    data[start : start + 64] = bytes(64)
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(bytes(data))
    problems = _problems_of(corrupt)
    assert any("hand_keypoints: cannot read the array" in p for p in problems)


@pytest.mark.parametrize(
    "content", [b"", b"not a zip at all", b"\x93NUMPY garbage"], ids=["empty", "text", "npy-magic"]
)
def test_a_file_that_is_not_an_npz_is_an_invalid_demo(tmp_path: Path, content: bytes):
    path = tmp_path / "junk.npz"
    path.write_bytes(content)
    (problem,) = _problems_of(path)
    assert "not a valid .npz demo file" in problem


def test_pickled_arrays_are_refused(tmp_path: Path, demo_file: Path):
    arrays = _raw(demo_file)
    arrays["header"] = np.array(json.dumps(arrays["header"]))
    arrays["t"] = np.array([object()] * NUM_FRAMES, dtype=object)
    path = tmp_path / "pickled.npz"
    np.savez(path, allow_pickle=True, **arrays)
    problems = _problems_of(path)
    assert any(p.startswith(f"{path}: t: cannot read the array") for p in problems)


def test_missing_file_is_an_invalid_demo(tmp_path: Path):
    (problem,) = _problems_of(tmp_path / "nope.npz")
    assert problem == f"{tmp_path / 'nope.npz'}: no such file"
    assert issubclass(InvalidDemoError, DemoBridgeError)


def test_save_refuses_an_invalid_demo_and_writes_nothing(tmp_path: Path, demo: Demo):
    keypoints = demo.hand_keypoints.copy()
    keypoints[0, 0, 0] = np.nan
    bad = replace(demo, hand_keypoints=keypoints, fps=0.0)
    with pytest.raises(InvalidDemoError) as info:
        save_demo(bad, tmp_path / "bad.npz")
    assert len(info.value.problems) == 2
    assert not (tmp_path / "bad.npz").exists() and not list(tmp_path.iterdir())


def test_validate_demo_in_memory_reports_object_mask_mismatch(demo: Demo):
    masks = {"mug": demo.object_valid["mug"], "cup": demo.object_valid["mug"]}
    bad = replace(demo, object_valid=masks)
    with pytest.raises(InvalidDemoError) as info:
        validate_demo(bad, "mine")
    text = "\n".join(info.value.problems)
    assert "mine: object_valid/cup: object 'cup' has a validity mask but no poses" in text
    assert "mine: object_valid/plate: missing" in text


def test_check_objects_rejects_an_object_not_in_the_scene(demo: Demo):
    check_objects(demo, ["plate", "mug", "table_lamp"])
    with pytest.raises(InvalidDemoError) as info:
        check_objects(demo, ["mug", "bowl"])
    (problem,) = info.value.problems
    assert "object 'plate' is not in the scene; scene objects: mug, bowl" in problem


def test_header_matches_demo(demo: Demo):
    header = demo_header(demo)
    assert header["objects"] == ["mug", "plate"] and header["fps"] == 15.0


# --- HaMeR / FoundationPose importer ---------------------------------------------------------


def _hand_keypoints_cam(R_cam_hand: NDArray[np.float64], origin: NDArray[np.float64]) -> Any:
    """21 keypoints of a hand whose wrist frame is (R_cam_hand, origin) in the camera frame."""
    local = np.zeros((21, 3))
    local[1:] = np.linspace([0.0, 0.03, 0.02], [0.02, 0.03, 0.15], 20)  # filler joints
    local[5] = [-0.02, 0.0, 0.08]  # index MCP
    local[9] = [0.0, 0.0, 0.09]  # middle MCP, on the wrist z axis
    local[17] = [0.025, 0.0, 0.07]  # pinky MCP: index -> pinky is +x once made orthogonal to z
    return (local @ R_cam_hand.T + origin).tolist()


def _rot_x(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _track_files(tmp_path: Path) -> tuple[Path, dict[str, Path]]:
    R_cam_hand = _rot_x(0.4)
    frames = [
        {
            "frame": 0,
            "keypoints_3d": _hand_keypoints_cam(R_cam_hand, np.array([0.1, 0.2, 0.5])),
            "wrist_pose": [0.1, 0.2, 0.5, 1.0, 0.0, 0.0, 0.0],
        },
        {"frame": 1, "keypoints_3d": None},
        {"frame": 2, "keypoints_3d": _hand_keypoints_cam(R_cam_hand, np.array([0.0, 0.0, 0.6]))},
        {"frame": 4, "keypoints_3d": _hand_keypoints_cam(R_cam_hand, np.array([0.0, 0.0, 0.6]))},
    ]
    hand = tmp_path / "hand.json"
    hand.write_text(json.dumps(frames))
    T_cam_mug = np.eye(4)
    T_cam_mug[:3, 3] = [0.1, 0.2, 0.5]
    mug = tmp_path / "mug.json"
    mug.write_text(
        json.dumps([{"frame": f, "pose": None if f == 2 else T_cam_mug.tolist()} for f in range(5)])
    )
    plate = tmp_path / "plate.npz"
    poses = np.tile(np.eye(4), (4, 1, 1))
    poses[:, :3, :3] = _rot_x(np.pi / 2)
    poses[1] = np.nan
    np.savez(plate, poses=poses, valid=np.array([True, False, True, True]))
    return hand, {"mug": mug, "plate": plate}


def test_importer_maps_camera_tracks_to_world_by_hand(tmp_path: Path):
    hand, objects = _track_files(tmp_path)
    demo = load_hamer_foundationpose(hand, objects, fps=10.0, T_world_camera=T_WORLD_CAMERA)
    np.testing.assert_allclose(demo.t, [0.0, 0.1, 0.2, 0.3, 0.4])
    # Camera point (0.1, 0.2, 0.5) -> rotated (-0.2, 0.1, 0.5) -> shifted (0.8, 2.1, 3.5).
    np.testing.assert_allclose(demo.hand_keypoints[0, 0], [0.8, 2.1, 3.5], atol=1e-12)
    np.testing.assert_allclose(demo.wrist_pose[0, :3], [0.8, 2.1, 3.5], atol=1e-12)
    np.testing.assert_allclose(demo.object_poses["mug"][0, :3], [0.8, 2.1, 3.5], atol=1e-12)
    # An identity camera-frame orientation takes the camera's orientation in the world.
    for q in (demo.wrist_pose[0, 3:], demo.object_poses["mug"][0, 3:]):
        assert abs(abs(np.dot(q, T_WORLD_CAMERA.quat_wxyz)) - 1.0) < 1e-9
    # The plate: Rx(90) in the camera, then Rz(90): its z axis (0, -1, 0)_cam -> (1, 0, 0)_world.
    R_world_plate = Pose.from_array(demo.object_poses["plate"][0]).rotation_matrix()
    np.testing.assert_allclose(R_world_plate[:, 2], [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(demo.object_poses["plate"][0, :3], [1.0, 2.0, 3.0], atol=1e-12)


def test_importer_marks_missing_frames_invalid(tmp_path: Path):
    hand, objects = _track_files(tmp_path)
    demo = load_hamer_foundationpose(hand, objects, fps=10.0, T_world_camera=T_WORLD_CAMERA)
    np.testing.assert_array_equal(demo.hand_valid, [True, False, True, False, True])
    np.testing.assert_array_equal(demo.object_valid["mug"], [True, True, False, True, True])
    np.testing.assert_array_equal(demo.object_valid["plate"], [True, False, True, True, False])
    assert np.isfinite(demo.object_poses["plate"]).all()
    save_demo(demo, tmp_path / "imported.npz")
    np.testing.assert_array_equal(load_demo(tmp_path / "imported.npz").hand_valid, demo.hand_valid)


def test_importer_estimates_a_proper_wrist_rotation_from_keypoints(tmp_path: Path):
    hand, objects = _track_files(tmp_path)
    demo = load_hamer_foundationpose(hand, objects, fps=10.0, T_world_camera=T_WORLD_CAMERA)
    R_world_wrist = Pose.from_array(demo.wrist_pose[2]).rotation_matrix()
    np.testing.assert_allclose(R_world_wrist.T @ R_world_wrist, np.eye(3), atol=1e-9)
    assert np.linalg.det(R_world_wrist) == pytest.approx(1.0)
    # The hand frame was built as Rx(0.4) in the camera; in the world it is Rz(90) @ Rx(0.4).
    expected = T_WORLD_CAMERA.rotation_matrix() @ _rot_x(0.4)
    np.testing.assert_allclose(R_world_wrist, expected, atol=1e-9)
    np.testing.assert_allclose(demo.wrist_pose[2, :3], demo.hand_keypoints[2, 0])


def test_wrist_estimate_flags_degenerate_keypoints():
    poses, ok = estimate_wrist_pose(np.zeros((2, 21, 3)))
    assert not ok.any()
    np.testing.assert_array_equal(poses, np.tile([0, 0, 0, 1, 0, 0, 0], (2, 1)))


def test_importer_reports_every_bad_input_at_once(tmp_path: Path):
    hand = tmp_path / "hand.json"
    good = _hand_keypoints_cam(np.eye(3), np.zeros(3))
    hand.write_text(
        json.dumps(
            [
                {"frame": 0, "keypoints_3d": good[:20]},
                {"frame": 1, "keypoints_3d": good, "confidence": 0.9},
                {"frame": 2, "keypoints_3d": np.zeros((21, 3)).tolist()},
                {"frame": 2, "keypoints_3d": good},
            ]
        )
    )
    skewed = np.eye(4)
    skewed[0, 1] = 0.5
    mug = tmp_path / "mug.json"
    mug.write_text(json.dumps([{"frame": 0, "pose": skewed.tolist()}]))
    paths = {"mug": mug, "bowl": tmp_path / "bowl.npz", "lid": tmp_path / "lid.txt"}
    with pytest.raises(InvalidDemoError) as info:
        load_hamer_foundationpose(hand, paths, fps=10.0, T_world_camera=T_WORLD_CAMERA)
    text = "\n".join(info.value.problems)
    assert len(info.value.problems) == 6, text
    assert "frame 0.keypoints_3d: expected an array of shape (21, 3)" in text
    assert "[1]: unknown key(s) ['confidence']" in text
    assert "[3].frame: frame 2 is listed twice" in text
    assert "mug.json: pose: 1 pose(s) not a finite rigid transform" in text
    assert f"{tmp_path / 'bowl.npz'}: no such file" in text
    assert "lid.txt: unsupported object track file type" in text


def test_importer_rejects_keypoints_with_no_wrist_orientation(tmp_path: Path):
    hand = tmp_path / "hand.json"
    flat = np.zeros((21, 3)).tolist()
    hand.write_text(json.dumps([{"frame": f, "keypoints_3d": flat} for f in (0, 1)]))
    with pytest.raises(InvalidDemoError, match="cannot estimate the wrist orientation"):
        load_hamer_foundationpose(hand, {}, fps=10.0, T_world_camera=T_WORLD_CAMERA)


def test_importer_counts_frames_that_are_listed_but_untracked(tmp_path: Path):
    hand = tmp_path / "hand.json"
    keypoints = _hand_keypoints_cam(np.eye(3), np.array([0.0, 0.0, 0.5]))
    hand.write_text(
        json.dumps(
            [{"frame": f, "keypoints_3d": keypoints} for f in (0, 1)]
            + [{"frame": 5, "keypoints_3d": None}]
        )
    )
    demo = load_hamer_foundationpose(hand, {}, fps=5.0, T_world_camera=T_WORLD_CAMERA)
    np.testing.assert_array_equal(demo.hand_valid, [True, True, False, False, False, False])
    np.testing.assert_allclose(demo.t, np.arange(6) / 5.0)


def test_importer_rejects_a_json_file_that_is_not_a_list(tmp_path: Path):
    hand = tmp_path / "hand.json"
    hand.write_text("null")
    with pytest.raises(InvalidDemoError, match="expected a JSON list of frames, got NoneType"):
        load_hamer_foundationpose(hand, {}, fps=5.0, T_world_camera=T_WORLD_CAMERA)
