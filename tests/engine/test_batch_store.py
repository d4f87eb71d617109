"""Batches recorded in the project store: resumable, every validated run exported once."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demobridge.cli import main
from demobridge.engine.sink import DatasetSink
from demobridge.generate import generate
from demobridge.store import Store
from export.provenance import load_provenance

SIZE = (48, 48)


def _generate(store: Store, root: Path, demos: int = 2):
    return generate(
        "mug_on_plate", demos, 0, root, "t/mug", ["front"], image_size=SIZE, store=store,
        progress=False,
    )  # fmt: skip


def _check_exactly_once(store: Store, root: Path) -> None:
    records = load_provenance(root)
    validated = {r.id for r in store.runs(status="validated") if not r.rejected}
    dataset = store.datasets()[0]
    episodes = store.episodes(dataset.id)
    assert {int(e["run_id"]) for e in episodes} == validated
    assert len(records) == len(episodes) == len(validated)
    assert len({r["fingerprint"] for r in records}) == len(records)
    by_index = {int(e["episode_index"]): e["fingerprint"] for e in episodes}
    assert by_index == {int(r["episode_index"]): r["fingerprint"] for r in records}


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    project = tmp_path_factory.mktemp("project")
    with Store.init(project) as store:
        report = _generate(store, project / "ds")
    assert len(report.exported) == 2, report.summary()
    return project, project / "ds"


def test_a_batch_records_every_run_and_episode(batch: tuple[Path, Path]) -> None:
    project, root = batch
    with Store.open(project) as store:
        runs = store.runs()
        assert [r.status for r in runs] == ["validated", "validated"]
        assert all(r.stage == "place" and r.attempts and r.times["planning"] > 0 for r in runs)
        for run in runs:
            folder = Path(str(run.run_dir))
            assert folder.parent == store.runs_dir
            assert json.loads((folder / "report.json").read_text())["success"] is True
        _check_exactly_once(store, root)
        assert {r["source"] for r in load_provenance(root)} == {
            str(Path(str(r.run_dir)).resolve()) for r in runs
        }


def test_the_same_batch_again_redoes_nothing(batch: tuple[Path, Path]) -> None:
    project, root = batch
    with Store.open(project) as store:
        report = _generate(store, root)
        assert report.already_done == 2 and not report.exported and not report.exports
        assert len(store.runs()) == 2
        _check_exactly_once(store, root)


def test_a_killed_driver_is_recovered_from_the_dataset_and_the_store(
    batch: tuple[Path, Path],
) -> None:
    project, root = batch
    with Store.open(project) as store:
        dataset = store.datasets()[0]
        lost = store.runs()[1]
        # Killed after exporting, before recording the episode: the store forgets it.
        store.conn.execute("DELETE FROM episodes WHERE run_id = ?", (lost.id,))
        # Killed while retargeting: a run left 'running'.
        store.conn.execute("UPDATE runs SET status = 'running' WHERE id = ?", (lost.id,))
        report = _generate(store, root)
        assert report.already_done == 1 and report.exported == [lost.demo]
        assert not any(e.episodes_written for e in report.exports)  # found, not re-exported
        _check_exactly_once(store, root)
        assert store.dataset(dataset.id).episodes == 2


def test_store_export_appends_only_what_a_dataset_lacks(
    batch: tuple[Path, Path], tmp_path: Path
) -> None:
    project, _ = batch
    other = tmp_path / "other"
    with Store.open(project) as store:
        first = store.runs()[0]
        store.set_rejected(first.id)
        sink = DatasetSink(other, "t/other", ["front"], SIZE, False, store)
        assert sink.reconcile() == [store.runs()[1].id]  # the rejected run stays out
        assert sink.reconcile() == []
        store.set_rejected(first.id, False)
        assert sink.reconcile() == [first.id]
        assert len(load_provenance(other)) == 2


def test_store_commands_read_and_refuse_by_name(
    batch: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    project, _ = batch
    assert main(["store", "list", "--store", str(project), "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [r["status"] for r in listed] == ["validated", "validated"]
    assert main(["store", "show", str(listed[0]["id"]), "--store", str(project), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["episodes"] and shown["stage"] == "place"
    assert main(["store", "list", "--store", str(tmp_path)]) == 2
    assert "is not a DemoBridge project store" in capsys.readouterr().err


def test_a_dataset_missing_on_disk_is_refused(tmp_path: Path, capsys) -> None:
    project = tmp_path / "p"
    with Store.init(project) as store:
        ds = store.add_dataset("t/gone", tmp_path / "gone", ["front"], SIZE)
        scene = store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0")
        (tmp_path / "d.npz").write_bytes(b"x")
        demo = store.add_demo(scene, "d", "file", tmp_path / "d.npz")
        run, _ = store.add_run(demo, "retarget", 0, {})
        store.record_episode(ds, 0, run, "fp")
    code = main(["store", "export", "--store", str(project), "--root", str(tmp_path / "gone")])
    assert code == 2
    assert "missing on disk" in capsys.readouterr().err


def test_retarget_records_its_run_and_rerun_makes_a_new_one(tmp_path: Path, capsys) -> None:
    project = tmp_path / "p"
    Store.init(project).close()
    assets = Path(__file__).resolve().parents[2] / "assets"
    demo = assets / "demos" / "mug_on_plate_synthetic_seed0.npz"
    out = tmp_path / "run"
    args = ["retarget", "--task", "mug_on_plate", "--demo", str(demo), "--out", str(out),
            "--store", str(project), "--no-video", "--json"]  # fmt: skip
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)["run_id"]
    with Store.open(project) as store:
        run = store.run(first)
        assert (run.status, run.stage, Path(str(run.run_dir))) == ("validated", "place", out)
    assert main(["store", "rerun", str(first), "--seed", "7", "--store", str(project),
                 "--json"]) == 0  # fmt: skip
    rerun = json.loads(capsys.readouterr().out)["runs"][0]
    assert rerun["run_id"] != first and rerun["status"] == "validated"
    with Store.open(project) as store:
        again = store.run(rerun["run_id"])
        assert again.seed == 7 and again.demo_id == run.demo_id
        assert (Path(str(again.run_dir)) / "rollout.npz").is_file()
    # A demo registered with add-demo, then retargeted from its stored file: one demo row.
    assert main(["store", "add-demo", "--task", "mug_on_plate", "--demo", str(demo),
                 "--name", "d0", "--store", str(project)]) == 0  # fmt: skip
    added = json.loads(capsys.readouterr().out)
    args[args.index(str(demo))] = added["path"]
    args[args.index(str(out))] = str(tmp_path / "run2")
    assert main(args) == 0
    third = json.loads(capsys.readouterr().out)["run_id"]
    with Store.open(project) as store:
        assert store.run(third).demo_id == added["demo_id"]
        assert len(store.demos()) == 2  # the asset file and the stored copy "d0"
