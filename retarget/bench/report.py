"""Table 1 of the paper from aggregated benchmark results: a text table, a figure and JSON.

Each takes the output of :func:`retarget.bench.metrics.aggregate`,
``{split: {setting: {method: summary}}}``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from retarget.bench.metrics import SETTINGS, SPLITS, SUCCESS_THRESHOLD_M, method_sort_key
from retarget.metrics import InvalidMetricInputError

Aggregate = dict[str, dict[str, dict[str, dict[str, Any]]]]

JSON_FORMAT_VERSION = 1
JSON_METHOD_KEYS = (
    "success_rate",
    "collisions",
    "endpoint_error_mm",
    "ndtw",
    "plan_time_median_s",
    "plan_time_p90_s",
)
SETTING_TITLES = {"goal": "Goal only (no reference)", "reference": "With reference path"}
SPLIT_TITLES = {"base": "Base", "attach": "Attach"}
MISSING = "--"

_METHOD_WIDTH = 14
_CELL_WIDTHS = (12, 12, 7, 6)  # End. err. mm | Succ. (<5mm) | Coll. | nDTW


def _finite(value: Any) -> bool:
    return value is not None and bool(np.isfinite(value))


def _methods(aggregate: Aggregate, setting: str) -> list[str]:
    found = {m for split in aggregate.values() for m in split.get(setting, {})}
    return sorted(found, key=method_sort_key)


def _cells(summary: dict[str, Any] | None, setting: str) -> list[str]:
    if summary is None:
        return [MISSING] * 4
    err = summary["endpoint_error_mm"]
    ndtw = summary["ndtw"]
    return [
        f"{err:.2f}" if _finite(err) else MISSING,
        f"{summary['success_rate'] * 100:.0f}%",
        f"{summary['collisions']}/{summary['n']}",
        f"{ndtw:.3f}" if setting != "goal" and _finite(ndtw) else MISSING,
    ]


def _row(label: str, cells: list[str]) -> str:
    groups = [
        " ".join(f"{c:>{w}}" for c, w in zip(cells[k : k + 4], _CELL_WIDTHS, strict=True))
        for k in (0, 4)
    ]
    return f"{label:<{_METHOD_WIDTH}} | {groups[0]} | {groups[1]}"


def format_table(aggregate: Aggregate, d_th_m: float) -> str:
    """Plain-text Table 1: Base and Attach column groups, goal-only then with-reference rows."""
    group_width = sum(_CELL_WIDTHS) + len(_CELL_WIDTHS) - 1
    threshold_mm = SUCCESS_THRESHOLD_M * 1e3
    header = ["End. err. mm", f"Succ. (<{threshold_mm:g}mm)", "Coll.", "nDTW"] * 2
    lines = [
        f"{'':<{_METHOD_WIDTH}} | "
        + " | ".join(f"{SPLIT_TITLES[s]:^{group_width}}" for s in SPLITS),
        _row("Method", header),
    ]
    rule = "-" * len(lines[-1])
    lines.insert(0, rule)
    lines.append(rule)
    for setting in SETTINGS:
        methods = _methods(aggregate, setting)
        if not methods:
            continue
        lines.append(SETTING_TITLES[setting])
        for method in methods:
            cells = [
                c
                for split in SPLITS
                for c in _cells(aggregate.get(split, {}).get(setting, {}).get(method), setting)
            ]
            lines.append(_row(f"  {method}", cells))
    lines.append(rule)
    lines.append(
        f"nDTW d_th = {d_th_m * 1e3:g} mm (exp(-DTW / (N_ref * d_th))); success: endpoint error "
        f"< {threshold_mm:g} mm; all metrics on executed env rollouts."
    )
    return "\n".join(lines)


def plot_results(aggregate: Aggregate, path: Path) -> None:
    """Write a PNG: one panel per split and setting, bars per method for success, collision
    rate and nDTW (all fractions on one axis; collisions labelled ``k/n``)."""
    panels = [(s, t) for s in SPLITS for t in SETTINGS if aggregate.get(s, {}).get(t)]
    if not panels:
        raise InvalidMetricInputError("nothing to plot: the aggregate has no groups")
    n_cols = min(2, len(panels))
    n_rows = int(np.ceil(len(panels) / n_cols))
    fig = Figure(figsize=(6.5 * n_cols, 4.2 * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False).ravel()
    metrics = (("success", "tab:green"), ("collision rate", "tab:red"), ("nDTW", "tab:blue"))
    width = 0.26
    for ax, (split, setting) in zip(axes, panels, strict=False):
        group = aggregate[split][setting]
        methods = sorted(group, key=method_sort_key)
        x = np.arange(len(methods))
        values = {
            "success": [group[m]["success_rate"] for m in methods],
            "collision rate": [group[m]["collisions"] / group[m]["n"] for m in methods],
            "nDTW": [group[m]["ndtw"] for m in methods],
        }
        for k, (name, color) in enumerate(metrics):
            heights = [v if _finite(v) else 0.0 for v in values[name]]
            bars = ax.bar(x + (k - 1) * width, heights, width, label=name, color=color)
            if name == "collision rate":
                labels = [f"{group[m]['collisions']}/{group[m]['n']}" for m in methods]
            else:
                labels = [f"{v:.2f}" if _finite(v) else "n/a" for v in values[name]]
            ax.bar_label(bars, labels=labels, fontsize=7, padding=1)
        ax.set_xticks(x, methods)
        ax.set_ylim(0.0, 1.15)
        ax.set_ylabel("fraction of scenes / nDTW")
        ax.set_title(f"{SPLIT_TITLES[split]}: {SETTING_TITLES[setting]}")
        ax.grid(axis="y", alpha=0.3)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(metrics))
    fig.suptitle("Planner benchmark on executed env rollouts")
    fig.savefig(Path(path), dpi=120)


def _json_value(key: str, value: Any) -> int | float | None:
    """Plain Python numbers for JSON; a missing, NaN or infinite mean becomes ``None``."""
    if key == "collisions":
        return int(value)
    return float(value) if _finite(value) else None


def json_summary(aggregate: Aggregate, seed: int, scenes: int, d_th_m: float) -> dict[str, Any]:
    """The results JSON (``format_version`` 1): six numbers per split, setting and method.

    A mean with no finite values (every scene failed to plan) is written as ``null``.
    """
    return {
        "format_version": JSON_FORMAT_VERSION,
        "seed": int(seed),
        "scenes": int(scenes),
        "d_th_m": float(d_th_m),
        "results": {
            split: {
                setting: {
                    method: {key: _json_value(key, summary[key]) for key in JSON_METHOD_KEYS}
                    for method, summary in methods.items()
                }
                for setting, methods in settings.items()
            }
            for split, settings in aggregate.items()
        },
    }
