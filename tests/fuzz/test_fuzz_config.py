"""Fuzzing the config loader: every mutated ``configs/*.yaml`` loads into its dataclass or
raises a DemoBridgeError (``InvalidConfigError`` or ``ResourceLimitError``).

Budget: ``DEMOBRIDGE_FUZZ_EXAMPLES`` examples (default 150, a fixed seed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from yaml_mutations import fuzz_deadline, fuzz_examples, hostile_yaml

from demobridge_env.configfile import load_dataclass
from demobridge_env.errors import DemoBridgeError, InvalidConfigError, ResourceLimitError
from demobridge_env.limits import override_limits
from demobridge_env.paths import configs_dir
from perception.config import PerceptionConfig
from retarget.coordinator.config import CoordinatorConfig
from retarget.grasps.config import GraspConfig
from retarget.hand_gripper import HandGripperConfig
from retarget.planner.config import PlannerConfig

CONFIGS: dict[str, type] = {
    "coordinator.yaml": CoordinatorConfig,
    "grasps.yaml": GraspConfig,
    "planner.yaml": PlannerConfig,
    "hand_gripper.yaml": HandGripperConfig,
    "perception.yaml": PerceptionConfig,
}
EXAMPLES = fuzz_examples(150)


def test_every_config_file_has_a_fuzzed_dataclass() -> None:
    assert sorted(p.name for p in configs_dir().glob("*.yaml")) == sorted(CONFIGS)


@pytest.fixture(scope="module")
def seeds() -> dict[str, Any]:
    return {name: yaml.safe_load((configs_dir() / name).read_text()) for name in CONFIGS}


@settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    suppress_health_check=[HealthCheck.too_slow],
)
@given(data=st.data())
def test_mutated_config_loads_or_raises_a_project_error(
    tmp_path_factory: pytest.TempPathFactory, seeds: dict[str, Any], data: st.DataObject
) -> None:
    name = data.draw(st.sampled_from(sorted(CONFIGS)), label="config")
    path = tmp_path_factory.getbasetemp() / f"fuzzed_{name}"
    path.write_bytes(data.draw(hostile_yaml(seeds[name]), label="yaml"))
    try:
        load_dataclass(CONFIGS[name], path)
    except DemoBridgeError as exc:
        assert len(str(exc)) < 20_000  # problems capped, values shortened
        event(f"project error: {type(exc).__name__}")
    else:
        event("accepted")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "config.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("format_version: 1.0\n", "format_version must be the integer 1, got 1.0"),
        ("format_version: true\n", "format_version must be the integer 1, got True"),
        ("format_version: 1\n? [a]\n: 1\n", "unhashable key"),
        ("format_version: 1\nknots: " + "9" * 400 + "\n", "knots: expected an integer within"),
        ("format_version: 1\nclearance_m: .nan\n", "clearance_m: expected a finite number"),
        ("format_version: 1\nclearance_m: 2001-02-30\n", "cannot read this timestamp value"),
        ("format_version: 1\nsqp: " + "[" * 500 + "]" * 500 + "\n", "max_nesting_depth"),
    ],
)
def test_hostile_planner_config_is_a_project_error(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(DemoBridgeError, match=message.replace("[", r"\[")):
        load_dataclass(PlannerConfig, _write(tmp_path, text))


def test_config_alias_bomb_is_refused(tmp_path: Path) -> None:
    lines = ["format_version: 1", 'a0: &a0 ["lol"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]
    with pytest.raises(ResourceLimitError, match="max_yaml_aliases"):
        load_dataclass(PlannerConfig, _write(tmp_path, "\n".join(lines)))


def test_config_file_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "format_version: 1\n" + "#" * 200)
    with override_limits(max_config_file_bytes=100), pytest.raises(
        ResourceLimitError, match="max_config_file_bytes"
    ):  # fmt: skip
        load_dataclass(PlannerConfig, path)
    with pytest.raises(DemoBridgeError, match="/dev/zero"):
        load_dataclass(PlannerConfig, Path("/dev/zero"))


def test_config_problems_are_capped(tmp_path: Path) -> None:
    keys = "\n".join(f"k{i}: 1" for i in range(100))
    with override_limits(max_problems_listed=5), pytest.raises(InvalidConfigError) as info:
        load_dataclass(PlannerConfig, _write(tmp_path, "format_version: 1\n" + keys))
    assert str(info.value).count("unknown key") == 5
    assert "... and 95 more problem(s)" in str(info.value)


def test_tuple_and_literal_fields_are_checked_before_the_dataclass(tmp_path: Path) -> None:
    for body, message in [
        ("offset_position_m: [0, 0]", "offset_position_m: expected 3 numbers, got 2"),
        ("offset_position_m: [0, 0, x]", r"offset_position_m: \[2\]: expected a number"),
        ("handedness: both", "handedness: expected one of 'right', 'left', got 'both'"),
    ]:
        with pytest.raises(InvalidConfigError, match=message):
            load_dataclass(HandGripperConfig, _write(tmp_path, f"format_version: 1\n{body}\n"))
    config = load_dataclass(CoordinatorConfig, configs_dir() / "coordinator.yaml")
    assert isinstance(config.retries.pause_raise_m, tuple)
