"""The UI's HTTP API without a browser (Starlette's TestClient): pages and data from a real
store, path safety, upload caps, the action guard, worker jobs and the segmentation worker."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
with warnings.catch_warnings():  # starlette asks for httpx2, which is not installed here
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from demobridge.ui.app import create_app
from demobridge.ui.jobs import JobRunner
from demobridge.ui.paths import PathRefused, check_name, inside

ACTION = {"X-DemoBridge": "1"}


@pytest.fixture
def client(ui_store: Path):
    with TestClient(create_app(ui_store, max_upload_mb=0.01)) as c:
        yield c


def test_every_page_is_served_as_html(client: TestClient) -> None:
    for path in ("/", "/runs", "/runs/1", "/demos/1", "/datasets", "/prompt", "/prompt/rec1"):
        response = client.get(path)
        assert response.status_code == 200, path
        assert response.headers["content-type"].startswith("text/html")
        assert "/static/app.js" in response.text
    assert "DB.follow" in client.get("/static/app.js").text


def test_runs_and_their_reports_come_from_the_store_and_run_folders(client: TestClient) -> None:
    runs = {r["id"]: r for r in client.get("/api/runs").json()}
    assert runs[1]["status"] == "validated" and runs[2]["status"] == "failed"
    assert client.get("/api/runs?status=failed").json()[0]["id"] == 2
    good, bad = client.get("/api/runs/1").json(), client.get("/api/runs/2").json()
    outcomes = [a["outcome"] for a in good["report"]["attempts"]]
    assert outcomes == ["plan_failed", "committed", "committed"]
    assert good["files"]["rollout.mp4"] == "/files/runs/1/rollout.mp4"
    assert "rollout.mp4" not in bad["files"] and bad["failure"] == "grasp mug: every option failed"
    assert bad["report"]["stages"]["grasp"] is False
    scenes = client.get("/api/scenes").json()
    assert [d["name"] for d in scenes[0]["demos"]] == ["good", "bad"]
    assert scenes[0]["video"] == "/files/runs/1/rollout.mp4"
    assert client.get("/api/runs/99").status_code == 404


def test_demo_tracks_are_thinned_with_gaps_and_holds_from_its_run(client: TestClient) -> None:
    demo = client.get("/api/demos/1").json()
    assert demo["frames"] > 0 and len(demo["t"]) == len(demo["tracks"]["mug z"]) <= 400
    assert demo["holds"]["run_id"] == 1
    (hold,) = demo["holds"]["holds"]
    assert hold["object"] == "mug" and hold["grasp_frame"] == 66
    assert hold["grasp_t"] == pytest.approx(66 / demo["fps"], abs=0.05)
    assert set(demo["tracks"]) >= {"wrist x", "wrist z", "mug x", "plate z"}


def test_video_is_served_with_range_requests(client: TestClient) -> None:
    whole = client.get("/files/runs/1/rollout.mp4")
    assert whole.status_code == 200 and whole.headers["content-type"] == "video/mp4"
    part = client.get("/files/runs/1/rollout.mp4", headers={"Range": "bytes=0-99"})
    assert part.status_code == 206 and len(part.content) == 100
    assert part.content == whole.content[:100]


def test_paths_outside_the_served_folders_are_refused(client: TestClient, ui_store: Path) -> None:
    for path in (
        "/files/store/runs/%2E%2E/%2E%2E/etc/passwd",  # .. after a served folder
        "/files/store/runs/..%2F..%2Fdemobridge.db",
        "/files/store/demobridge.db",  # the database itself is not served
        "/files/store//etc/passwd",
        "/files/store/recordings/rec1/.hidden",
        "/files/runs/1/secret.txt",  # a run serves only its own file names
        "/files/demos/1/good.npz",
    ):
        response = client.get(path)
        assert response.status_code in (403, 404), path
        assert response.status_code != 200
    assert client.get("/files/store/runs/%2E%2E/%2E%2E/etc/passwd").status_code == 403
    assert client.get("/files/store/runs/000001/report.json").status_code == 200


def test_inside_refuses_dotdot_absolute_paths_and_escaping_links(tmp_path: Path) -> None:
    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    (root / "sub" / "ok.txt").write_text("ok")
    (tmp_path / "outside.txt").write_text("secret")
    (root / "link.txt").symlink_to(tmp_path / "outside.txt")
    assert inside(root, "sub/ok.txt") == (root / "sub" / "ok.txt").resolve()
    for bad, why in (
        ("../outside.txt", "'..'"), ("sub/../../outside.txt", "'..'"),
        ("/etc/passwd", "absolute"), ("~/x", "absolute"), ("sub\\ok.txt", "usable"),
        ("link.txt", "outside"), (".git/config", "hidden"), ("a\0b", "usable"), ("", "usable"),
    ):  # fmt: skip
        with pytest.raises(PathRefused, match=why):
            inside(root, bad)
    for name in ("..", "../x", "a/b", ".hidden", "x" * 81, ""):
        with pytest.raises(PathRefused):
            check_name(name)


def test_actions_need_the_action_header_and_a_local_host(client: TestClient) -> None:
    response = client.post("/api/runs/2/reject", json={})
    assert response.status_code == 403 and "x-demobridge" in response.json()["error"]
    assert client.get("/api/runs", headers={"Host": "attacker.example"}).status_code == 400
    assert client.post("/api/recordings", json={"name": "../up"}, headers=ACTION).status_code == 403


def test_uploads_are_size_capped_and_named_safely(client: TestClient, ui_store: Path) -> None:
    rec = ui_store / "recordings" / "rec1"
    url = "/api/recordings/rec1/upload?slot={}&filename={}"
    ok = client.post(url.format("mesh", "cup.obj"), content=b"v 0 0 0\n" * 10, headers=ACTION)
    assert ok.status_code == 200 and (rec / "meshes" / "cup.obj").is_file()
    big = client.post(url.format("mesh", "big.obj"), content=b"x" * 20_000, headers=ACTION)
    assert big.status_code == 413 and "cap" in big.json()["error"]

    def chunks():  # no Content-Length: the cap is counted while streaming
        for _ in range(20):
            yield b"x" * 1000

    streamed = client.post(url.format("mesh", "big.obj"), content=chunks(), headers=ACTION)
    assert streamed.status_code == 413
    assert not list((rec / "meshes").glob("big*")) and not list(rec.rglob("*.part"))
    for slot, name in (("mesh", "..%2F..%2Fx.obj"), ("mesh", "x.exe"), ("bogus", "x.obj")):
        response = client.post(url.format(slot, name), content=b"1", headers=ACTION)
        assert response.status_code == 403, (slot, name)


def test_a_job_streams_progress_and_lines_and_reports_failure(tmp_path: Path) -> None:
    script = (
        "import sys, time\n"
        "for i in range(3): sys.stderr.write(f'\\rbar {i}/3'); sys.stderr.flush()\n"
        "print('result line'); sys.exit(3)\n"
    )
    runner = JobRunner(tmp_path)
    job = runner.wait(runner.start("test", [[sys.executable, "-c", script]]).id, 30)
    kinds = [(e["kind"], e["text"]) for e in job.snapshot()["events"]]
    assert ("progress", "bar 2/3") in kinds and ("line", "result line") in kinds
    assert job.status == "failed" and job.returncode == 3
    done = runner.wait(runner.start("ok", [[sys.executable, "-c", "print(1)"]] * 2).id, 30)
    assert done.status == "done" and done.snapshot()["result"] == "1\n"
    snap = done.snapshot(since=2)
    assert snap["next"] == len(done.events) and len(snap["events"]) == len(done.events) - 2


def test_only_the_newest_finished_jobs_are_kept_and_live_ones_never_dropped(
    tmp_path: Path,
) -> None:
    from demobridge_env.limits import override_limits

    runner = JobRunner(tmp_path, parallel=1)
    with override_limits(max_kept_jobs=2):
        done = [runner.wait(runner.start(f"job {i}", [[sys.executable, "-c", "pass"]]).id, 30)
                for i in range(4)]  # fmt: skip
        assert [j.status for j in done] == ["done"] * 4
        held = JobRunner(tmp_path, parallel=0)  # nothing runs: every job stays queued
        queued = [held.start(f"q {i}", [[sys.executable, "-c", "pass"]]) for i in range(4)]
        assert len(held.all()) == 4 and not any(j.over for j in queued)
        latest = runner.start("job 4", [[sys.executable, "-c", "pass"]])
        runner.wait(latest.id, 30)
    kept = [j.id for j in runner.all()]
    assert kept == [latest.id, done[3].id, done[2].id]  # two finished kept, then the new one
    assert runner.get(done[0].id) is None


def test_a_prepare_step_runs_between_commands_and_stops_the_job_when_it_fails(
    tmp_path: Path,
) -> None:
    from demobridge.ui.jobs import Prepare

    def boom() -> None:
        raise OSError("disk full")

    runner = JobRunner(tmp_path)
    marker = tmp_path / "named.txt"
    read = f"import pathlib; print(pathlib.Path({str(marker)!r}).read_text())"
    check = [sys.executable, "-c", read]
    ok = runner.start("chain", [Prepare("name it", lambda: marker.write_text("hi")), check])
    assert runner.wait(ok.id, 30).status == "done" and ok.stdout == ["hi\n"]
    bad = runner.start("chain", [Prepare("break", boom), check])
    assert runner.wait(bad.id, 30).status == "failed" and bad.stdout == []
    assert {"kind": "line", "text": "break: OSError: disk full"} in bad.events


def test_a_click_on_the_reference_frame_gives_the_objects_mask(
    client: TestClient, truth_box: tuple[int, int, int, int]
) -> None:
    import cv2

    info = client.post("/api/recordings/rec1/reference?frame=1", headers=ACTION).json()
    assert (info["width"], info["height"], info["frames"]) == (480, 360, 2)
    assert client.get(info["image"]).headers["content-type"] == "image/png"
    x0, y0, x1, y1 = truth_box
    answer = client.post(
        "/api/recordings/rec1/mask",
        json={"frame": 1, "name": "box", "click": [(x0 + x1) // 2, (y0 + y1) // 2]},
        headers=ACTION,
    ).json()
    assert answer["ok"], answer
    png = client.get(answer["url"]).content
    mask = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)[:, :, 3] > 0
    truth = np.zeros_like(mask)
    truth[y0:y1, x0:x1] = True
    assert (mask & truth).sum() / (mask | truth).sum() > 0.8
    off = client.post(
        "/api/recordings/rec1/mask", json={"frame": 1, "name": "x", "click": [900, 5]},
        headers=ACTION,
    )  # fmt: skip
    assert off.status_code == 422 and "outside" in off.json()["error"]


def test_saved_prompts_load_in_perceive(client: TestClient, ui_store: Path) -> None:
    from perception.masks import Prompt, load_prompts

    body = {"frame": 1, "objects": {"box": {"click": [340, 170]}, "mug": {"box": [1, 2, 30, 40]}}}
    assert client.post("/api/recordings/rec1/prompts", json=body, headers=ACTION).status_code == 200
    frame, prompts = load_prompts(ui_store / "recordings" / "rec1" / "prompts.json")
    assert frame == 1
    assert prompts == [Prompt("box", click=(340, 170)), Prompt("mug", box=(1, 2, 30, 40))]
    bad = {"frame": 0, "objects": {"mug": {"box": [30, 2, 1, 40]}}}
    response = client.post("/api/recordings/rec1/prompts", json=bad, headers=ACTION)
    assert response.status_code == 400 and "x0 < x1" in response.json()["error"]
    rec = client.get("/api/recordings/rec1").json()
    assert rec["prompts"]["frame"] == 1 and rec["left"] and rec["calib"]


def test_perceive_needs_saved_prompts_first(client: TestClient) -> None:
    response = client.post("/api/recordings/rec1/perceive", headers=ACTION)
    assert response.status_code == 403 and "save the prompts first" in response.json()["error"]


def test_a_demo_shows_the_perception_files_beside_the_file_it_was_registered_from(
    client: TestClient, ui_store: Path
) -> None:
    import sqlite3

    perceived = ui_store / "recordings" / "rec1" / "perceived"
    perceived.mkdir()
    (perceived / "demo.npz").write_bytes((ui_store / "demos" / "good.npz").read_bytes())
    (perceived / "overlay.mp4").write_bytes(b"not really a video")
    with sqlite3.connect(ui_store / "demobridge.db") as conn:
        conn.execute("UPDATE demos SET source = ? WHERE id = 1", (str(perceived / "demo.npz"),))
    files = client.get("/api/demos/1").json()["files"]
    assert files == {"overlay.mp4": "/files/demos/1/overlay.mp4"}
    assert client.get("/files/demos/1/overlay.mp4").content == b"not really a video"
    assert client.get("/files/demos/2/overlay.mp4").status_code == 404


def test_perceive_command_uses_library_meshes_only_when_every_object_has_one(
    ui_store: Path,
) -> None:
    from demobridge.ui.recordings import perceive_args, save_prompts

    rec = ui_store / "recordings" / "rec1"
    save_prompts(rec, 0, {"box": {"click": [340, 170]}})
    args = perceive_args(rec)
    assert args[:2] == ["perceive", "--left"] and args[-2:] == ["--geometry", "reconstruct"]
    (rec / "meshes").mkdir()
    (rec / "meshes" / "box.obj").write_text("v 0 0 0\n")
    (rec / "meshes" / "box_collision.obj").write_text("v 0 0 0\n")
    args = perceive_args(rec)
    assert f"box={rec / 'meshes' / 'box.obj'},{rec / 'meshes' / 'box_collision.obj'}" in args
    assert "--geometry" not in args


def test_every_button_command_line_parses_with_the_cli(ui_store: Path) -> None:
    """The argv lists the buttons run are accepted by ``demobridge``'s own parser."""
    from demobridge.cli import build_parser
    from demobridge.store import Store
    from demobridge.ui import actions
    from demobridge.ui.recordings import perceive_args, recording_dir, save_prompts

    rec = recording_dir(ui_store, "rec1")
    save_prompts(rec, 0, {"box": {"click": [340, 170]}})
    (rec / "perceived").mkdir()
    for name in ("scene.yaml", "demo.npz"):
        (rec / "perceived" / name).write_text("")
    config = ui_store / "configs" / "planner-x.yaml"
    with Store.open(ui_store) as store:
        run = store.run(1)
        demo, scene = store.demos()[0], store.scenes()[0]
        root, repo_id = actions.new_dataset_root(ui_store, "mug_v1")
        config.parent.mkdir()
        config.write_text("{}\n")
        lines = [
            actions.rerun(ui_store, run, config, None, 3),
            actions.reject(ui_store, run, undo=True),
            actions.export(ui_store, root, repo_id, ["front"], [1, 2]),
            actions.export(ui_store, root, repo_id, ["front"], None),
            actions.recording_view(run),
            actions.perceive(perceive_args(rec)),
            actions.add_demo(
                ui_store, rec / "perceived" / "scene.yaml", rec / "perceived" / "demo.npz", "rec1"
            ),
            actions.retarget_demo(ui_store, demo, scene, ui_store / "runs" / "x"),
        ]
    for argv in lines:
        assert argv[:3] == [sys.executable, "-m", "demobridge"]
        build_parser().parse_args(argv[3:])  # exits 2 on a flag the CLI does not know


def test_the_core_cli_never_imports_the_web_stack() -> None:
    code = (
        "import sys; from demobridge.cli import build_parser; build_parser()\n"
        "print(json.dumps(sorted(m for m in ('starlette', 'uvicorn', 'playwright', 'fastapi') "
        "if m in sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", "import json; " + code], capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout) == []


def test_ui_command_line_is_checked(ui_store: Path) -> None:
    from demobridge.cli import build_parser

    args = build_parser().parse_args(["ui", "--store", str(ui_store), "--port", "8123"])
    assert (args.port, args.host, args.max_upload_mb) == (8123, "127.0.0.1", 512.0)
    for bad in (["--port", "0"], ["--port", "70000"], ["--max-upload-mb", "-1"]):
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args(["ui", *bad])
        assert exc.value.code == 2
