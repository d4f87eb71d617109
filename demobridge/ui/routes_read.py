"""The read side of the API: JSON for the pages, the files they show, and job progress.

Files are served only by name inside a folder the store vouches for: ``/files/store/PATH``
inside the project folder, ``/files/runs/ID/NAME`` inside run ``ID``'s folder,
``/files/demos/ID/NAME`` for the perception outputs beside demo ``ID``'s file (only the
names :data:`~demobridge.ui.data.DEMO_FILES` lists). ``..``, absolute paths and links that
leave the folder are refused (:mod:`demobridge.ui.paths`).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from pathlib import Path

from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import BaseRoute, Route

from demobridge.store import StoreError
from demobridge.ui import actions, data, options
from demobridge.ui.paths import PathRefused, existing_file
from demobridge.ui.recordings import describe, list_recordings, recording_dir
from demobridge.ui.web import clean, ctx, reply

SSE_POLL_S = 0.2
STORE_FOLDERS = ("recordings", "ui", "runs", "demos", "datasets")  # never the database


def _int(request: Request, key: str) -> int:
    return options.path_id(request.path_params, key)


def store_info(request: Request) -> JSONResponse:
    with ctx(request).store() as store:
        return reply({"root": str(store.root), "counts": store.counts()})


def scenes(request: Request) -> JSONResponse:
    with ctx(request).store() as store:
        return reply(data.scenes(store))


def runs(request: Request) -> JSONResponse:
    status = request.query_params.get("status") or None
    scene = request.query_params.get("scene") or None
    with ctx(request).store() as store:
        return reply(data.runs(store, status, scene))


def run(request: Request) -> JSONResponse:
    with ctx(request).store() as store:
        return reply(data.run_detail(store, _int(request, "run_id")))


def demo(request: Request) -> JSONResponse:
    with ctx(request).store() as store:
        return reply(data.demo_detail(store, _int(request, "demo_id")))


def datasets(request: Request) -> JSONResponse:
    with ctx(request).store() as store:
        return reply(data.datasets(store))


def dataset(request: Request) -> JSONResponse:
    with ctx(request).store() as store:
        return reply(data.dataset_detail(store, _int(request, "dataset_id")))


def configs(request: Request) -> JSONResponse:
    return reply(actions.config_files(ctx(request).root))


def recordings(request: Request) -> JSONResponse:
    return reply(list_recordings(ctx(request).root))


def recording(request: Request) -> JSONResponse:
    rec = recording_dir(ctx(request).root, request.path_params["name"])
    if not rec.is_dir():
        raise HTTPException(404, f"no recording {rec.name!r}")
    return reply(describe(rec))


def jobs(request: Request) -> JSONResponse:
    return reply([j.snapshot(len(j.events) + j.first_event) for j in ctx(request).jobs.all()])


def job(request: Request) -> JSONResponse:
    found = ctx(request).jobs.get(_int(request, "job_id"))
    if found is None:
        raise HTTPException(404, "no such job")
    return reply(found.snapshot(options.query_count(request.query_params, "since")))


async def job_events(request: Request) -> Response:
    """The job's progress as server-sent events, until it is over."""
    found = ctx(request).jobs.get(_int(request, "job_id"))
    if found is None:
        raise HTTPException(404, "no such job")

    async def stream() -> AsyncIterator[str]:
        since = 0
        while True:
            snap = found.snapshot(since)
            since = snap["next"]
            yield f"data: {json.dumps(clean(snap))}\n\n"
            if found.over:
                return
            await asyncio.sleep(SSE_POLL_S)

    return StreamingResponse(stream(), media_type="text/event-stream")


def _send(path: Path) -> FileResponse:
    """A file (with range requests, so videos seek), never cached (runs get re-rendered)."""
    return FileResponse(path, headers={"Cache-Control": "no-store"})


def store_file(request: Request) -> Response:
    path = request.path_params["path"]
    if path.split("/", 1)[0] not in STORE_FOLDERS:
        raise PathRefused(f"the store's files served are under {', '.join(STORE_FOLDERS)}/")
    root = ctx(request).root
    target = existing_file(root, path)
    served = target.relative_to(root.resolve()).parts  # a link inside the store, resolved
    if served[0] not in STORE_FOLDERS or len(served) < 2:
        raise PathRefused(f"{path[:80]!r} resolves outside the store's served folders")
    return _send(target)


def run_file(request: Request) -> Response:
    name = request.path_params["name"]
    if name not in data.RUN_FILES:
        raise PathRefused(f"a run's files are {', '.join(data.RUN_FILES)}; got {name[:60]!r}")
    with ctx(request).store() as store:
        row = store.run(_int(request, "run_id"))
    if row.run_dir is None:
        raise FileNotFoundError(f"run {row.id} has no folder")
    return _send(existing_file(Path(row.run_dir), name))


def demo_file(request: Request) -> Response:
    name = request.path_params["name"]
    if name not in data.DEMO_FILES:
        raise PathRefused(f"a demo's files are {', '.join(data.DEMO_FILES)}; got {name[:60]!r}")
    demo_id = _int(request, "demo_id")
    with ctx(request).store() as store:
        row = next((d for d in store.demos() if int(d["id"]) == demo_id), None)
    if row is None:
        raise StoreError(f"no demo {demo_id} in the store")
    folder = data.demo_files(row).get(name)
    if folder is None:
        raise FileNotFoundError(f"demo {demo_id} has no {name}")
    return _send(existing_file(folder, name))


def routes() -> list[BaseRoute]:
    return [
        Route("/api/store", store_info),
        Route("/api/scenes", scenes),
        Route("/api/runs", runs),
        Route("/api/runs/{run_id:int}", run),
        Route("/api/demos/{demo_id:int}", demo),
        Route("/api/datasets", datasets),
        Route("/api/datasets/{dataset_id:int}", dataset),
        Route("/api/configs", configs),
        Route("/api/recordings", recordings),
        Route("/api/recordings/{name}", recording),
        Route("/api/jobs", jobs),
        Route("/api/jobs/{job_id:int}", job),
        Route("/api/jobs/{job_id:int}/events", job_events),
        Route("/files/store/{path:path}", store_file),
        Route("/files/runs/{run_id:int}/{name}", run_file),
        Route("/files/demos/{demo_id:int}/{name}", demo_file),
    ]
