"""Fuzzed image folders: a stereo recording given as two folders of frames (``perceive --left
--right``) and an RGB-D one (``--rgb`` colour frames, ``--depth`` 16-bit PNGs) either open
and decode every frame or raise the project's own error (a ``DemoBridgeError``), never
another exception, each decided within 5 s.

Every example builds fresh folders of small real images (OpenCV-written PNG, JPEG, BMP and
TIFF; 8- and 16-bit; grey, colour and with alpha) and spoils some frames: another size, an
empty file, text or random bytes under an image name, a JPEG named ``.png``, a truncated or
bit-flipped image, a header claiming a huge size (a decompression bomb: refused before it
is decoded), links (to a frame, to nothing, to a folder), a folder named like an image,
subfolders and stray files; the views get different frame counts, or none. The reader must
then open the views (``open_recording`` / ``open_rgbd``) and decode every frame.

Budget: ``DEMOBRIDGE_FUZZ_EXAMPLES`` examples per test (default 150, seeded); ``make fuzz``
runs 10,000. ``-s`` prints the slowest decision of each target.
"""

from __future__ import annotations

import functools
import os
import shutil
import struct
import threading
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from yaml_mutations import DecisionTimes, fuzz_deadline, fuzz_examples

from demobridge_env.errors import DemoBridgeError, ResourceLimitError
from demobridge_env.limits import limits
from perception.chessboard import calibrate_stereo
from perception.errors import RecordingError
from perception.recording import image_size, open_recording, open_view, read_image
from perception.rgbd import open_depth, open_rgbd

EXAMPLES = fuzz_examples(150)
DECISION_S = 5.0
MAX_MESSAGE_CHARS = 20_000
W, H = 32, 24  # the frames' size
FUZZ = settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
COLOUR_KINDS = ("png", "png16", "png_grey", "png16_grey", "png_rgba", "jpg", "bmp", "tif")
SPOILS = (
    "other_size", "empty", "text", "random_bytes", "jpeg_named_png", "truncated", "flipped",
    "png_bomb", "jpeg_bomb", "bmp_bomb", "tiff_bomb", "zero_size", "link", "broken_link",
    "link_to_folder", "folder", "kind",
)  # fmt: skip
BOMB_SIZES = ((100_000, 100_000), (65_535, 65_535), (30_000, 30_000), (4097, 4097),
              (2**31 - 1, 1), (1, 2**31 - 1), (2**32 - 1, 2**32 - 1), (5000, 4000))  # fmt: skip
EXTRAS = ("subfolder", "stray", "upper_case")
_timed = DecisionTimes("image-folder", DECISION_S)


@pytest.fixture(scope="module", autouse=True)
def _report_slowest() -> Iterator[None]:
    yield
    _timed.report()


@functools.cache
def encoded(kind: str, size: tuple[int, int] = (W, H), seed: int = 0) -> bytes:
    """A real image file's bytes, written by OpenCV."""
    rng = np.random.default_rng(seed)
    w, h = size
    channels = {"png_grey": 1, "png16_grey": 1, "png_rgba": 4}.get(kind, 3)
    image: NDArray[Any] = rng.integers(0, 256, (h, w, channels), dtype=np.uint8)
    if kind.startswith("png16"):
        image = image.astype(np.uint16) * 257
    if kind == "depth":
        image = rng.integers(0, 5000, (h, w), dtype=np.uint16)
    ext = {"jpg": ".jpg", "bmp": ".bmp", "tif": ".tif"}.get(kind, ".png")
    ok, buf = cv2.imencode(ext, image)
    assert ok
    return buf.tobytes()


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))


def png_claiming(w: int, h: int, bits: int = 8, colour: int = 2) -> bytes:
    """A PNG whose header claims ``w`` x ``h`` pixels, with a few compressed zeros of data."""
    ihdr = struct.pack(">IIBBBBB", w, h, bits, colour, 0, 0, 0)
    idat = zlib.compress(b"\0" * 100_000, 9)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
    )


def jpeg_claiming(w: int, h: int) -> bytes:
    """A real JPEG with its frame header (SOF0) patched to ``w`` x ``h``."""
    raw = bytearray(encoded("jpg"))
    at = raw.index(b"\xff\xc0")
    raw[at + 5 : at + 9] = struct.pack(">HH", min(h, 65535), min(w, 65535))
    return bytes(raw)


def bmp_claiming(w: int, h: int) -> bytes:
    raw = bytearray(encoded("bmp"))
    raw[18:26] = struct.pack("<ii", min(w, 2**31 - 1), -min(h, 2**31 - 1))
    return bytes(raw)


def tiff_claiming(w: int, h: int) -> bytes:
    """A baseline little-endian TIFF header: one IFD with width and height (LONG)."""
    entries = [(256, 4, 1, min(w, 2**32 - 1)), (257, 4, 1, min(h, 2**32 - 1)), (258, 3, 1, 8),
               (259, 3, 1, 1), (262, 3, 1, 1), (273, 4, 1, 200), (277, 3, 1, 1),
               (278, 4, 1, min(h, 2**32 - 1)), (279, 4, 1, 1000)]  # fmt: skip
    ifd = struct.pack("<H", len(entries))
    ifd += b"".join(struct.pack("<HHII", *e) for e in entries) + struct.pack("<I", 0)
    return b"II*\0" + struct.pack("<I", 8) + ifd + b"\0" * 1200


@st.composite
def frame_file(draw: st.DrawFn, base: str) -> tuple[str, Any]:
    """One frame: ``("bytes", data)`` to write, or ``("link" | "folder", target)``."""
    if draw(st.integers(0, 3)):
        return "bytes", encoded(base)
    spoil = draw(st.sampled_from(SPOILS))
    if spoil == "other_size":
        w, h = draw(st.sampled_from([(W + 1, H), (W, H - 2), (H, W), (1, 1), (300, 200)]))
        return "bytes", encoded(base, (w, h))
    if spoil == "kind":
        return "bytes", encoded(draw(st.sampled_from(COLOUR_KINDS)))
    if spoil == "empty":
        return "bytes", b""
    if spoil == "text":
        return "bytes", draw(st.sampled_from([b"not an image\n", b"\x89PNG\r\n", b"BM", b"II*\0"]))
    if spoil == "random_bytes":
        return "bytes", draw(st.binary(min_size=1, max_size=200))
    if spoil == "jpeg_named_png":
        return "bytes", encoded("jpg")
    if spoil == "truncated":
        raw = encoded(base)
        return "bytes", raw[: draw(st.integers(0, len(raw) - 1))]
    if spoil == "flipped":
        flipped = bytearray(encoded(base))
        for _ in range(draw(st.integers(1, 8))):
            flipped[draw(st.integers(0, len(flipped) - 1))] ^= 1 << draw(st.integers(0, 7))
        return "bytes", bytes(flipped)
    if spoil == "zero_size":
        return "bytes", png_claiming(*draw(st.sampled_from([(0, H), (W, 0), (0, 0)])))
    if spoil.endswith("_bomb"):
        w, h = draw(st.sampled_from(BOMB_SIZES))
        maker = {"png": png_claiming, "jpeg": jpeg_claiming, "bmp": bmp_claiming,
                 "tiff": tiff_claiming}[spoil.removesuffix("_bomb")]  # fmt: skip
        return "bytes", maker(w, h)
    return spoil, None  # link, broken_link, link_to_folder, folder


def write_view(folder: Path, files: list[tuple[str, Any]], ext: str, extras: list[str]) -> None:
    folder.mkdir(parents=True)
    for i, (what, data) in enumerate(files):
        path = folder / f"frame_{i:04d}{ext}"
        if what == "bytes":
            path.write_bytes(data)
        elif what == "link":
            target = folder / f"frame_{max(i - 1, 0):04d}{ext}"
            path.symlink_to(target if target != path else folder / "missing.png")
        elif what == "broken_link":
            path.symlink_to(folder / "does_not_exist.png")
        elif what == "link_to_folder":
            path.symlink_to(folder)
        elif what == "folder":
            path.mkdir()
    for extra in extras:
        if extra == "subfolder":
            (folder / "sub").mkdir()
            (folder / "sub" / "frame_9999.png").write_bytes(encoded("png"))
        elif extra == "stray":
            (folder / "notes.txt").write_text("not a frame")
            (folder / ".DS_Store").write_bytes(b"\0\0\0\1Bud1")
        elif extra == "upper_case":
            (folder / "FRAME_9998.PNG").write_bytes(encoded("png"))


@st.composite
def view_spec(draw: st.DrawFn, kinds: tuple[str, ...], count: int) -> dict[str, Any]:
    base = draw(st.sampled_from(kinds))
    if draw(st.integers(0, 4)) == 0:
        count = draw(st.sampled_from([0, 1, count - 1, count + 1]))
    ext = {"jpg": ".jpg", "bmp": ".bmp", "tif": ".tif"}.get(base, ".png")
    return {
        "files": draw(st.lists(frame_file(base), min_size=count, max_size=count)),
        "ext": draw(st.sampled_from([ext, ext, ext, ".PNG", ".jpeg", ".tiff", ".bmp"])),
        "extras": draw(st.lists(st.sampled_from(EXTRAS), max_size=2, unique=True)),
    }


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Callable[[], Path]:
    """A fresh, empty folder per example (Hypothesis runs many in one test call)."""
    root = tmp_path_factory.getbasetemp() / "fuzzed_folders"

    def fresh() -> Path:
        shutil.rmtree(root, ignore_errors=True)
        root.mkdir()
        return root

    return fresh


def check_stereo(left: Path, right: Path) -> str:
    """Open a stereo recording and decode every pair; the outcome."""

    def read() -> int:
        rec = open_recording(str(left), str(right))
        count = 0
        for a, b in rec.pairs():
            assert a.dtype == np.uint8 and a.shape == b.shape == (rec.size[1], rec.size[0], 3)
            count += 1
        assert count == rec.num_frames >= 2
        return count

    try:
        _timed("stereo folders", read)
    except DemoBridgeError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS
        return type(exc).__name__
    return "accepted"


def check_rgbd(colour: Path, depth: Path, intrinsics: Path) -> str:
    """Open an RGB-D recording and decode every colour and depth frame; the outcome."""

    def read() -> None:
        rec = open_rgbd(str(colour), str(depth), intrinsics)
        shapes = {f.shape for f in rec.colour_frames()}
        assert shapes == {(H, W, 3)}
        depths = list(rec.depth_frames(0.1, 5.0))
        assert len(depths) == rec.num_frames and {d.shape for d in depths} == {(H, W)}

    try:
        _timed("RGB-D folders", read)
    except DemoBridgeError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS
        return type(exc).__name__
    return "accepted"


def _intrinsics(path: Path) -> Path:
    path.write_text(f"fx: 30.0\nfy: 30.0\ncx: 16.0\ncy: 12.0\nwidth: {W}\nheight: {H}\n")
    return path


def test_clean_folders_are_accepted(tmp_path: Path) -> None:
    for kind in COLOUR_KINDS:
        spec: dict[str, Any] = {"files": [("bytes", encoded(kind))] * 3, "ext": ".png"}
        write_view(tmp_path / kind / "l", **spec, extras=["stray"])
        write_view(tmp_path / kind / "r", **spec, extras=["subfolder"])
        assert check_stereo(tmp_path / kind / "l", tmp_path / kind / "r") == "accepted", kind
    write_view(tmp_path / "depth", [("bytes", encoded("depth"))] * 3, ".png", [])
    intr = _intrinsics(tmp_path / "intrinsics.yaml")
    assert check_rgbd(tmp_path / "png" / "l", tmp_path / "depth", intr) == "accepted"


@FUZZ
@given(data=st.data())
def test_fuzzed_stereo_folders_open_or_raise_a_project_error(
    work: Callable[[], Path], data: st.DataObject
) -> None:
    root = work()
    count = data.draw(st.integers(2, 4), label="frames")
    left = data.draw(view_spec(COLOUR_KINDS, count), label="left")
    right = data.draw(view_spec(COLOUR_KINDS, count), label="right")
    write_view(root / "left", **left)
    write_view(root / "right", **right)
    event(check_stereo(root / "left", root / "right"))


@FUZZ
@given(data=st.data())
def test_fuzzed_rgbd_folders_open_or_raise_a_project_error(
    work: Callable[[], Path], data: st.DataObject
) -> None:
    root = work()
    count = data.draw(st.integers(2, 4), label="frames")
    colour = data.draw(view_spec(COLOUR_KINDS, count), label="colour")
    depth_kinds = ("depth", "depth", "depth", "png16_grey", "png", "png_grey", "png16")
    depth = data.draw(view_spec(depth_kinds, count), label="depth")
    write_view(root / "colour", **colour)
    write_view(root / "depth", **depth)
    event(check_rgbd(root / "colour", root / "depth", _intrinsics(root / "intrinsics.yaml")))


# Plain regression tests for what the fuzzing found.


def _view(folder: Path, *frames: bytes, ext: str = ".png") -> Path:
    write_view(folder, [("bytes", f) for f in frames], ext, [])
    return folder


@pytest.mark.parametrize(
    ("maker", "ext"),
    [(png_claiming, ".png"), (jpeg_claiming, ".jpg"), (bmp_claiming, ".bmp"),
     (tiff_claiming, ".tif")],
)  # fmt: skip
@pytest.mark.parametrize("size", [(100_000, 100_000), (30_000, 30_000), (4097, 4097)])
def test_a_huge_declared_size_is_refused_before_decoding(
    tmp_path: Path, maker: Callable[[int, int], bytes], ext: str, size: tuple[int, int]
) -> None:
    folder = _view(tmp_path / "v", encoded("png"), maker(*size), ext=ext)
    with pytest.raises(ResourceLimitError, match=r"frame_0001.*max_camera_pixels") as info:
        _timed("bomb", lambda: open_view(str(folder)))
    w, h = (min(v, 65535) for v in size) if maker is jpeg_claiming else size  # 16-bit in JPEG
    assert f"{w}x{h} px" in str(info.value)


@pytest.mark.parametrize("kind", COLOUR_KINDS)
@pytest.mark.parametrize("size", [(W, H), (1, 1), (300, 7)])
def test_the_declared_size_is_the_decoded_size(
    tmp_path: Path, kind: str, size: tuple[int, int]
) -> None:
    path = tmp_path / "frame.png"  # the header, not the name, says what it is
    path.write_bytes(encoded(kind, size))
    assert image_size(path) == size == read_image(path).shape[1::-1]


def test_progressive_jpegs_and_other_tiffs_declare_their_size(tmp_path: Path) -> None:
    image = np.zeros((H, W, 3), np.uint8)
    _, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])
    (tmp_path / "progressive.jpg").write_bytes(buf.tobytes())
    tifffile = pytest.importorskip("tifffile")
    variants: dict[str, dict[str, Any]] = {
        "big_endian": {"byteorder": ">"},
        "bigtiff": {"bigtiff": True},
        "big_endian_bigtiff": {"byteorder": ">", "bigtiff": True},
    }
    for name, options in variants.items():
        tifffile.imwrite(tmp_path / f"{name}.tif", image, photometric="rgb", **options)
    for path in sorted(tmp_path.iterdir()):
        assert image_size(path) == (W, H) == read_image(path).shape[1::-1], path.name


def test_a_huge_first_frame_is_refused_before_decoding(tmp_path: Path) -> None:
    folder = _view(tmp_path / "v", png_claiming(100_000, 100_000), encoded("png"))
    with pytest.raises(ResourceLimitError, match="100000x100000 px"):
        open_view(str(folder))


def test_a_huge_depth_png_is_refused_before_decoding(tmp_path: Path) -> None:
    folder = _view(tmp_path / "d", png_claiming(100_000, 100_000, bits=16, colour=0))
    with pytest.raises(ResourceLimitError, match="max_camera_pixels"):
        open_depth(str(folder))


def test_a_huge_chessboard_image_is_refused_before_decoding(tmp_path: Path) -> None:
    left = _view(tmp_path / "l", *[encoded("png")] * 5, png_claiming(100_000, 100_000))
    right = _view(tmp_path / "r", *[encoded("png")] * 6)
    with pytest.raises(ResourceLimitError, match="max_camera_pixels"):
        calibrate_stereo(str(left), str(right), (9, 6), 0.025)


def test_a_frame_at_the_pixel_limit_is_read(tmp_path: Path) -> None:
    side = int(limits().max_camera_pixels ** 0.5)
    _, buf = cv2.imencode(".png", np.zeros((side, side), np.uint8))
    folder = _view(tmp_path / "v", buf.tobytes(), buf.tobytes())
    assert _timed("pixel limit", lambda: open_view(str(folder))).size == (side, side)


def test_a_frame_of_another_size_in_the_middle_is_named(tmp_path: Path) -> None:
    frames = [encoded("png"), encoded("png", (W + 8, H)), encoded("png")]
    left, right = _view(tmp_path / "l", *frames), _view(tmp_path / "r", *frames)
    rec = open_recording(str(left), str(right))
    with pytest.raises(RecordingError, match=rf"frame_0001.png is {W + 8}x{H} px.*{W}x{H} px"):
        list(rec.pairs())


def test_a_text_file_named_like_an_image_is_named(tmp_path: Path) -> None:
    folder = _view(tmp_path / "v", encoded("png"), b"not an image\n")
    with pytest.raises(RecordingError, match=r"frame_0001.png: not a PNG, JPEG, BMP or TIFF"):
        open_view(str(folder))


@pytest.mark.parametrize("order", [b"II+\x00\x08\x00\x00\x00", b"MM\x00+\x00\x08\x00\x00"])
def test_a_bigtiff_whose_first_directory_lies_past_any_file_is_named(
    tmp_path: Path, order: bytes
) -> None:  # found by `make fuzz`: a seek to 2**63 or more was a bare ValueError
    folder = _view(tmp_path / "v", encoded("png"), order + b"\xff" * 8 + b"\x00" * 16)
    with pytest.raises(RecordingError, match=r"frame_0001.png: not a PNG, JPEG, BMP or TIFF"):
        open_view(str(folder))


@pytest.mark.parametrize("entry", ["folder", "broken_link", "link_to_folder"])
def test_an_entry_that_is_no_file_is_named(tmp_path: Path, entry: str) -> None:
    write_view(tmp_path / "v", [("bytes", encoded("png")), (entry, None)], ".png", [])
    with pytest.raises(RecordingError, match=r"frame_0001.png: not a regular file"):
        open_view(str(tmp_path / "v"))


def test_a_pipe_named_like_an_image_does_not_hang(tmp_path: Path) -> None:
    folder = _view(tmp_path / "v", encoded("png"))
    os.mkfifo(folder / "frame_0001.png")
    outcome: list[BaseException | None] = []

    def run() -> None:
        try:
            open_view(str(folder))
            outcome.append(None)
        except BaseException as exc:  # reported below
            outcome.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(DECISION_S)
    if thread.is_alive():  # unblock the reader so the thread can end
        with open(folder / "frame_0001.png", "wb"):
            pass
        pytest.fail("open_view blocked on a named pipe")
    assert isinstance(outcome[0], RecordingError) and "not a regular file" in str(outcome[0])


def test_too_many_frames_are_refused_before_reading(tmp_path: Path) -> None:
    from demobridge_env.limits import override_limits

    folder = _view(tmp_path / "v", *[encoded("png")] * 4)
    with override_limits(max_frames=3), pytest.raises(ResourceLimitError, match="max_frames"):
        open_view(str(folder))
