"""``bench policy`` refuses bad options before it generates anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from demobridge.cli import main


def _run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--policy", "transformer"], "invalid choice: 'transformer'"),
        (["--variants", "0"], "must be in [1,"),
        (["--variants"], "expected at least one argument"),
        (["--eval-episodes", "-3"], "must be in [1,"),
        (["--action-space", "ee"], "invalid choice: 'ee' (choose from 'tcp', 'joint')"),
    ],
)
def test_bad_arguments_exit_2_naming_the_problem(tmp_path, capsys, extra, message) -> None:
    out = tmp_path / "bench"
    assert _run(["bench", "policy", "--out", str(out), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()  # nothing generated


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--task", "stack_blocks"], "unknown task 'stack_blocks'; valid: mug_on_plate"),
        (["--variants", "10", "200000"], "variants must be one or more episode counts"),
        (["--source-demos", "3", "--demo", "__DEMO__"], "3 source demos asked for but 1"),
    ],
)
def test_bad_configurations_are_refused_before_any_generation(
    tmp_path, capsys, extra, message
) -> None:
    demo = Path(__file__).resolve().parents[2] / "assets/demos/mug_on_plate_synthetic_seed0.npz"
    out = tmp_path / "bench"
    argv = [
        "bench",
        "policy",
        "--out",
        str(out),
        *[str(demo) if a == "__DEMO__" else a for a in extra],
    ]
    assert _run(argv) != 0
    assert message in capsys.readouterr().err
    assert not out.exists()
