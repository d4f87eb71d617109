"""What the app and its routes share: the app's context and the JSON request and reply helpers."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse

from demobridge.store import Store
from demobridge.ui.data import open_read
from demobridge.ui.jobs import JobRunner
from demobridge.ui.segment import MaskWorkers
from demobridge_env.errors import ResourceLimitError
from demobridge_env.json_safe import load_json

MAX_JSON_BYTES = 1 << 20


@dataclass
class UIContext:
    root: Path  # the project folder
    jobs: JobRunner
    masks: MaskWorkers
    max_upload_bytes: int

    def store(self) -> Store:
        return open_read(self.root)


def ctx(request: Request) -> UIContext:
    context: UIContext = request.app.state.ctx
    return context


def clean(value: Any) -> Any:
    """``value`` with NaN and infinities as None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    return value


def reply(content: Any, status_code: int = 200) -> JSONResponse:
    return JSONResponse(clean(content), status_code=status_code)


async def read_json(request: Request) -> dict[str, Any]:
    """The request's JSON object body, sized up before it is parsed: at most
    :data:`MAX_JSON_BYTES` (413), nested at most ``max_nesting_depth`` deep and holding at
    most ``max_json_values`` values (400); ``{}`` for an empty body."""
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > MAX_JSON_BYTES:
        raise HTTPException(413, f"a JSON body is at most {MAX_JSON_BYTES:,} bytes")
    size = 0
    body = bytearray()
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_JSON_BYTES:
            raise HTTPException(413, f"a JSON body is at most {MAX_JSON_BYTES:,} bytes")
        body += chunk
    if not body.strip():
        return {}
    try:
        data = load_json(body.decode("utf-8"), "the request body")
    except ResourceLimitError as exc:
        raise HTTPException(400, str(exc)) from None
    except UnicodeDecodeError as exc:
        raise HTTPException(400, f"the body is not UTF-8 text ({exc.reason})") from None
    except (ValueError, RecursionError) as exc:  # json.JSONDecodeError is a ValueError
        raise HTTPException(400, f"the body is not JSON: {str(exc)[:200]}") from None
    if not isinstance(data, dict):
        raise HTTPException(400, f"the body must be a JSON object, got {type(data).__name__}")
    return data
