"""RGB-D input to ``perceive``: bad input gets a clear error before any stage runs."""

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from demobridge.cli import main
from perception.errors import CalibrationError, RecordingError
from perception.masks import Prompt
from perception.pipeline import PerceiveRequest, perceive
from perception.rgbd import Undistorter, depth_metres, load_intrinsics, open_depth, open_rgbd

SIZE = (64, 48)


def _colour(folder: Path, count: int, size: tuple[int, int] = SIZE) -> Path:
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(count):
        image = (rng.random((size[1], size[0], 3)) * 255).astype(np.uint8)
        cv2.imwrite(str(folder / f"{i:04d}.png"), image)
    return folder


def _depth(folder: Path, count: int, size: tuple[int, int] = SIZE, dtype=np.uint16) -> Path:
    folder.mkdir(parents=True)
    for i in range(count):
        depth = np.full((size[1], size[0]), 700 + i).astype(dtype)
        depth[:4, :4] = 0  # unknown
        cv2.imwrite(str(folder / f"{i:04d}.png"), depth)
    return folder


def _intrinsics(path: Path, size: tuple[int, int] = SIZE, **extra: object) -> Path:
    lines = [f"fx: 60.0\nfy: 60.0\ncx: {size[0] / 2}\ncy: {size[1] / 2}"]
    lines.append(f"width: {size[0]}\nheight: {size[1]}")
    lines += [f"{k}: {v}" for k, v in extra.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_intrinsics_are_read_with_their_defaults(tmp_path: Path) -> None:
    intr = load_intrinsics(_intrinsics(tmp_path / "i.yaml"))
    assert intr.size == SIZE and intr.depth_scale_m == 0.001 and not intr.distorted
    np.testing.assert_allclose(intr.K, [[60, 0, 32], [0, 60, 24], [0, 0, 1]])
    scaled = load_intrinsics(_intrinsics(tmp_path / "s.yaml", depth_scale_m=0.0001))
    assert scaled.depth_scale_m == 0.0001


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("fx: 60\nfy: 60\ncx: 32\nwidth: 64\nheight: 48\n", r"missing cy;.*fx, fy, cx, cy"),
        ("fx: 60\nfy: 60\ncx: 32\ncy: 24\nwidth: 64\nheight: 48\ndepth_scale: 0.001\n",
         "unknown key.*depth_scale;.*depth_scale_m"),
        ("fx: -1\nfy: 60\ncx: 32\ncy: 24\nwidth: 64\nheight: 48\n", "fx: the focal length"),
        ("fx: a\nfy: 60\ncx: 32\ncy: 24\nwidth: 64\nheight: 48\n", "fx: expected a number"),
        ("fx: 60\nfy: 60\ncx: 32\ncy: 24\nwidth: 64.5\nheight: 48\n", "width: expected a whole"),
        ("fx: 60\nfy: 60\ncx: 32\ncy: 24\nwidth: 64\nheight: 48\ndepth_scale_m: 0\n",
         "depth_scale_m: metres per depth unit must be > 0"),
        ("fx: 60\nfy: 60\ncx: 32\ncy: 24\nwidth: 64\nheight: 48\nD: [0.1, 0.2]\n",
         "D: expected 4, 5, 8"),
        ("- 1\n- 2\n", "expected a mapping of intrinsics keys"),
    ],
)  # fmt: skip
def test_bad_intrinsics_name_the_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "i.yaml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=message):
        load_intrinsics(path)


def test_mismatched_frame_counts_and_sizes_name_both_numbers(tmp_path: Path) -> None:
    colour = _colour(tmp_path / "rgb", 3)
    depth = _depth(tmp_path / "depth", 4, (80, 48))
    with pytest.raises(
        RecordingError, match=r"colour has 3 frames, depth has 4; colour frames are 64x48 px, "
        r"depth 80x48 px"
    ):  # fmt: skip
        open_rgbd(str(colour), str(depth), _intrinsics(tmp_path / "i.yaml"))


def test_intrinsics_for_another_size_are_refused(tmp_path: Path) -> None:
    colour, depth = _colour(tmp_path / "rgb", 3), _depth(tmp_path / "depth", 3)
    with pytest.raises(CalibrationError, match=r"640x480 px images, but .* 64x48 px"):
        open_rgbd(str(colour), str(depth), _intrinsics(tmp_path / "i.yaml", (640, 480)))


def test_8_bit_depth_images_are_refused_naming_the_forms(tmp_path: Path) -> None:
    depth = _depth(tmp_path / "depth", 3, dtype=np.uint8)
    with pytest.raises(RecordingError, match=r"0000.png: 8-bit grey PNG, not 16-bit grey; depth"):
        open_depth(str(depth))
    odd = _depth(tmp_path / "odd", 3)
    cv2.imwrite(str(odd / "0001.png"), np.zeros((10, 10), np.uint16))
    with pytest.raises(RecordingError, match=r"0001.png is 10x10 px, but .*0000.png is 64x48"):
        open_depth(str(odd))


def test_an_8_bit_depth_video_is_refused_naming_the_forms(tmp_path: Path) -> None:
    path = tmp_path / "depth.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, SIZE)
    for i in range(3):
        writer.write(np.full((SIZE[1], SIZE[0], 3), 20 * i, np.uint8))
    writer.release()
    with pytest.raises(RecordingError, match=r"video as 8-bit.*16-bit single-channel PNG"):
        open_depth(str(path))


def test_a_16_bit_depth_video_is_read(tmp_path: Path) -> None:
    path = tmp_path / "depth.mkv"
    params = [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0]
    fourcc = cv2.VideoWriter_fourcc(*"FFV1")
    writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, fourcc, 30, SIZE, params)
    if not writer.isOpened():
        pytest.skip("this OpenCV cannot write 16-bit FFV1 video")
    frames = [np.full((SIZE[1], SIZE[0]), 600 + 100 * i, np.uint16) for i in range(3)]
    for frame in frames:
        writer.write(frame)
    writer.release()
    view = open_depth(str(path))
    assert view.num_frames == 3 and view.size == SIZE
    for got, want in zip(view.frames(), frames, strict=True):
        np.testing.assert_array_equal(got, want)


def test_depth_zero_is_unknown_and_units_are_scaled() -> None:
    raw = np.array([[0, 700, 65535], [50, 1000, 2000]], np.uint16)
    z = depth_metres(raw, 0.001, 0.1, 5.0)
    assert z.dtype == np.float16
    assert np.isnan(z[0, 0]) and np.isnan(z[0, 2]) and np.isnan(z[1, 0])  # 0, far, near
    np.testing.assert_allclose(z[[0, 1, 1], [1, 1, 2]], [0.7, 1.0, 2.0], atol=1e-3)


def test_distorted_depth_is_remapped_without_new_values(tmp_path: Path) -> None:
    intr = load_intrinsics(_intrinsics(tmp_path / "i.yaml", D="[-0.3, 0.1, 0.0, 0.0, 0.0]"))
    assert intr.distorted
    stripes = 500 + 100 * (np.arange(SIZE[0]) // 8)  # 500, 600, ... 1200 mm
    depth = np.repeat(stripes[None, :], SIZE[1], axis=0).astype(np.uint16)
    out = Undistorter(intr).depth(depth)
    assert out.dtype == np.uint16 and set(np.unique(out)) <= {0, *stripes}  # nearest, 0 = none
    assert not np.array_equal(out, depth)
    flat = load_intrinsics(_intrinsics(tmp_path / "f.yaml"))
    assert Undistorter(flat).depth(depth) is depth


def test_perceive_refuses_a_mismatch_before_any_stage(tmp_path: Path) -> None:
    request = PerceiveRequest(
        rgb=str(_colour(tmp_path / "rgb", 3)),
        depth=str(_depth(tmp_path / "depth", 2)),
        intrinsics=_intrinsics(tmp_path / "i.yaml"),
        prompts=(Prompt("mug", click=(10, 10)),),
        out=tmp_path / "out",
    )
    with pytest.raises(RecordingError, match="colour has 3 frames, depth has 2"):
        perceive(request)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--left", "L", "--rgb", "C"], r"--left, --right, --calib\) or an RGB-D .*not both"),
        ([], r"no recording: give either a stereo recording \(--left, --right, --calib\) or"),
        (["--rgb", "C", "--depth", "D"], "an RGB-D recording needs .*; missing --intrinsics"),
    ],
)
def test_cli_names_the_valid_input_sets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    code = main(["perceive", *flags, "--prompt", "mug=click:10,10", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("demobridge: error: ")
    assert re.search(message, err), err
    assert not (tmp_path / "o").exists()


def test_cli_refuses_a_depth_stream_of_another_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        ["perceive", "--rgb", str(_colour(tmp_path / "rgb", 3)),
         "--depth", str(_depth(tmp_path / "depth", 3, (32, 24))),
         "--intrinsics", str(_intrinsics(tmp_path / "i.yaml")),
         "--prompt", "mug=click:10,10", "--out", str(tmp_path / "o")]
    )  # fmt: skip
    assert code == 2
    assert "colour frames are 64x48 px, depth 32x24 px" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_cache_key_follows_the_depth_files(tmp_path: Path) -> None:
    from perception.sensors import RGBDSensor

    colour, depth = _colour(tmp_path / "rgb", 3), _depth(tmp_path / "depth", 3)
    intrinsics = _intrinsics(tmp_path / "i.yaml")

    def key() -> str:
        return RGBDSensor(open_rgbd(str(colour), str(depth), intrinsics), intrinsics).base_key(30)

    before = key()
    assert key() == before
    noisy = np.random.default_rng(1).integers(300, 3000, (SIZE[1], SIZE[0])).astype(np.uint16)
    cv2.imwrite(str(depth / "0001.png"), noisy)  # another size on disk, not only mtime
    assert key() != before
