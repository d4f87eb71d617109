"""Where the shipped data folders live, in a source checkout and in an installed wheel alike.

``assets/`` and ``configs/`` are installed as top-level data folders beside the packages,
so both layouts resolve them as siblings of this package.
"""

from __future__ import annotations

from pathlib import Path

from demobridge_env.errors import DemoBridgeError

_ROOT = Path(__file__).resolve().parent.parent


def _data_dir(name: str) -> Path:
    path = _ROOT / name
    if not path.is_dir():
        raise DemoBridgeError(
            f"data folder '{name}/' not found at {path}; the installation is incomplete"
        )
    return path


def assets_dir() -> Path:
    return _data_dir("assets")


def configs_dir() -> Path:
    return _data_dir("configs")
