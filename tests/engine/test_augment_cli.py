"""``demobridge augment`` end to end: variants retargeted, validated ones exported once,
recorded in the store as variant demos with augment runs, and a rerun redoes nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demobridge.cli import main
from demobridge.store import Store
from demobridge_env.demo_io import save_demo
from export.provenance import load_provenance
from tasks.synthetic.demos import noisy_synthetic_demo


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("demo") / "mug.npz"
    save_demo(noisy_synthetic_demo("mug_on_plate", 3)[0], path)
    return path


def test_augment_exports_validated_variants_and_resumes(
    source: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    project = tmp_path / "p"
    Store.init(project).close()
    argv = ["augment", "--scene", "mug_on_plate", "--demo", str(source), "--variants", "2",
            "--seed", "4", "--root", str(project / "ds"), "--store", str(project),
            "--cameras", "front", "--image-size", "32", "--json"]  # fmt: skip
    main(argv)
    first = json.loads(capsys.readouterr().out)
    row = first["demos"][str(source)]
    assert row["total"] == 2 and first["validated"] == row["validated"]
    assert sum(row["failures"].values()) == row["total"] - row["validated"]
    with Store.open(project) as store:
        runs = store.runs(kind="augment")
        assert len(runs) == 2
        variants = [d for d in store.demos() if d["kind"] == "variant"]
        parents = {d["parent_id"] for d in variants}
        assert len(variants) == 2 and len(parents) == 1 and None not in parents
        assert all(json.loads(d["params"])["moved"] == ["mug"] for d in variants)
        validated = {r.id for r in runs if r.status == "validated"}
        assert {int(e["run_id"]) for e in store.episodes()} == validated
    assert len(load_provenance(project / "ds")) == first["validated"] == first["episodes_exported"]
    main(argv)  # the same command again: everything was finished
    again = json.loads(capsys.readouterr().out)
    assert again["finished_earlier"] == 2 and again["demos"] == first["demos"]
    assert len(load_provenance(project / "ds")) == first["validated"]


def test_augment_refuses_an_unknown_scene_by_name(source: Path, tmp_path: Path, capsys) -> None:
    code = main(["augment", "--scene", "mug_on_plat", "--demo", str(source),
                 "--root", str(tmp_path / "ds")])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "neither a task (mug_on_plate, cup_stack, pour_milk) nor a scene file" in err
