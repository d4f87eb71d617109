"""The README's chain at toy size: generate -> lerobot-train (ACT, diffusion) -> lerobot-eval."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
REPO = "demobridge/mug_on_plate"
TINY = {
    "act": [
        "--policy.chunk_size=10",
        "--policy.n_action_steps=10",
        "--policy.dim_model=64",
        "--policy.dim_feedforward=128",
        "--policy.n_encoder_layers=1",
        "--policy.n_decoder_layers=1",
    ],
    "diffusion": [
        "--policy.crop_shape=null",
        "--policy.horizon=8",
        "--policy.n_action_steps=4",
        "--policy.down_dims=[64,128]",
        "--policy.num_inference_steps=5",
    ],
}


def _run(cmd: list[str], cwd: Path) -> str:
    result = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=cwd, timeout=900)
    out = result.stdout + result.stderr
    assert result.returncode == 0, out[-4000:]
    assert "Traceback" not in out, out[-4000:]
    return out


def _train(policy: str, root: Path, out: Path, cwd: Path) -> Path:
    _run(
        [
            str(BIN / "lerobot-train"),
            f"--dataset.repo_id={REPO}",
            f"--dataset.root={root}",
            f"--policy.type={policy}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.pretrained_backbone_weights=null",  # offline: no ImageNet download
            *TINY[policy],
            "--steps=2",
            "--batch_size=2",
            "--num_workers=0",
            "--save_freq=2",
            "--wandb.enable=false",
            f"--output_dir={out}",
        ],
        cwd,
    )
    model = out / "checkpoints" / "last" / "pretrained_model"
    assert (model / "model.safetensors").is_file()
    return model


@pytest.mark.slow
def test_generate_train_act_and_diffusion_then_eval_in_our_env(tmp_path: Path) -> None:
    root = tmp_path / "dataset"
    generated = _run(
        [
            str(BIN / "demobridge"), "generate", "--task", "mug_on_plate", "--demos", "2",
            "--root", str(root), "--cameras", "front", "--image-size", "64",
        ],
        tmp_path,
    )  # fmt: skip
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 2
    # the summary reports the whole batch, not the last rollout's export
    assert f"wrote 2 episode(s), {info['total_frames']} frames" in generated

    loaded = _run(
        [
            sys.executable, "-c",
            "from lerobot.datasets.lerobot_dataset import LeRobotDataset; "
            f"ds = LeRobotDataset({REPO!r}, root={str(root)!r}); print(len(ds), sorted(ds[0]))",
        ],
        tmp_path,
    )  # fmt: skip
    assert loaded.startswith(f"{info['total_frames']} ")

    act = _train("act", root, tmp_path / "train_act", tmp_path)
    _train("diffusion", root, tmp_path / "train_diffusion", tmp_path)

    out = tmp_path / "eval"
    evaluated = _run(
        [
            str(BIN / "lerobot-eval"),
            "--env.discover_packages_path=export",
            "--env.type=demobridge",
            "--env.task=MugOnPlate-v0",
            "--env.image_size=64",
            "--env.episode_length=20",
            f"--policy.path={act}",
            "--policy.device=cpu",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--eval.use_async_envs=false",
            f"--output_dir={out}",
        ],
        tmp_path,
    )
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1
    assert re.search(r"'pc_success': \d", evaluated)
