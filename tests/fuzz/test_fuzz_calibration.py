"""Fuzzed camera files: a stereo calibration (full or rectified) and RGB-D intrinsics either
load or raise the project's own error, never a crash, whatever the YAML holds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from yaml_mutations import fuzz_deadline, fuzz_examples, hostile_yaml

from demobridge_env.errors import DemoBridgeError
from perception.calibration import load_calibration
from perception.rgbd import load_intrinsics

EXAMPLES = fuzz_examples(200)
K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
SEEDS: dict[str, tuple[Any, dict[str, Any]]] = {
    "full calibration": (
        load_calibration,
        {
            "K1": K, "D1": [0.0] * 5, "K2": K, "D2": [0.0] * 5,
            "R": np.eye(3).tolist(), "T": [-0.06, 0.0, 0.0], "size": [640, 480],
        },
    ),
    "rectified calibration": (
        load_calibration,
        {"focal_px": 500.0, "cx_px": 320.0, "cy_px": 240.0, "baseline_m": 0.06,
         "image_width": 640, "image_height": 480},
    ),
    "intrinsics": (
        load_intrinsics,
        {"fx": 514.7, "fy": 514.7, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480,
         "depth_scale_m": 0.001, "D": [0.0] * 5},
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_the_seeds_load(tmp_path: Path, name: str) -> None:
    import yaml

    reader, seed = SEEDS[name]
    path = tmp_path / "camera.yaml"
    path.write_text(yaml.safe_dump(seed))
    reader(path)


@settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    suppress_health_check=[HealthCheck.too_slow],
)
@given(data=st.data())
def test_mutated_camera_file_loads_or_raises_a_project_error(
    tmp_path_factory: pytest.TempPathFactory, data: st.DataObject
) -> None:
    name = data.draw(st.sampled_from(sorted(SEEDS)), label="file")
    reader, seed = SEEDS[name]
    path = tmp_path_factory.getbasetemp() / "fuzzed_camera.yaml"
    path.write_bytes(data.draw(hostile_yaml(seed), label="yaml"))
    try:
        reader(path)
    except DemoBridgeError as exc:
        assert len(str(exc)) < 20_000
        event(f"{name}: project error")
    else:
        event(f"{name}: accepted")


def test_an_alias_bomb_is_refused_quickly(tmp_path: Path) -> None:
    lines = ['a: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for i in range(1, 12):
        lines.append(
            f"{chr(97 + i)}: &{chr(97 + i)} [*{chr(96 + i)}, *{chr(96 + i)}, *{chr(96 + i)}]"
        )
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\nfx: *l\n")
    for reader in (load_calibration, load_intrinsics):
        with pytest.raises(DemoBridgeError):
            reader(path)
