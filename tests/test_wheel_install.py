"""A wheel built from the repo, installed in a clean venv outside it, can gym.make every env."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import os, pathlib, tempfile
    os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym
    import demobridge_env
    from demobridge_env.scene.loader import save_scene
    from tasks.mug_on_plate import MugOnPlate

    assert "site-packages" in demobridge_env.__file__, demobridge_env.__file__
    scene = pathlib.Path(tempfile.mkdtemp()) / "scene.yaml"
    save_scene(MugOnPlate().scene(), scene)
    for env_id in demobridge_env.ENV_IDS:
        kwargs = {"scene": scene} if env_id.endswith("Scene-v0") else {}
        env = gym.make(env_id, **kwargs)
        obs, info = env.reset(seed=0)
        env.step(env.action_space.sample())
        print("ok", env_id, obs["agent_pos"].shape)
    """
)


@pytest.mark.slow
def test_wheel_installs_and_makes_every_env(tmp_path: Path) -> None:
    wheel_dir = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheel_dir), "."],
        cwd=REPO_ROOT,
        check=True,
    )
    (wheel,) = wheel_dir.glob("demobridge-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run(
        [
            str(py),
            "-m",
            "pip",
            "install",
            "-q",
            "-c",
            str(REPO_ROOT / "constraints.txt"),
            str(wheel),
        ],
        check=True,
    )
    result = subprocess.run(
        [str(py), "-c", SCRIPT], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    for env_id in ("MugOnPlate-v0", "CupStack-v0", "PourMilk-v0", "Scene-v0"):
        assert f"ok demobridge/{env_id}" in result.stdout
