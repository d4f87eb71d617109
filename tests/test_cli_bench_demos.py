"""``demobridge synth`` and ``demobridge bench demos``: pattern demos, retargeted and scored."""

from __future__ import annotations

import json

import pytest

from demobridge.cli import main
from demobridge_env.demo_io import load_demo
from demobridge_env.scene.loader import load_scene


def test_synth_writes_a_scene_and_a_demo_that_agree(tmp_path, capsys):
    code = main(["synth", "--pattern", "regrasp", "--seed", "1", "--out", str(tmp_path)])
    assert code == 0
    scene, demo = load_scene(tmp_path / "scene.yaml"), load_demo(tmp_path / "demo.npz")
    names = {o.name for o in scene.objects}
    assert set(demo.object_poses) <= names
    assert "true holds" in capsys.readouterr().out


def test_unknown_pattern_names_the_valid_ones(tmp_path, capsys):
    code = main(["bench", "demos", "--patterns", "juggling", "--demos", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "juggling" in err and "touchdowns" in err
    code = main(["synth", "--pattern", "juggling", "--out", str(tmp_path)])
    assert code == 2 and "two_objects" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_demos_json_layout(capsys):
    code = main(["bench", "demos", "--patterns", "fps120,regrasp", "--demos", "1", "--seed",
                 "3", "--json"])  # fmt: skip
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["format_version"] == 1 and out["seed"] == 3
    assert set(out["results"]) == {"fps120", "regrasp"}
    for row in out["results"].values():
        assert row["n"] == 1 and 0 <= row["place"] <= 1
        for key in ("event_frame_error_median", "missed_holds", "extra_holds",
                    "retarget_time_median_s"):  # fmt: skip
            assert key in row
        assert row["retarget_time_median_s"] > 0
