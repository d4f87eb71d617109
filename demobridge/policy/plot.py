"""The learning curve: success against the number of training episodes, with the baselines."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_curve(result: dict[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    curve = sorted((r for r in rows if r["kind"] == "augmented"), key=lambda r: r["n"])
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    if curve:
        n = [r["train_episodes"] for r in curve]
        rate = [r["success_rate"] for r in curve]
        err = [[r["success_rate"] - r["ci95"][0] for r in curve],
               [r["ci95"][1] - r["success_rate"] for r in curve]]  # fmt: skip
        ax.errorbar(n, rate, yerr=err, marker="o", capsize=4, label="augmented")
        ax.set_xscale("log")
    styles = {"source": ("tab:orange", "source demos only"), "replay": ("tab:gray", "replay")}
    for r in rows:
        if r["kind"] in styles:
            colour, label = styles[r["kind"]]
            ax.axhline(r["success_rate"], color=colour, linestyle="--", label=label)
            ax.axhspan(*r["ci95"], color=colour, alpha=0.12)
    config = result["config"]
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("training episodes N")
    ax.set_ylabel(f"success ({config['eval_episodes']} unseen starts, 95% interval)")
    ax.set_title(f"{config['task']}: {config['policy']}, {config['source_demos']} source demos")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
