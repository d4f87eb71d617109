"""Fuzzed command lines: every one parses or ends in the project's error (exit 2), never in
another exception. Only the argument layer runs (``build_parser().parse_args`` and the
checks commands make before any work), so no fuzzed input starts a retarget.

Budget: ``DEMOBRIDGE_FUZZ_EXAMPLES`` examples (default 200, seeded); ``make fuzz`` runs 10,000.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from yaml_mutations import fuzz_deadline

from demobridge.cli import build_parser
from demobridge_env.errors import DemoBridgeError
from retarget.bench.methods import make_method
from retarget.bench.tasks import METHODS as TASK_METHODS
from retarget.bench.tasks import parse_choices

EXAMPLES = int(os.environ.get("DEMOBRIDGE_FUZZ_EXAMPLES", "200"))
COMMANDS = (
    ["demo"], ["retarget"], ["generate"], ["synth"], ["envs"], ["export", "lerobot"],
    ["bench", "env"], ["bench", "planner"], ["bench", "planner-speed"], ["bench", "tasks"],
    ["bench", "demos"], ["bench", "export"], ["bench", "mbm"], ["view"], ["perceive"],
    ["calibrate"], ["ui"], ["augment"], ["bench", "generate"], ["store", "init"],
    ["store", "list"], ["store", "show"], ["store", "reject"], ["store", "add-demo"],
    ["store", "rerun"], ["store", "retry-failed"], ["store", "export"], ["store", "check"],
    ["store", "rebuild"], ["bench", "policy"], ["store"], [],
)  # fmt: skip
FLAGS = (
    "--out", "--seed", "--task", "--scene", "--demo", "--demos", "--root", "--repo-id",
    "--demo-dir", "--runs", "--cameras", "--image-size", "--resume", "--json", "--env-id",
    "--steps", "--frames", "--repeats", "--split", "--setting", "--methods", "--scenes",
    "--obstacles", "--patterns", "--pattern", "--timeout", "--place-robot", "--limit",
    "--no-video", "--episodes", "--no-export", "--clean", "--help", "-h", "--bogus",
    "--confine-paths", "--control-mode", "--normalize-actions", "--images-every",
    "--problems", "--per-scenario", "--scenarios", "--robot-meshes", "--left", "--right",
    "--calib", "--prompts", "--prompt", "--object", "--robot-base", "--no-cache", "--config",
    "--fps", "--geometry", "--hands-backend", "--hands-option", "--no-overlay",
    "--reference-frame", "--board", "--square-mm", "--store", "--port", "--host",
    "--max-upload-mb", "--parallel", "--workers", "--ray-address", "--variants",
    "--move-support", "--distractors", "--distractor-meshes", "--yaw-deg", "--status",
    "--undo", "--name", "--planner-config", "--coordinator-config", "--rgb", "--depth",
    "--intrinsics", "--synthetic", "--force", "--dataset", "--source-demos", "--policy",
    "--eval-episodes", "--train-steps", "--action-space", "--whole-table", "--no-baselines",
    "--lerobot-arg",
)  # fmt: skip
REPO = Path(__file__).resolve().parents[2]
VALUES = (
    "0", "1", "-1", "7", "10" * 40, "1e309", "nan", "inf", "-0", "0.5", "", " ", "all", "both",
    "mug_on_plate", "auto", "scene", "front", "a/b", "max_frames=3", "bogus=1", "x=",
    "demobridge/MugOnPlate-v0", "nope", "os:system", "multi", "/dev/null", "/dev/zero",
    "joint_delta", "ee_delta_pose", "runs/none", "9x6", "0x0", "mug=/dev/null", "cage,box",
    "mug=box:1,2,3,4", "mug=click:5,5", "0,0,0", "left*.jpg", "8000", "65536", "0.0.0.0",
    "/nonexistent/dir/x", "/", str(REPO / "README.md"), str(REPO / "assets"),
    "x" * 300, "é", "../../../../etc/passwd", "--", "-", "127.0.0.1:1", "validated", "1024",
    "1025",
)  # fmt: skip


def _token() -> st.SearchStrategy[str]:
    return st.one_of(
        st.sampled_from(FLAGS),
        st.sampled_from(VALUES),
        st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12),
    )


@st.composite
def command_lines(draw: st.DrawFn) -> list[str]:
    argv = list(draw(st.sampled_from(COMMANDS)))
    for _ in range(draw(st.integers(0, 8))):
        argv.append(draw(st.sampled_from(FLAGS)))
        if draw(st.booleans()):
            argv.append(draw(_token()))
    if draw(st.booleans()):
        argv.insert(0, draw(_token()))
    return argv


OUTCOMES: Counter[str] = Counter()


def _preflight(args: object) -> None:
    """The checks commands run before their work, on a parsed namespace."""
    methods = getattr(args, "methods", None)
    if isinstance(methods, list):  # bench planner
        for m in methods:
            make_method(m)
    elif isinstance(methods, str):  # bench tasks
        parse_choices(methods, TASK_METHODS, "method")


@settings(
    max_examples=EXAMPLES, derandomize=True, deadline=fuzz_deadline(),
    suppress_health_check=[HealthCheck.too_slow],
)  # fmt: skip
@given(command_lines())
def test_fuzzed_command_lines_parse_or_fail_cleanly(tmp_path_factory, argv):  # type: ignore[no-untyped-def]
    cwd = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cli"))
    try:
        args = build_parser().parse_args(argv)
        _preflight(args)
        OUTCOMES["accepted"] += 1
    except SystemExit as exc:  # argparse: 2 for an error, 0 for --help
        assert exc.code in (0, 2), exc.code
        OUTCOMES["project error (exit 2)" if exc.code == 2 else "help"] += 1
    except DemoBridgeError:
        OUTCOMES["project error"] += 1
    finally:
        os.chdir(cwd)


def test_report_outcomes(capsys):  # runs after the fuzz test in file order
    with capsys.disabled():
        print(f"\ncli fuzz outcomes: {dict(OUTCOMES)}")
