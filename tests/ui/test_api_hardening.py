"""The UI's HTTP surface under hostile requests (issue 28): JSON bodies bounded before they
are parsed, options checked by the CLI's own rules before a job starts, one job per click,
a capped queue, and no file served through a link that leaves the served folders."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import pytest

pytest.importorskip("starlette")
with warnings.catch_warnings():  # starlette asks for httpx2, which is not installed here
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from demobridge.store import Store
from demobridge.ui.app import create_app
from demobridge.ui.web import MAX_JSON_BYTES

ACTION = {"X-DemoBridge": "1"}
DEEP = b'{"seed":' * 5000 + b"1" + b"}" * 5000
JSON_ROUTES = (
    "/api/runs/1/rerun", "/api/runs/1/reject", "/api/runs/1/export", "/api/datasets",
    "/api/datasets/1/export", "/api/configs", "/api/recordings", "/api/recordings/x/mask",
    "/api/recordings/x/prompts", "/api/runs/99/rerun",
)  # fmt: skip


@pytest.fixture
def held(ui_store: Path):
    """The app over ``ui_store`` with its jobs held queued (nothing runs)."""
    with TestClient(create_app(ui_store, parallel=0)) as c:
        yield c


def _live_jobs(client: TestClient) -> int:
    return sum(not j.over for j in client.app.state.ctx.jobs.all())  # type: ignore[attr-defined]


@pytest.mark.parametrize("route", JSON_ROUTES)
def test_a_body_nested_5000_deep_is_a_400_naming_the_depth_limit(
    held: TestClient, route: str
) -> None:
    response = held.post(route, content=DEEP, headers=ACTION)
    assert response.status_code == 400, response.text
    assert "max_nesting_depth" in response.json()["error"] and "Traceback" not in response.text
    assert _live_jobs(held) == 0


def test_an_oversized_or_malformed_body_is_refused_before_parsing(held: TestClient) -> None:
    big = held.post("/api/runs/1/rerun", content=b" " * (MAX_JSON_BYTES + 1), headers=ACTION)
    assert big.status_code == 413 and f"{MAX_JSON_BYTES:,} bytes" in big.json()["error"]
    for body, why in ((b"{", "not JSON"), (b"\xff", "UTF-8"), (b"[1]", "JSON object, got list"),
                      (b'{"seed": NaN}', "NaN")):  # fmt: skip
        response = held.post("/api/runs/1/rerun", content=body, headers=ACTION)
        assert response.status_code == 400 and why in response.json()["error"], body
    assert _live_jobs(held) == 0


@pytest.mark.parametrize(
    ("route", "body", "message"),
    [
        ("/api/runs/1/rerun", {"seed": "abc"}, "seed: expected an integer, got 'abc'"),
        ("/api/runs/1/rerun", {"seed": -5}, "seed: a seed must be in [0, 4294967295], got -5"),
        ("/api/runs/1/rerun", {"seed": True}, "seed: expected an integer or a string"),
        ("/api/runs/1/rerun", {"planner": 3}, "planner: expected a string"),
        ("/api/runs/2/reject", {"undo": "yes"}, "undo: expected true or false"),
        ("/api/runs/1/export", {"cameras": "front"}, "cameras: expected a list"),
        ("/api/runs/1/export", {"cameras": ["a b"]}, "camera names are letters"),
        ("/api/datasets", {"dataset_id": 0}, "dataset_id: must be in [1, 1000000]"),
        ("/api/configs", {"kind": "planner", "name": "x", "text": 5}, "text: expected a str"),
        ("/api/recordings/rec1/prompts", {"frame": -1}, "frame: must be in [0, 1000000]"),
        ("/api/recordings/rec1/prompts", {"objects": []}, "objects: expected a JSON object"),
    ],
)
def test_a_bad_option_is_a_400_naming_it_before_any_job(
    held: TestClient, route: str, body: dict, message: str
) -> None:
    response = held.post(route, json=body, headers=ACTION)
    assert response.status_code == 400, response.text
    assert message in response.json()["error"]
    assert _live_jobs(held) == 0


def test_bad_ids_and_query_values_are_a_400_not_a_crash(held: TestClient) -> None:
    for url in ("/api/runs/0", "/api/runs/" + "9" * 30):  # as the CLI takes a run id
        response = held.get(url)
        assert response.status_code == 400 and "must be in [1, 1000000]" in response.text, url
    job = held.post("/api/runs/1/video", headers=ACTION).json()["job"]
    response = held.get(f"/api/jobs/{job['id']}?since=abc")
    assert response.status_code == 400 and "since: expected an integer" in response.text
    response = held.post("/api/recordings/rec1/reference?frame=x", headers=ACTION)
    assert response.status_code == 400 and "frame: expected an integer" in response.text


def test_an_identical_job_returns_the_queued_one_and_the_queue_is_capped(
    held: TestClient,
) -> None:
    from demobridge_env.limits import override_limits

    first = held.post("/api/runs/1/video", headers=ACTION).json()["job"]
    again = held.post("/api/runs/1/video", headers=ACTION).json()["job"]
    other = held.post("/api/runs/1/rerun", json={"seed": 1}, headers=ACTION).json()["job"]
    assert first["id"] == again["id"] != other["id"] and _live_jobs(held) == 2
    with override_limits(max_queued_jobs=2):
        full = held.post("/api/runs/1/rerun", json={"seed": 2}, headers=ACTION)
        assert full.status_code == 429 and "max_queued_jobs" in full.json()["error"]
        assert held.post("/api/runs/1/video", headers=ACTION).json()["job"]["id"] == first["id"]
        held.post(f"/api/jobs/{first['id']}/cancel", headers=ACTION)
        assert held.post("/api/runs/1/rerun", json={"seed": 2}, headers=ACTION).status_code == 202


def test_a_double_click_runs_the_command_once(ui_store: Path) -> None:
    with TestClient(create_app(ui_store)) as client:
        ids = {client.post("/api/runs/2/reject", headers=ACTION).json()["job"]["id"]
               for _ in range(3)}  # fmt: skip
        assert len(ids) == 1
        runner = client.app.state.ctx.jobs  # type: ignore[attr-defined]
        job = runner.wait(ids.pop(), 120)
        assert job.status == "done" and len(runner.all()) == 1
    with Store.open(ui_store) as store:
        assert store.run(2).rejected


def test_a_link_inside_the_store_to_its_database_is_not_served(
    held: TestClient, ui_store: Path
) -> None:
    (ui_store / "recordings" / "rec1" / "db").symlink_to(ui_store / "demobridge.db")
    response = held.get("/files/store/recordings/rec1/db")
    assert response.status_code == 403 and "outside the store's served folders" in response.text
    assert held.get("/files/store/recordings/rec1/calib.yaml").status_code == 200


def test_cancelled_jobs_leave_the_queue(held: TestClient) -> None:
    job = held.post("/api/runs/1/video", headers=ACTION).json()["job"]
    assert held.post(f"/api/jobs/{job['id']}/cancel", headers=ACTION).json() == {"cancelled": True}
    time.sleep(0.01)
    assert _live_jobs(held) == 0
    assert held.post("/api/runs/1/video", headers=ACTION).json()["job"]["id"] != job["id"]
