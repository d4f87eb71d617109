"""The policy benchmark's data: K source demos retargeted, and their augmented variants.

Everything goes through the project store in the benchmark's folder, as ``generate`` and
``augment`` record it: started again, a benchmark redoes only the runs it had not finished,
and a larger N only adds the variants a smaller one lacked (variant ``k`` of a demo is the
same whatever N asked for it).

    <out>/demobridge.db, demos/, runs/   the store
    <out>/source_demos/*.npz              the K source demos (synthetic, or copies of files)
    <out>/data/source                     LeRobot dataset: the source demos retargeted
    <out>/data/augmented                  LeRobot dataset: their validated variants
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

from demobridge.store import Store
from demobridge_env.demo_io import load_demo, save_demo
from demobridge_env.errors import DemoBridgeError
from tasks.synthetic.demos import noisy_synthetic_demo

SOURCE_SEED_BASE = 700  # synthetic source demo i of benchmark seed s: 1000 * (700 + s) + i


@dataclass(frozen=True)
class BenchData:
    out: Path
    task: str
    seed: int
    workers: int = 1
    match_env: bool = True

    @property
    def source_root(self) -> Path:
        return self.out / "data" / "source"

    @property
    def augmented_root(self) -> Path:
        return self.out / "data" / "augmented"

    def source_demos(self, count: int, files: list[Path] | None) -> list[Path]:
        """The K source demo files: the user's (copied in, so the store owns its inputs) or
        synthetic human demos of the task, each with its own seed."""
        folder = self.out / "source_demos"
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for i in range(count):
            path = folder / f"source_{i:03d}.npz"
            if not path.is_file():
                if files:
                    load_demo(files[i])  # a bad file is refused here, naming it
                    shutil.copyfile(files[i], path)
                else:
                    seed = 1000 * (SOURCE_SEED_BASE + self.seed) + i
                    save_demo(noisy_synthetic_demo(self.task, seed)[0], path)
            paths.append(path)
        return paths

    def retarget_sources(self, store: Store, demos: list[Path]) -> int:
        """Retarget the source demos into the source dataset; the number exported."""
        from demobridge.generate import generate

        generate(
            self.task, len(demos), self.seed, self.source_root, f"bench/{self.task}_source",
            [], demo_dir=demos[0].parent, workers=self.workers, store=store,
        )  # fmt: skip
        return dataset_episodes(store, self.source_root).__len__()

    def augment(self, store: Store, demos: list[Path], total: int) -> dict[str, object]:
        """Variants 0..ceil(total / K) - 1 of every source demo, validated and exported."""
        from demobridge.augment_cli import augment

        args = argparse.Namespace(
            scene=self.task, demo=[str(p) for p in demos],
            variants=math.ceil(total / len(demos)), seed=self.seed, root=str(self.augmented_root),
            repo_id=f"bench/{self.task}_augmented", cameras=[], image_size=224, resume=True,
            move_support=False, distractors=0, distractor_meshes=None, yaw_deg=180.0,
            match_env=self.match_env, workers=self.workers, ray_address=None,
        )  # fmt: skip
        return augment(args, store)


def dataset_episodes(store: Store, root: Path) -> list[tuple[int, str, int]]:
    """(episode index, source demo name, variant index) of every episode the store recorded
    in the dataset at ``root``; the variant index is -1 for a source demo's own run."""
    row = store.conn.execute(
        "SELECT id FROM datasets WHERE root = ?", (str(Path(root).resolve()),)
    ).fetchone()
    if row is None:
        return []
    rows = store.conn.execute(
        "SELECT e.episode_index, d.name, d.params, p.name AS parent FROM episodes e "
        "JOIN runs r ON r.id = e.run_id JOIN demos d ON d.id = r.demo_id "
        "LEFT JOIN demos p ON p.id = d.parent_id WHERE e.dataset_id = ? "
        "ORDER BY e.episode_index",
        (int(row["id"]),),
    )
    out = []
    for r in rows:
        params = json.loads(r["params"] or "{}")
        index = params.get("variant", {}).get("index", -1)
        out.append((int(r["episode_index"]), str(r["parent"] or r["name"]), int(index)))
    return out


def first_variants(episodes: list[tuple[int, str, int]], total: int, sources: int) -> list[int]:
    """The episodes of variants ``0..ceil(total / sources) - 1`` of each source demo: the
    same episodes for the same N however the dataset grew, at most ``total`` of them."""
    per = math.ceil(total / sources)
    chosen = sorted(
        ((index, source, ep) for ep, source, index in episodes if 0 <= index < per),
    )
    if not chosen:
        raise DemoBridgeError(f"no validated variants to train on for N={total}")
    return [ep for _, _, ep in chosen[:total]]
