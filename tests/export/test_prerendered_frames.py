"""export_rollouts with frames a worker already rendered: used as given, checked first."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demobridge.engine.jobs import SceneService, default_config
from export import ExportError, export_rollouts
from retarget.rollout import Rollout


def _frames(rollout: Rollout, size: int) -> dict[str, np.ndarray]:
    service = SceneService(rollout.env_id, rollout.env_kwargs, default_config())
    try:
        return service.render(rollout, ("front",), (size, size))
    finally:
        service.close()


def test_prerendered_frames_are_the_exporters_own_rendering(
    short_rollouts: list[Rollout], tmp_path: Path
) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    rollout = short_rollouts[0]
    given = _frames(rollout, 64)
    assert given["front"].shape == (rollout.num_steps, 64, 64, 3)
    mine = export_rollouts([rollout], "t/own", tmp_path / "own", ["front"], image_size=(64, 64),
                           progress=False)  # fmt: skip
    theirs = export_rollouts([rollout], "t/given", tmp_path / "given", ["front"],
                             image_size=(64, 64), frames=[given], progress=False)  # fmt: skip
    assert (mine.frames_written, theirs.frames_written) == (rollout.num_steps,) * 2
    a = LeRobotDataset("t/own", root=tmp_path / "own")
    b = LeRobotDataset("t/given", root=tmp_path / "given")
    for t in (0, rollout.num_steps - 1):  # the same pixels went into the same encoder
        fa, fb = a[t]["observation.images.front"], b[t]["observation.images.front"]
        assert float(np.abs(np.asarray(fa) - np.asarray(fb)).max()) < 1e-6


def test_frames_of_the_wrong_shape_or_cameras_are_refused_before_writing(
    short_rollouts: list[Rollout], tmp_path: Path
) -> None:
    rollout = short_rollouts[0]
    good = _frames(rollout, 32)
    bad_size = {"front": good["front"][:, :16]}
    short = {"front": good["front"][:-1]}
    floats = {"front": good["front"].astype(np.float32)}
    for frames, match in (
        (bad_size, r"front frames are uint8 \(12, 16, 32, 3\), need uint8 \(12, 32, 32, 3\)"),
        (short, r"need uint8 \(12, 32, 32, 3\)"),
        (floats, "float32"),
        ({"stereo_left": good["front"]}, r"frames for \['stereo_left'\], cameras \['front'\]"),
    ):
        with pytest.raises(ExportError, match=match):
            export_rollouts([rollout], "t/x", tmp_path / "ds", ["front"], image_size=(32, 32),
                            frames=[frames], progress=False)  # fmt: skip
        assert not (tmp_path / "ds").exists()
    with pytest.raises(ExportError, match="frames for 2 rollouts, exporting 1"):
        export_rollouts([rollout], "t/x", tmp_path / "ds", ["front"], image_size=(32, 32),
                        frames=[good, good], progress=False)  # fmt: skip


def test_export_with_workers_checks_everything_first_then_appends_each_rendered_episode(
    short_rollouts: list[Rollout], tmp_path: Path
) -> None:
    from demobridge.engine.render_jobs import export_with_workers
    from export import UnknownCameraError
    from export.provenance import fingerprint, load_provenance

    with pytest.raises(UnknownCameraError, match="valid cameras"):
        export_with_workers(short_rollouts, "t/w", tmp_path / "ds", ["front", "nope"],
                            workers=1, image_size=(32, 32), progress=False)  # fmt: skip
    assert not (tmp_path / "ds").exists()
    report = export_with_workers(
        short_rollouts, "t/w", tmp_path / "ds", ["front"], workers=1, image_size=(32, 32),
        sources=["a", "b"], progress=False,
    )  # fmt: skip
    assert report.episodes_written == 2
    assert report.frames_written == sum(r.num_steps for r in short_rollouts)
    records = load_provenance(tmp_path / "ds")
    assert [r["source"] for r in records] == ["a", "b"]
    assert [r["fingerprint"] for r in records] == [fingerprint(r) for r in short_rollouts]
