"""``demobridge ui``: a thin local web app over the project store.

It shows the scenes, demos, runs and datasets of one project folder, and runs every action
(retarget again, reject, export, perceive, render) as a ``demobridge`` worker subprocess
whose progress the page follows; the prompt page asks a segmentation worker for each mask.
The server builds no model. Its web stack (Starlette, uvicorn: the ``ui`` extra) is imported
only by this command, never by the core.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco (the workers render)

from demobridge import args as A
from demobridge_env.errors import DemoBridgeError

LOCALHOST = "127.0.0.1"


def _port(text: str) -> int:
    value = A.nonnegative_count(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is in [1, 65535], got {value}")
    return value


def _megabytes(text: str) -> float:
    value = A.seconds(text)  # a positive finite number
    if value > 1 << 20:
        raise argparse.ArgumentTypeError(f"at most {1 << 20} MiB, got {text}")
    return value


def _cmd_ui(args: argparse.Namespace) -> int:
    from demobridge.store import find_store

    try:
        import uvicorn

        from demobridge.ui.app import create_app
    except ImportError as exc:
        raise DemoBridgeError(
            f"demobridge ui needs the ui extra ({exc.name} is missing): "
            "pip install -c constraints.txt -e '.[ui]'"
        ) from None
    root = Path(args.store) if args.store else find_store()
    if root is None:
        raise DemoBridgeError(
            "no project store: pass --store DIR, run this inside a project folder, or make "
            "one with `demobridge store init DIR`"
        )
    if args.host != LOCALHOST:
        print(
            f"demobridge ui: warning: serving on {args.host}, not only this machine; the UI "
            "has no login",
            file=sys.stderr,
        )
    hosts = None if args.host == LOCALHOST else ["*"]
    app = create_app(
        root, max_upload_mb=args.max_upload_mb, parallel=args.parallel, allowed_hosts=hosts
    )
    print(f"DemoBridge UI for {Path(root).resolve()} at http://{args.host}:{args.port}/")
    uvicorn.run(
        app, host=args.host, port=args.port, log_level="warning", timeout_graceful_shutdown=3
    )
    return 0


def register(sub: Any) -> None:
    """Add ``ui`` to the ``demobridge`` parser."""
    ui = sub.add_parser("ui", help="a local web app to review runs, set prompts and export")
    ui.add_argument(
        "--store", type=A.in_dir, default=None,
        help="project folder (default: found from the working directory)",
    )  # fmt: skip
    ui.add_argument("--port", type=_port, default=8000, help="port (default 8000)")
    ui.add_argument(
        "--host", default=LOCALHOST,
        help="address to bind (default 127.0.0.1: this machine only)",
    )  # fmt: skip
    ui.add_argument(
        "--max-upload-mb", type=_megabytes, default=512.0,
        help="largest file a page may upload (default 512 MiB)",
    )  # fmt: skip
    ui.add_argument(
        "--parallel", type=A.count, default=1, help="worker jobs run at once (default 1)"
    )
    ui.set_defaults(func=_cmd_ui)
