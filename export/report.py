"""``ExportReport``: what one export call wrote, and the sum of several calls into one dataset."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from export.errors import ExportError


@dataclass(frozen=True)
class ExportReport:
    """What one export call did. Sizes in bytes, times in seconds."""

    repo_id: str
    root: Path
    fps: int
    cameras: tuple[str, ...]
    episodes_written: int
    frames_written: int
    episodes_skipped: int  # already in the dataset (same rollout fingerprint); resume only
    total_episodes: int
    total_frames: int
    wall_time_s: float
    bytes_written: int
    dataset_bytes: int

    @property
    def frames_per_s(self) -> float:
        return self.frames_written / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def bytes_per_rollout_minute(self) -> float:
        """Bytes written per minute of rollout time (frames / fps)."""
        minutes = self.frames_written / self.fps / 60.0
        return self.bytes_written / minutes if minutes > 0 else float("nan")

    def summary(self) -> str:
        lines = [
            f"wrote {self.episodes_written} episode(s), {self.frames_written} frames "
            f"to {self.root} (repo_id {self.repo_id})",
            f"  dataset now: {self.total_episodes} episodes, {self.total_frames} frames, "
            f"{self.dataset_bytes / 1e6:.1f} MB",
        ]
        if self.episodes_skipped:
            lines.append(f"  skipped {self.episodes_skipped} rollout(s) already in the dataset")
        if self.frames_written:
            lines.append(
                f"  {self.wall_time_s:.1f} s, {self.frames_per_s:.1f} frames/s, "
                f"{self.bytes_per_rollout_minute / 1e6:.2f} MB per minute of rollout"
            )
        lines.append(
            "  load: from lerobot.datasets.lerobot_dataset import LeRobotDataset; "
            f"LeRobotDataset({self.repo_id!r}, root={str(self.root)!r})"
        )
        return "\n".join(lines)


def combine_reports(reports: Sequence[ExportReport]) -> ExportReport:
    """One report for consecutive export calls into one dataset (``demobridge generate``
    exports each rollout as it is validated): counts, times and bytes add up, the dataset
    totals are the last call's."""
    if not reports:
        raise ExportError("no export reports to combine")
    last = reports[-1]
    return dataclasses.replace(
        last,
        episodes_written=sum(r.episodes_written for r in reports),
        frames_written=sum(r.frames_written for r in reports),
        episodes_skipped=sum(r.episodes_skipped for r in reports),
        wall_time_s=sum(r.wall_time_s for r in reports),
        bytes_written=sum(r.bytes_written for r in reports),
    )
