"""Bad command-line arguments end in ``demobridge: error: ...`` and exit 2, before any work."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from demobridge.cli import main
from demobridge_env.demo_io import load_demo
from demobridge_env.limits import limits
from retarget.bench.methods import make_method
from retarget.bench.tasks import ENV_KWARGS, TASK_ENV_IDS, task_env
from retarget.coordinator.coordinator import Coordinator

REPO_ROOT = Path(__file__).resolve().parents[1]
DEMO = REPO_ROOT / "assets" / "demos" / "mug_on_plate_synthetic_seed0.npz"


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)


@pytest.fixture()
def a_file(tmp_path) -> Path:
    path = tmp_path / "taken"
    path.write_text("not a folder")
    return path


@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--out", "{file}"],
        ["retarget", "--task", "mug_on_plate", "--demo", str(DEMO), "--out", "{file}"],
        ["bench", "tasks", "--demos", "1", "--out", "{file}"],
        ["bench", "demos", "--demos", "1", "--out", "{file}"],
        ["generate", "--task", "mug_on_plate", "--root", "{tmp}/ds", "--runs", "{file}"],
        ["generate", "--task", "mug_on_plate", "--root", "{file}"],
        ["synth", "--pattern", "regrasp", "--out", "{file}"],
    ],
)
def test_an_output_folder_that_is_a_file_is_refused_first(argv, a_file, tmp_path, capsys):
    argv = [a.format(file=a_file, tmp=tmp_path) for a in argv]
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "demobridge: error:" in err and "is not a folder" in err
    assert a_file.read_text() == "not a folder"


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["retarget", "--task", "mug_on_plate", "--demo", str(DEMO), "--out", "x", "--seed",
          "-1"], "a seed must be in"),
        (["bench", "env", "--env-id", "nope"], "demobridge/MugOnPlate-v0"),
        (["bench", "env", "--repeats", "0"], "must be in [1,"),
        (["bench", "env", "--steps", "-1"], "must be in [1,"),
        (["bench", "planner-speed", "--scenes", "0"], "must be in [1,"),
        (["bench", "planner-speed", "--obstacles", "-5"], "must be in [0,"),
        (["export", "lerobot", "run", "--repo-id", "a/b", "--root", "{tmp}/ds", "--image-size",
          "100000"], "max_image_pixels"),
        (["retarget", "--task", "mug_on_plate", "--demo", "{tmp}/missing.npz", "--out", "x"],
         "no such file"),
        (["retarget", "--task", "mug_on_plate", "--demo", str(DEMO), "--out", "x", "--timeout",
          "-3"], "positive number of seconds"),
        (["--limit", "bogus=1", "envs"], "valid one of") ,
        (["--limit", "max_frames=zero", "envs"], "expected a number"),
        (["generate", "--task", "mug_on_plate", "--root", "{tmp}/ds", "--cameras", "a/b"],
         "camera names"),
    ],
)  # fmt: skip
def test_bad_arguments_name_the_problem(argv, expected, tmp_path, capsys):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "demobridge: error:" in err and expected.replace("valid one of", "NAME one of") in err
    assert "Traceback" not in err


def test_a_function_is_not_a_planner_class():
    with pytest.raises(Exception, match="not a class") as info:
        make_method("os:system")
    assert type(info.value).__name__ == "DemoBridgeError"
    with pytest.raises(Exception, match="cannot load"):
        make_method("no_such_module_xyz:Planner")


def test_generate_checks_cameras_before_the_first_retarget(tmp_path, capsys):
    code = _exit_code(["generate", "--task", "mug_on_plate", "--root", str(tmp_path / "ds"),
                       "--cameras", "ceiling"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "ceiling" in err and "front" in err
    assert not (tmp_path / "ds").exists()


def test_generate_lists_a_bad_demo_file_and_goes_on(tmp_path, capsys):
    demos = tmp_path / "demos"
    demos.mkdir()
    (demos / "a_broken.npz").write_bytes(b"PK\x03\x04 not really a zip")
    (demos / "b_empty.npz").write_bytes(b"")
    code = _exit_code(["generate", "--task", "mug_on_plate", "--root", str(tmp_path / "ds"),
                       "--demo-dir", str(demos)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 1  # nothing exported, but both files were tried and reported
    assert "a_broken.npz" in out and "b_empty.npz" in out and "0/2" in out


def test_a_retarget_out_of_time_ends_in_a_report():
    env = task_env("mug_on_plate")
    coordinator = Coordinator(
        env, TASK_ENV_IDS["mug_on_plate"], env_kwargs=ENV_KWARGS, timeout_s=1e-6
    )
    report = coordinator.run(load_demo(DEMO)).report
    env.close()
    assert not report.success and "out of time" in (report.failure or "")
    assert len(report.attempts) == 0
    assert limits().retarget_timeout_s > 60  # the default leaves real demos alone


def test_ctrl_c_is_one_line_and_exit_130(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "demobridge", "bench", "env", "--steps", "1000000", "--repeats",
         "1000"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path, text=True,
        # pytest-xdist workers ignore SIGINT, and a child inherits that: restore the default,
        # as a terminal gives it, so Python installs its KeyboardInterrupt handler.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    time.sleep(3.0)  # into imports or the loop: either way main() is running
    deadline = time.monotonic() + 90.0
    while proc.poll() is None and time.monotonic() < deadline:
        proc.send_signal(signal.SIGINT)  # again if native code had the signal masked
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            continue
    if proc.poll() is None:
        proc.kill()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert "Traceback" not in err and "demobridge: interrupted" in err


def test_confine_paths_refuses_a_mesh_outside_the_scene_folder(tmp_path, capsys):
    import trimesh

    from demobridge_env.demo_io import save_demo
    from tasks.synthetic.demos import noisy_synthetic_demo

    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "scene").mkdir()
    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(tmp_path / "elsewhere" / "box.obj")
    scene = tmp_path / "scene" / "scene.yaml"
    scene.write_text(
        "format_version: 1\nname: outside\nobjects:\n"
        "  - {name: mug, shape: {type: mesh, mesh: ../elsewhere/box.obj}, mass_kg: 0.2,\n"
        "     pose: {position: [0.5, 0.0, 0.025]}}\n"
    )
    save_demo(noisy_synthetic_demo("mug_on_plate", 0)[0], tmp_path / "demo.npz")
    run = tmp_path / "run"
    code = _exit_code(["retarget", "--scene", str(scene), "--demo", str(tmp_path / "demo.npz"),
                       "--out", str(run), "--confine-paths"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "outside the scene's folder" in err
    assert not run.exists()


def test_ctrl_c_while_the_command_is_still_importing_is_one_line_and_130(monkeypatch, capsys):
    """On a cold start the imports take seconds; an interrupt there is caught too."""
    import builtins

    from demobridge import entry

    real_import = builtins.__import__

    def interrupted(name, *args, **kwargs):
        if name == "demobridge.cli":
            raise KeyboardInterrupt
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", interrupted)
    assert entry.run() == 130
    err = capsys.readouterr().err
    assert err.strip() == "demobridge: interrupted (files already written are complete)"
