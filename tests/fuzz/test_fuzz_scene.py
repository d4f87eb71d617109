"""Fuzzing the scene loader: every mutated scene file loads (then compiles, and for some builds
an env that resets and steps with finite observations) or raises a DemoBridgeError.

Budget: ``DEMOBRIDGE_FUZZ_EXAMPLES`` examples per test (default 150, a fixed seed); ``make
fuzz`` raises it. Minimal failing inputs found are kept in ``regressions/scene/`` and replayed
by ``test_scene_regressions_load_or_raise_a_project_error``. ``--hypothesis-show-statistics``
prints the outcome counts (accepted / project error by class).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from yaml_mutations import fuzz_deadline, fuzz_examples, hostile_yaml

from demobridge_env.errors import DemoBridgeError
from demobridge_env.scene.compiler import compile_scene
from demobridge_env.scene.loader import load_scene, save_scene, scene_to_dict
from demobridge_env.scene.spec import SceneSpec

REGRESSIONS = Path(__file__).parent / "regressions" / "scene"
EXAMPLES = fuzz_examples(150)
# max_problems_listed (50) lines of a path, a key and a value shortened to max_value_chars.
MAX_MESSAGE_CHARS = 50 * 600
# A small scene with what the mug scene lacks: a mesh part, q_init, lookat and stereo cameras.
SMALL_SCENE = """\
format_version: 1
name: small
table: {size_xy_m: [1.2, 0.8], height_m: 0.0, center_xy_m: [0.45, 0.0]}
robot: {base: {position: [0, 0, 0]}, q_init: [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7]}
objects:
  - name: block
    parts:
      - {type: mesh, mesh: block.obj, collision_mesh: block.stl, scale: [1.0, 1.0, 0.5]}
      - {type: capsule, size: [0.01, 0.02], pose: {position: [0, 0, 0.03]}}
    pose: {position: [0.5, 0.1, 0.02], quat_wxyz: [1, 0, 0, 0]}
    mass_kg: 0.2
  - {name: ball, shape: {type: sphere, size: [0.03]}, pose: {position: [0.4, -0.2, 0.03]},
     mass_kg: 0.05, graspable: false, rgba: [0, 0, 1, 1]}
cameras:
  - {name: front, pose: {position: [1.4, 0, 0.6], lookat: [0.5, 0, 0.1]}, width: 64, height: 48}
  - {name: pair, kind: stereo, baseline_m: 0.1, pose: {position: [0.5, -0.9, 0.6]}}
"""


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("fuzz_scene")
    block = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    block.export(folder / "block.obj")
    block.export(folder / "block.stl")
    return folder


@pytest.fixture(scope="module")
def seeds(scene_dir: Path) -> dict[str, dict[str, Any]]:
    """Valid scenes as parsed YAML, their mesh paths relative to ``scene_dir``."""
    from tasks.mug_on_plate import MugOnPlate

    folder = scene_dir
    (folder / "small.yaml").write_text(SMALL_SCENE)
    save_scene(MugOnPlate().scene(), folder / "mug.yaml")
    return {
        "mug_on_plate": scene_to_dict(load_scene(folder / "mug.yaml"), base_dir=folder),
        "small": scene_to_dict(load_scene(folder / "small.yaml"), base_dir=folder),
    }


def _check_env(spec: SceneSpec) -> None:
    from demobridge_env.env import DemoBridgeEnv
    from demobridge_env.task import SceneOnlyTask

    env = DemoBridgeEnv(SceneOnlyTask(spec))
    try:
        obs, _ = env.reset(seed=0)
        space = env.action_space
        obs, *_ = env.step(((space.low + space.high) / 2).astype(space.dtype))
        for key, value in _leaves(obs):
            assert np.all(np.isfinite(value)), f"observation {key} is not finite"
    finally:
        env.close()


def _leaves(obs: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(obs, dict):
        for key, value in obs.items():
            yield from _leaves(value, f"{prefix}{key}.")
    else:
        yield prefix, obs


def check_scene_file(path: Path, env_check: bool = False) -> str:
    """Load (and compile) one scene file; the outcome, or the non-project exception raised."""
    try:
        spec = load_scene(path)
    except DemoBridgeError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS  # problems capped, values shortened
        return f"load: {type(exc).__name__}"
    try:
        compiled = compile_scene(spec)
    except DemoBridgeError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS
        return f"compile: {type(exc).__name__}"
    assert compiled.model.nbody > 1
    if env_check:
        _check_env(spec)
    return "accepted"


@settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    suppress_health_check=[HealthCheck.too_slow],
)
@given(data=st.data())
def test_mutated_scene_loads_or_raises_a_project_error(
    scene_dir: Path, seeds: dict[str, dict[str, Any]], data: st.DataObject
) -> None:
    name = data.draw(st.sampled_from(sorted(seeds)), label="seed")
    raw = data.draw(hostile_yaml(seeds[name]), label="yaml")
    path = scene_dir / "fuzzed.yaml"
    path.write_bytes(raw)
    env_check = data.draw(st.integers(0, 2), label="env") == 0
    event(check_scene_file(path, env_check=env_check))


@pytest.mark.parametrize(
    "path", sorted(REGRESSIONS.glob("*.yaml")), ids=lambda p: p.name
)  # fmt: skip
def test_scene_regressions_load_or_raise_a_project_error(path: Path) -> None:
    check_scene_file(path)


def test_regression_corpus_is_not_empty() -> None:
    assert len(list(REGRESSIONS.glob("*.yaml"))) >= 10
