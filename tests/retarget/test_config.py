"""PlannerConfig loads configs/planner.yaml and rejects bad values and unknown keys."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from demobridge_env.errors import InvalidConfigError
from demobridge_env.paths import configs_dir
from retarget.planner.config import PlannerConfig


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "planner.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def shipped() -> dict:
    return yaml.safe_load((configs_dir() / "planner.yaml").read_text())


def test_shipped_config_loads_with_its_values() -> None:
    data = shipped()
    cfg = PlannerConfig.load()
    assert cfg.knots == data["knots"]
    assert cfg.weights.slack == data["weights"]["slack"]
    assert cfg.route.time_budget_s == data["route"]["time_budget_s"]


def test_unknown_keys_are_all_reported(tmp_path: Path) -> None:
    data = shipped()
    data["knotz"] = 3
    data["weights"]["smoothnes"] = 1.0
    with pytest.raises(InvalidConfigError) as err:
        PlannerConfig.load(write(tmp_path, data))
    message = str(err.value)
    assert "knotz" in message and "smoothnes" in message and "valid keys" in message


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("taper_knots", 0, "taper_knots must be in"),
        ("knots", 2, "knots must be >= 3"),
        ("grasp_clearance_m", 0.5, "must not exceed"),
    ],
)
def test_invalid_values_name_the_problem(
    tmp_path: Path, key: str, value: float, match: str
) -> None:
    data = shipped()
    data[key] = value
    with pytest.raises(InvalidConfigError, match=match):
        PlannerConfig.load(write(tmp_path, data))


def test_wrong_format_version_is_rejected(tmp_path: Path) -> None:
    data = shipped()
    data["format_version"] = 2
    with pytest.raises(InvalidConfigError, match="format_version"):
        PlannerConfig.load(write(tmp_path, data))
