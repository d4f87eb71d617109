"""``demobridge retarget --scene ... --demo ...``: any scene spec, the demo's own goal."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from demobridge.cli import main
from demobridge_env.demo_io import save_demo
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import load_scene, save_scene
from retarget.rollout import load_rollout
from tasks.mug_on_plate import MugOnPlate
from tasks.synthetic.demos import noisy_synthetic_demo


@pytest.fixture()
def scene_and_demo(tmp_path):
    demo, _ = noisy_synthetic_demo("mug_on_plate", 0)
    save_demo(demo, tmp_path / "demo.npz")
    save_scene(MugOnPlate().scene(), tmp_path / "scene.yaml")
    return tmp_path / "scene.yaml", tmp_path / "demo.npz"


def _strip_robot(path) -> None:
    """The scene file without its ``robot`` block, as a recording's scene would come."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("robot:"))
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith(" "))
    path.write_text("\n".join(lines[:start] + lines[end:]) + "\n")


@pytest.mark.slow
def test_scene_retarget_json_run_folder_and_export(tmp_path, scene_and_demo, capsys):
    scene, demo = scene_and_demo
    _strip_robot(scene)
    run = tmp_path / "run"
    code = main(["retarget", "--scene", str(scene), "--demo", str(demo), "--out", str(run),
                 "--json", "--no-video", "--place-robot", "auto"])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out
    assert out["success"] and out["stage"] == "place"
    assert [h["object"] for h in out["holds"]] == ["mug"] and out["holds"][0]["stage"] == "place"
    assert out["attempts"] >= 3 and out["times_s"]["total"] > 0
    fidelity = out["path_fidelity"]
    assert 0 < fidelity["ndtw"] <= 1 and 0 < fidelity["ndtw_reachable"] <= 1
    hold = fidelity["holds"]["0"]
    assert hold["time_stretch"] > 0
    # the deviation splits into the planner's (off its reference) and the controller's (off
    # the plan); the controller tracks its plan within a centimetre
    assert hold["planner_deviation_m"] >= 0 and 0 <= hold["execution_deviation_m"] < 0.01
    assert out["robot_base"]["mode"] == "auto"
    saved = load_scene(run / "scene.yaml")  # the chosen base is in the saved scene
    assert saved.robot.T_world_base.position.tolist() == pytest.approx(
        out["robot_base"]["base"]["position"], abs=1e-4
    )
    rollout = load_rollout(run)
    assert rollout.validated and rollout.env_id == "demobridge/Scene-v0"
    code = main(["export", "lerobot", str(run), "--repo-id", "local/scene", "--root",
                 str(tmp_path / "ds")])  # fmt: skip
    assert code == 0
    assert (tmp_path / "ds" / "meta" / "info.json").is_file()


def test_scene_and_task_are_exclusive(tmp_path, scene_and_demo, capsys):
    scene, demo = scene_and_demo
    code = main(["retarget", "--task", "mug_on_plate", "--scene", str(scene), "--demo",
                 str(demo), "--out", str(tmp_path / "r")])  # fmt: skip
    assert code == 2 and "exactly one of --task" in capsys.readouterr().err


def test_a_demo_far_from_the_scene_is_refused_before_anything_is_written(
    tmp_path, scene_and_demo, capsys
):
    scene, demo = scene_and_demo
    spec = MugOnPlate().scene()
    mug = spec.object("mug")
    far = replace(mug, T_world_object=Pose(mug.T_world_object.position + [0.2, 0.0, 0.0]))
    save_scene(replace(spec, objects=(far, spec.object("plate"))), scene)
    run = tmp_path / "run"
    code = main(["retarget", "--scene", str(scene), "--demo", str(demo), "--out", str(run)])
    err = capsys.readouterr().err
    assert (
        code == 2
        and "demobridge: error:" in err
        and "mug" in err
        and "from where the scene puts it" in err
    )
    assert not run.exists()
