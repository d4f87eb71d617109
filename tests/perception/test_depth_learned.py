"""The learned stereo backend (``depth.backend: mccnn``), its SGM and its benchmark."""

import importlib.util
import subprocess
import sys
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from perception.config import DepthConfig
from perception.depth import DEPTH_BACKENDS, make_depth_backend
from perception.depth.sgm import aggregate, consistent, right_winner, sgm_disparity, subpixel
from perception.errors import PerceptionError

HAS_STEREO_EXTRA = all(importlib.util.find_spec(m) for m in ("onnxruntime", "mc_cnn"))
needs_extra = pytest.mark.skipif(
    not HAS_STEREO_EXTRA,
    reason="the stereo extra is not installed (pip install 'demobridge[stereo]')",
)


def _textured_pair(shift: int, size: tuple[int, int] = (120, 160)) -> tuple[np.ndarray, ...]:
    """Smoothed noise and the same noise seen ``shift`` px further left: one frontal plane."""
    import cv2

    h, w = size
    rng = np.random.default_rng(1)
    tex = cv2.GaussianBlur((rng.random((h, w + shift)) * 255).astype(np.uint8), (0, 0), 1.0)
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX)
    left, right = tex[:, :w], tex[:, shift : shift + w]  # right[x - shift] = left[x]
    return np.dstack([left] * 3).copy(), np.dstack([right] * 3).copy()


def _naive_sgm(cost: np.ndarray, p1: float, p2: float, paths: int) -> np.ndarray:
    """Hirschmüller's recursion pixel by pixel, one direction at a time (the reference)."""
    h, w, n = cost.shape
    dirs = [(0, 1), (0, -1), (1, 0), (-1, 0)]
    if paths == 8:
        dirs += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    total = np.zeros(cost.shape, np.float64)
    for dy, dx in dirs:
        path = np.zeros(cost.shape, np.float64)
        for y in range(h) if dy >= 0 else range(h - 1, -1, -1):
            for x in range(w) if dx >= 0 else range(w - 1, -1, -1):
                py, px = y - dy, x - dx
                if not (0 <= py < h and 0 <= px < w):
                    path[y, x] = cost[y, x]
                    continue
                prev = path[py, px]
                low = prev.min()
                for k in range(n):
                    options = [prev[k], low + p2]
                    options += [prev[k - 1] + p1] if k > 0 else []
                    options += [prev[k + 1] + p1] if k < n - 1 else []
                    path[y, x, k] = cost[y, x, k] + min(options) - low
        total += path
    return total


def test_unknown_backend_names_the_valid_ones() -> None:
    assert {"sgbm", "mccnn"} <= set(DEPTH_BACKENDS)
    with pytest.raises(PerceptionError, match=r"unknown depth backend 'raft'; valid: sgbm, mccnn"):
        make_depth_backend(DepthConfig(backend=cast(Any, "raft")))


def test_config_file_rejects_an_unknown_backend(tmp_path: Path) -> None:
    from demobridge_env.configfile import load_dataclass
    from demobridge_env.errors import InvalidConfigError

    path = tmp_path / "perception.yaml"
    path.write_text("format_version: 1\ndepth:\n  backend: raft\n")
    from perception.config import PerceptionConfig

    with pytest.raises(InvalidConfigError, match=r"'sgbm', 'mccnn'"):
        load_dataclass(PerceptionConfig, path)


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"mccnn_paths": 6}, "mccnn_paths must be 4 or 8"),
        ({"mccnn_p1": 0.0}, "mccnn_p1 must be > 0"),
        ({"mccnn_p1": 1.0, "mccnn_p2": 0.5}, "mccnn_p2"),
    ],
)
def test_mccnn_settings_are_checked(fields: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DepthConfig(**fields)


@pytest.mark.parametrize(
    "modules, named", [(["onnxruntime"], "onnxruntime"), (["mc_cnn", "mc_cnn.weights"], "mccnn")]
)
def test_mccnn_without_its_extra_names_the_install(
    monkeypatch: pytest.MonkeyPatch, modules: list[str], named: str
) -> None:
    for module in modules:  # None in sys.modules: the import fails as if not installed
        monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(PerceptionError, match=r"pip install 'demobridge\[stereo\]'") as info:
        make_depth_backend(DepthConfig(backend="mccnn"))
    assert named in str(info.value)


def test_the_registry_imports_no_learned_framework() -> None:
    code = (
        "import sys; import perception.depth, perception.depth.mccnn, perception.depth.bench; "
        "heavy = [m for m in ('onnxruntime', 'mc_cnn', 'torch') if m in sys.modules]; "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[2])


@pytest.mark.parametrize("paths", [4, 8])
def test_vectorised_sgm_matches_the_pixel_recursion(paths: int) -> None:
    cost = np.random.default_rng(paths).random((5, 7, 4)).astype(np.float32)
    np.testing.assert_allclose(
        aggregate(cost, 0.3, 1.1, paths), _naive_sgm(cost, 0.3, 1.1, paths), rtol=1e-5, atol=1e-5
    )


def test_right_winner_reads_the_sheared_volume() -> None:
    volume = np.random.default_rng(3).random((3, 9, 4)).astype(np.float32)
    brute = np.zeros((3, 9), np.intp)
    for y in range(3):
        for xr in range(9):
            costs = [volume[y, xr + d, d] if xr + d < 9 else np.inf for d in range(4)]
            brute[y, xr] = int(np.argmin(costs))
    np.testing.assert_array_equal(right_winner(volume), brute)


def test_left_right_check_and_subpixel() -> None:
    left = np.array([[0, 1, 2, 2, 5]])
    right = np.array([[0, 2, 2, 0, 0]])
    # x=1: 1 vs right[0]=0 ok at 1 px; x=2: 2 vs right[0]=0 fails; x=3: 2 vs right[1]=2;
    # x=4: 5 points outside the image
    np.testing.assert_array_equal(consistent(left, right, 1), [[True, True, False, True, False]])
    d = np.arange(8, dtype=np.float32)
    volume = ((d - 3.3) ** 2)[None, None, :].astype(np.float32)  # a parabola, vertex at 3.3
    assert subpixel(volume, np.array([[3]]))[0, 0] == pytest.approx(3.3, abs=1e-4)
    assert subpixel(volume, np.array([[0]]))[0, 0] == 0.0  # no neighbour on one side


def test_sgm_recovers_a_planted_disparity_from_a_noisy_cost() -> None:
    rng = np.random.default_rng(0)
    cost = rng.random((20, 40, 12)).astype(np.float32)
    cost[:, :, 5] -= 0.4  # the true disparity is slightly cheaper everywhere
    disp = sgm_disparity(cost, 0.05, 0.5)
    assert np.nanmedian(np.abs(disp[:, 10:] - 5.0)) < 0.5
    assert np.isfinite(disp[:, 10:]).mean() > 0.9


@needs_extra
def test_mccnn_recovers_a_constant_shift() -> None:
    left, right = _textured_pair(12)
    config = DepthConfig(backend="mccnn", num_disparities=32)
    disp = make_depth_backend(config).disparity(left, right)
    assert disp.shape == left.shape[:2] and disp.dtype == np.float32
    core = disp[8:-8, 24:-8]  # away from the left band no right pixel can match
    close = np.abs(core - 12.0) <= 1.0
    assert close.mean() > 0.9, f"{close.mean():.2f} within 1 px"


@needs_extra
def test_mccnn_refuses_views_of_different_sizes() -> None:
    left, right = _textured_pair(4)
    with pytest.raises(PerceptionError, match="differ in size"):
        make_depth_backend(DepthConfig(backend="mccnn", num_disparities=16)).disparity(
            left, right[:, :-2]
        )


def test_bench_verdict_needs_accuracy_on_both_pairs_and_time() -> None:
    from perception.depth.bench import verdict

    def rows(s: float, m: float) -> dict[str, Any]:
        return {
            "sgbm": {"bad2_valid": s, "bad2_all": s, "time_s": 1.0},
            "mccnn": {"bad2_valid": m, "bad2_all": m, "time_s": 2.0},
        }

    wins = verdict(
        {"aloe": rows(0.1, 0.05), "motorcycle": rows(0.1, 0.05), "aloe_640x480": rows(0, 0)}
    )
    assert wins["mccnn_default"] is True
    loses = verdict(
        {"aloe": rows(0.1, 0.05), "motorcycle": rows(0.1, 0.2), "aloe_640x480": rows(0, 0)}
    )
    assert loses["mccnn_default"] is False
    slow = rows(0, 0)
    slow["mccnn"]["time_s"] = 4.0
    assert (
        verdict({"aloe": rows(1, 0), "motorcycle": rows(1, 0), "aloe_640x480": slow})[
            "mccnn_default"
        ]
        is False
    )


def test_bench_half_crop_of_aloe(shared_data: Path) -> None:
    from perception.bench_stereo import aloe_pair
    from perception.depth.bench import half_crop

    pair = aloe_pair(shared_data)
    if pair is None:
        pytest.skip(f"no Middlebury Aloe pair under {shared_data}/stereo/opencv")
    left, right, gt = half_crop(pair)
    assert left.shape == right.shape == (480, 640, 3) and gt.shape == (480, 640)
    assert 0.9 < np.isfinite(gt).mean() and np.nanmax(gt) < 128  # fits a 128 px search


@pytest.mark.slow
@needs_extra
def test_mccnn_on_aloe_640x480_is_accurate(shared_data: Path) -> None:
    from perception.bench_stereo import aloe_pair
    from perception.depth.bench import half_crop, measure

    pair = aloe_pair(shared_data)
    if pair is None:
        pytest.skip(f"no Middlebury Aloe pair under {shared_data}/stereo/opencv")
    config = DepthConfig(backend="mccnn", num_disparities=128, min_texture=4.0)
    row = measure(config, half_crop(pair), runs=1)
    assert row["bad2_valid"] < 0.06  # 3.3% measured (Aloe is held out from the tuning)
    assert row["density"] > 0.7  # 77% measured
