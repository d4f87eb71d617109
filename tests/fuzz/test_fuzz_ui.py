"""Fuzzed HTTP requests to every route of the UI: the real app over a real store in a temporary
folder (Starlette's TestClient, which re-raises anything the app does not handle), fed
malformed, oversized and deeply nested JSON, wrong types, unknown and huge ids, every
path-traversal spelling, and missing or wrong headers. Every answer is a deliberate one: no
500, no traceback in a response or the log, and no file served from outside the served
folders (the database and a file beside the store are planted as bait).

The app's job runner holds jobs queued (``parallel=0``), so a fuzzed button queues at most
one job, which the test cancels, and never runs a command.
"""

from __future__ import annotations

import json
import logging
import shutil
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from yaml_mutations import fuzz_deadline, fuzz_examples

pytest.importorskip("starlette")
with warnings.catch_warnings():  # starlette asks for httpx2, which is not installed here
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from demobridge.store import Store
from demobridge.ui.app import create_app
from demobridge_env.limits import limits

EXAMPLES = fuzz_examples(300)
REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "assets" / "demos" / "mug_on_plate_synthetic_seed0.npz"
SECRET = b"secret beside the store"
SQLITE_MAGIC = b"SQLite format 3"
ACTION = {"X-DemoBridge": "1"}
ANSWERS = {200, 202, 206, 400, 403, 404, 405, 413, 416, 422, 429}

IDS = st.one_of(st.sampled_from([1, 2, 3, 99, 0]), st.integers(0, 10**30))
NAMES = st.sampled_from([
    "rec1", "nope", "..", ".", "...", "%2e%2e", "..%2f..", "a\\b", "%00", "x" * 300, "é",
    "a%2Fb", "%252e%252e", "~", "rec1%00", " ", "rec1.", "-", "con",
])  # fmt: skip
TRAVERSALS = st.sampled_from([
    "../secret.txt", "..%2fsecret.txt", "%2e%2e/secret.txt", "%2E%2E%2Fsecret.txt",
    "runs/../demobridge.db", "runs/%2e%2e/demobridge.db", "runs/..%2f..%2fsecret.txt",
    "runs\\..\\demobridge.db", "runs%5c..%5cdemobridge.db", "demobridge.db",
    "/etc/passwd", "%2fetc%2fpasswd", "//etc/passwd", "recordings/rec1/to_db",
    "recordings/rec1/to_secret", "recordings/rec1/.hidden", "recordings/%252e%252e/x",
    "runs/000001/report.json", "recordings/rec1/calib.yaml", "recordings/rec1", "runs/",
    "recordings/rec1/ui/../../../demobridge.db", "recordings/rec1/%00", "ui/scenes/x.png",
    "datasets/../../secret.txt", "recordings/rec1/" + "a/" * 200 + "x",
])  # fmt: skip
LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=False),
    st.text(max_size=20), st.sampled_from(["abc", "-5", "1", "", "front", "default:planner",
                                           "store:planner-x.yaml", "../x", "a,b", "0x10"]),
)  # fmt: skip
JSON_VALUES = st.recursive(
    LEAVES,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=12,
)  # fmt: skip
KEYS = st.sampled_from([
    "seed", "planner", "coordinator", "undo", "cameras", "dataset_id", "name", "kind", "text",
    "frame", "box", "click", "objects",
])  # fmt: skip


def _deep(depth: int) -> bytes:
    return b'{"seed":' * depth + b"1" + b"}" * depth


HOSTILE_BODIES = [
    _deep(5000), b"[" * 5000 + b"]" * 5000, b"[" * 100_000, b'{"a":' * 65 + b"1" + b"}" * 65,
    b"{" + b",".join(b'"k%d":1' % i for i in range(20_000)) + b"}",
    b'{"seed": NaN}', b'{"seed": 1e999}', b'{"seed": ' + b"9" * 5000 + b"}", b"", b"   ",
    b"{", b"\xff\xfe", b"null", b'"str"', b"[]", b'{"seed": "abc"}', b'{"seed": -5}',
    b'{"seed": true}', b'{"undo": "yes"}', b'{"cameras": "front"}', b'{"cameras": [1, 2]}',
    b'{"frame": -1}', b'{"objects": []}', b'{"dataset_id": 0}', b'{"name": {"a": 1}}',
    b'{"kind": "planner", "name": "x", "text": 5}', b"x" * (1 << 20) + b"x",
]  # fmt: skip
BODIES = st.one_of(
    st.dictionaries(KEYS, JSON_VALUES, max_size=5).map(lambda d: json.dumps(d).encode()),
    JSON_VALUES.map(lambda v: json.dumps(v).encode()),
    st.sampled_from(HOSTILE_BODIES),
    st.binary(max_size=64),
)
POSTS = [
    "/api/runs/{id}/rerun", "/api/runs/{id}/reject", "/api/runs/{id}/export",
    "/api/runs/{id}/recording", "/api/runs/{id}/video", "/api/datasets",
    "/api/datasets/{id}/export", "/api/scenes/{id}/render", "/api/demos/{id}/retarget",
    "/api/configs", "/api/recordings", "/api/recordings/{name}/reference?frame={query}",
    "/api/recordings/{name}/mask", "/api/recordings/{name}/prompts",
    "/api/recordings/{name}/perceive", "/api/recordings/up1/upload?slot={slot}&filename={file}",
    "/api/jobs/{id}/cancel",
]  # fmt: skip
GETS = [
    "/", "/runs", "/runs/{id}", "/demos/{id}", "/datasets", "/datasets/{id}", "/prompt",
    "/prompt/{name}", "/api/store", "/api/scenes", "/api/runs?status={query}&scene={query}",
    "/api/runs/{id}", "/api/demos/{id}", "/api/datasets", "/api/datasets/{id}", "/api/configs",
    "/api/configs/text?id={query}", "/api/recordings", "/api/recordings/{name}", "/api/jobs",
    "/api/jobs/{id}?since={query}", "/api/jobs/{id}/events", "/files/store/{path}",
    "/files/runs/{id}/{file}", "/files/demos/{id}/{file}", "/static/{path}",
]  # fmt: skip
QUERIES = st.sampled_from(["", "0", "1", "-1", "abc", "1e3", "99999999999999999999", "%00",
                           "planner", "store:../x", "default:planner", "failed"])  # fmt: skip
FILES = st.sampled_from(["rollout.mp4", "report.json", "scene.yaml", "overlay.mp4", "x.obj",
                         "..", "..%2f..%2fsecret.txt", "cup.obj", "calib.yaml", "a.png",
                         "%2e%2e", "left.mp4", "x.exe", ""])  # fmt: skip
HEADERS = st.sampled_from([
    ACTION, ACTION, ACTION, {}, {"X-DemoBridge": "0"}, {"X-DemoBridge": "true"},
    {**ACTION, "Content-Type": "text/plain"}, {**ACTION, "Content-Type": "application/json"},
    {**ACTION, "Host": "attacker.example"}, {**ACTION, "Range": "bytes=5-1"},
    {**ACTION, "Range": "bytes=0-99999999999999999999"},
])  # fmt: skip


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@pytest.fixture(scope="module")
def store_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with two runs (1 validated, 2 failed), a recording without views (``rec1``),
    an empty one for uploads (``up1``), and bait: links to the database and outside."""
    base = tmp_path_factory.mktemp("ui_fuzz")
    root = base / "store"
    (base / "secret.txt").write_bytes(SECRET)
    with Store.init(root) as store:
        scene = store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0")
        for name, status in (("good", "validated"), ("bad", "failed")):
            copy = store.demos_dir / f"{name}.npz"
            shutil.copyfile(DEMO, copy)
            run_id, _ = store.add_run(store.add_demo(scene, name, "file", copy), "retarget", 0,
                                      {"planner": {}, "coordinator": {}})  # fmt: skip
            run_dir = Path(store.run(run_id).run_dir or "")
            run_dir.mkdir(parents=True)
            (run_dir / "report.json").write_text(json.dumps({"success": status == "validated"}))
            (run_dir / "rollout.mp4").symlink_to(base / "secret.txt")  # a link out: refused
            store.start_run(run_id)
            store.finish_run(run_id, status, stage="place", failure=None, attempts=1, times={})
    rec = root / "recordings" / "rec1"
    rec.mkdir(parents=True)
    (rec / "calib.yaml").write_text("focal_px: 500\n")
    (rec / "to_db").symlink_to(root / "demobridge.db")
    (rec / "to_secret").symlink_to(base / "secret.txt")
    (rec / ".hidden").write_text("hidden")
    (root / "recordings" / "up1").mkdir()
    return root


@pytest.fixture(scope="module")
def client(store_root: Path) -> Iterator[TestClient]:
    with TestClient(create_app(store_root, max_upload_mb=0.01, parallel=0)) as c:
        yield c


@pytest.fixture(scope="module")
def log() -> Iterator[_Records]:
    handler = _Records()
    logging.getLogger().addHandler(handler)
    try:
        yield handler
    finally:
        logging.getLogger().removeHandler(handler)


def _check(response: Any, log: _Records) -> None:
    where = f"{response.request.method} {response.request.url}"
    assert response.status_code in ANSWERS, (where, response.status_code, response.text[:300])
    assert "Traceback" not in response.text, where
    assert SECRET not in response.content and not response.content.startswith(SQLITE_MAGIC)
    if response.status_code >= 400 and "json" in response.headers.get("content-type", ""):
        error = response.json().get("error")
        assert isinstance(error, str) and error, where  # a clear message, not an empty one
    bad = [r for r in log.records if r.exc_info or r.levelno >= logging.ERROR]
    assert not bad, [r.getMessage() for r in bad]
    event(f"{response.status_code}")


def _cancel_all(client: TestClient) -> None:
    runner = client.app.state.ctx.jobs  # type: ignore[attr-defined]
    for job in runner.all():
        runner.cancel(job.id)


def _url(data: st.DataObject, template: str) -> str:
    fill = {
        "id": data.draw(IDS, label="id"), "name": data.draw(NAMES, label="name"),
        "query": data.draw(QUERIES, label="query"), "file": data.draw(FILES, label="file"),
        "path": data.draw(TRAVERSALS, label="path"),
        "slot": data.draw(st.sampled_from(["left", "right", "calib", "mesh", "x", ""])),
    }  # fmt: skip
    if template == "/api/recordings/{name}/reference?frame={query}" and fill["name"] == "up1":
        fill["name"] = "rec1"  # never a recording that uploads could give views to
    return template.format(**fill)


@settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_fuzzed_requests_get_a_deliberate_answer(
    client: TestClient, log: _Records, data: st.DataObject
) -> None:
    headers = data.draw(HEADERS, label="headers")
    if data.draw(st.booleans(), label="post"):
        url = _url(data, data.draw(st.sampled_from(POSTS), label="route"))
        body = data.draw(BODIES, label="body")
        response = client.post(url, content=body, headers=headers)
    else:
        url = _url(data, data.draw(st.sampled_from(GETS), label="route"))
        if "/events" in url:
            _cancel_all(client)  # a live job's event stream runs until the job is over
        response = client.get(url, headers=headers)
    try:
        _check(response, log)
    finally:
        _cancel_all(client)


@settings(derandomize=True, max_examples=max(EXAMPLES // 3, 20), deadline=fuzz_deadline())
@given(path=TRAVERSALS, route=st.sampled_from(["/files/store/", "/files/runs/1/", "/static/"]))
def test_no_traversal_spelling_serves_a_file_outside_the_served_folders(
    client: TestClient, log: _Records, path: str, route: str
) -> None:
    response = client.get(route + path)
    _check(response, log)
    if response.status_code == 200:
        assert path in ("runs/000001/report.json", "recordings/rec1/calib.yaml"), path


def test_concurrent_clicks_on_one_run_queue_one_job(client: TestClient) -> None:
    _cancel_all(client)
    answers: list[Any] = []

    def click(url: str, body: dict[str, Any]) -> None:
        answers.append(client.post(url, json=body, headers=ACTION))

    clicks = [("/api/runs/1/video", {}), ("/api/runs/1/rerun", {"seed": 3})] * 8
    threads = [threading.Thread(target=click, args=c) for c in clicks]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert {a.status_code for a in answers} == {202}
    by_route: dict[str, set[int]] = {}
    for a in answers:
        by_route.setdefault(a.request.url.path, set()).add(a.json()["job"]["id"])
    assert [len(ids) for ids in by_route.values()] == [1, 1]
    live = [j for j in client.app.state.ctx.jobs.all() if not j.over]  # type: ignore[attr-defined]
    assert len(live) == 2
    _cancel_all(client)


def test_the_job_queue_is_capped_and_says_so(client: TestClient) -> None:
    _cancel_all(client)
    cap = limits().max_queued_jobs
    for seed in range(cap):
        response = client.post("/api/runs/1/rerun", json={"seed": seed}, headers=ACTION)
        assert response.status_code == 202
    over = client.post("/api/runs/1/rerun", json={"seed": cap}, headers=ACTION)
    assert over.status_code == 429 and "max_queued_jobs" in over.json()["error"]
    again = client.post("/api/runs/1/rerun", json={"seed": 0}, headers=ACTION)
    assert again.status_code == 202  # an identical job is still the queued one, cap or not
    _cancel_all(client)
