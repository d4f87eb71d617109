"""The web app: Starlette routes over the store, the run folders and the workers.

:func:`create_app` builds it for one project folder. Pages are static HTML files
(``demobridge/ui/static``) whose scripts call the JSON API; the read routes live in
:mod:`demobridge.ui.routes_read`, the actions (each a worker job) in
:mod:`demobridge.ui.routes_actions`, and what both share (the app's context, JSON in and out)
in :mod:`demobridge.ui.web`. The app holds only the job table and the segmentation
workers; every request opens the store read-only and reads what it shows from disk.

Safety: state-changing requests need the ``X-DemoBridge`` header, which a page on another
site cannot send without a CORS preflight this server never grants; the ``Host`` header must
name this machine (no DNS rebinding); bodies are capped in size, and JSON bodies in depth and
values too (:func:`~demobridge.ui.web.read_json`); a request's options are checked by the CLI's
rules (:mod:`demobridge.ui.options`); a full job queue answers 429.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import BaseRoute, Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Receive, Scope, Send

from demobridge.store import Store, StoreError
from demobridge.ui import routes_actions, routes_read
from demobridge.ui.jobs import JobQueueFull, JobRunner
from demobridge.ui.paths import PathRefused
from demobridge.ui.recordings import UploadTooLarge
from demobridge.ui.segment import MaskWorkers, SegmentError
from demobridge.ui.web import UIContext, reply
from demobridge_env.errors import DemoBridgeError

STATIC = Path(__file__).with_name("static")
PAGES = {
    "/": "scenes.html",
    "/runs": "runs.html",
    "/runs/{run_id:int}": "run.html",
    "/demos/{demo_id:int}": "demo.html",
    "/datasets": "datasets.html",
    "/datasets/{dataset_id:int}": "datasets.html",
    "/prompt": "prompt.html",
    "/prompt/{name}": "prompt.html",
}
ACTION_HEADER = "x-demobridge"
LOCAL_HOSTS = ["127.0.0.1", "localhost", "::1", "[::1]", "testserver"]


def page(name: str) -> Callable[[Request], Awaitable[Response]]:
    async def serve(request: Request) -> Response:
        return FileResponse(STATIC / name, media_type="text/html")

    return serve


class ActionGuard:
    """Refuse a state-changing request that lacks the action header (cross-site forms)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in ("GET", "HEAD", "OPTIONS"):
            headers = dict(scope["headers"])
            if headers.get(ACTION_HEADER.encode()) != b"1":
                message = f"actions need the {ACTION_HEADER} header (the UI's own pages send it)"
                response = JSONResponse({"error": message}, status_code=403)
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


async def _refused(request: Request, exc: Exception) -> Response:
    return reply({"error": str(exc)}, 403)


async def _too_large(request: Request, exc: Exception) -> Response:
    return reply({"error": str(exc)}, 413)


async def _busy(request: Request, exc: Exception) -> Response:
    return reply({"error": str(exc)}, 429)


async def _missing(request: Request, exc: Exception) -> Response:
    return reply({"error": f"not found: {exc}"}, 404)


async def _bad(request: Request, exc: Exception) -> Response:
    status = 404 if isinstance(exc, StoreError) and str(exc).startswith("no ") else 400
    if isinstance(exc, SegmentError):
        status = 502
    return reply({"error": str(exc)}, status)


async def _http(request: Request, exc: Exception) -> Response:
    if not isinstance(exc, HTTPException):
        raise exc
    return reply({"error": exc.detail}, exc.status_code)


def create_app(
    root: Path,
    *,
    max_upload_mb: float = 512.0,
    parallel: int = 1,
    allowed_hosts: list[str] | None = None,
) -> Starlette:
    """The UI of the project store at ``root`` (opened once here to check it)."""
    root = Path(root).resolve()
    Store.open(root).close()  # refuses a non-store folder or a newer schema now, not per page
    context = UIContext(
        root, JobRunner(root, parallel), MaskWorkers(root), int(max_upload_mb * 2**20)
    )

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        yield
        context.jobs.close()
        context.masks.close()

    routes: list[BaseRoute] = [Route(path, page(name)) for path, name in PAGES.items()]
    routes += routes_read.routes() + routes_actions.routes()
    routes.append(Mount("/static", StaticFiles(directory=STATIC), name="static"))
    app = Starlette(
        routes=routes,
        middleware=[
            Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts or LOCAL_HOSTS),
            Middleware(ActionGuard),
        ],
        exception_handlers={
            JobQueueFull: _busy,
            UploadTooLarge: _too_large,
            PathRefused: _refused,
            FileNotFoundError: _missing,
            DemoBridgeError: _bad,
            HTTPException: _http,
        },
        lifespan=lifespan,
    )
    app.state.ctx = context
    return app
