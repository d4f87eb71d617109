"""``demobridge generate``: validated rollouts are exported, failures are reported and skipped."""

from __future__ import annotations

from dataclasses import replace

import pytest

from demobridge.cli import main
from demobridge_env.demo_io import save_demo
from tasks.synthetic.demos import noisy_synthetic_demo

pytest.importorskip("lerobot")


@pytest.mark.slow
def test_generate_exports_validated_rollouts_and_skips_failures(tmp_path, capsys):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    demo_dir = tmp_path / "demos"
    demo_dir.mkdir()
    good, _ = noisy_synthetic_demo("mug_on_plate", 0)
    far = {k: v.copy() for k, v in good.object_poses.items()}
    far["mug"][:, 0] += 0.5  # beyond the robot's reach: this one must fail and be skipped
    bad = replace(good, object_poses=far, hand_keypoints=good.hand_keypoints + [0.5, 0, 0])
    save_demo(good, demo_dir / "a_good.npz")
    save_demo(bad, demo_dir / "b_unreachable.npz")
    root = tmp_path / "dataset"
    code = main(
        ["generate", "--task", "mug_on_plate", "--demos", "2", "--demo-dir", str(demo_dir),
         "--root", str(root), "--repo-id", "test/generate", "--image-size", "64"]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert "1/2 demonstrations exported" in out
    assert "skipped" in out and "b_unreachable.npz" in out
    dataset = LeRobotDataset("test/generate", root=root)
    assert dataset.meta.total_episodes == 1
    assert dataset.meta.total_frames > 100
