"""Batch options that cannot work are refused at once, by name."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from demobridge.cli import main
from demobridge.engine.pool import check_workers, make_pool
from demobridge.engine.ray_pool import RayUnavailableError, check_address
from demobridge_env.errors import DemoBridgeError


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])  # closed again when the block ends


@pytest.mark.parametrize("command", [
    ["generate", "--task", "mug_on_plate", "--root", "R", "--workers", "0"],
    ["bench", "tasks", "--workers", "0"],
    ["store", "retry-failed", "--workers", "0"],
])  # fmt: skip
def test_zero_workers_is_refused_with_the_valid_range(
    command: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(command)
    assert exc.value.code == 2
    assert "--workers: must be a number of workers in [1, 1024]" in capsys.readouterr().err


def test_check_workers_names_the_problem() -> None:
    for bad in (0, -1, 1.5, True):
        with pytest.raises(DemoBridgeError, match="--workers must be a whole number >= 1"):
            check_workers(bad)  # type: ignore[arg-type]
    with pytest.raises(DemoBridgeError, match=">= 1"):
        make_pool(0)


def test_an_unreachable_ray_address_fails_fast_with_the_address(tmp_path: Path, capsys) -> None:
    address = f"127.0.0.1:{_closed_port()}"
    start = time.monotonic()
    with pytest.raises(RayUnavailableError, match=f"cannot reach the Ray cluster at {address}"):
        check_address(address)
    code = main(["generate", "--task", "mug_on_plate", "--demos", "1", "--root",
                 str(tmp_path / "ds"), "--workers", "2", "--ray-address", address])  # fmt: skip
    assert code == 2
    assert f"cannot reach the Ray cluster at {address}" in capsys.readouterr().err
    assert time.monotonic() - start < 30  # the bound; a refused port answers at once
    assert not (tmp_path / "ds").exists()


@pytest.mark.parametrize("address", ["nonsense", "host:", ":6379", "host:port"])
def test_a_malformed_ray_address_is_refused(address: str) -> None:
    with pytest.raises(RayUnavailableError, match="bad Ray address"):
        check_address(address)


def test_the_core_and_the_in_process_path_never_import_ray_or_torch() -> None:
    import subprocess
    import sys

    code = (
        "import sys; from demobridge.cli import build_parser; build_parser()\n"
        "import demobridge.generate, demobridge.augment_cli, demobridge.engine.batch\n"
        "from demobridge.engine.pool import make_pool; make_pool(1).close()\n"
        "import demobridge_env, tasks.registry, retarget.coordinator.coordinator\n"
        "heavy = [m for m in ('ray', 'torch', 'lerobot') if m in sys.modules]\n"
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
