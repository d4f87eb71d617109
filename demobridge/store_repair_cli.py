"""``demobridge store check`` and ``demobridge store rebuild``: the store's own damage.

``check`` lists everything wrong with a project store (see :mod:`demobridge.store.check`),
exiting 1 when anything is; ``rebuild`` recreates its database from the run folders and
datasets on disk (see :mod:`demobridge.store.rebuild`). Every ``store`` command runs
through :func:`guarded`, so a database found damaged mid-command is named, not a traceback.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
from pathlib import Path
from typing import Any

from demobridge.store import STORE_FILE, find_store


def guarded(func: Any) -> Any:
    """A command whose database turns out damaged mid-way fails with a StoreError naming
    it, not a raw sqlite3 traceback (an IntegrityError is the code's own, left as it is)."""

    def run(args: argparse.Namespace) -> int:
        try:
            return int(func(args))
        except sqlite3.DatabaseError as exc:
            if isinstance(exc, sqlite3.IntegrityError):
                raise
            from demobridge.store.schema import damaged

            where = Path(getattr(args, "store", None) or find_store() or ".") / STORE_FILE
            raise damaged(where.resolve(), exc) from exc

    return run


def project_root(args: argparse.Namespace) -> Path:
    """``--store DIR``, else the project folder holding the working directory, else it."""
    return Path(args.store or find_store() or Path.cwd())


def cmd_check(args: argparse.Namespace) -> int:
    from demobridge.store.check import check_store

    root = project_root(args).resolve()
    problems = check_store(root)
    if args.json:
        print(
            json.dumps(
                {
                    "store": str(root),
                    "ok": not problems,
                    "problems": [{"where": p.where, "what": p.what} for p in problems],
                }
            )
        )
    else:  # fmt: skip
        for p in problems:
            print(p)
        print(f"{root}: {len(problems)} problem(s)" if problems else f"{root}: no problems")
    return 1 if problems else 0


def cmd_rebuild(args: argparse.Namespace) -> int:
    from demobridge.store.rebuild import rebuild

    report = rebuild(project_root(args), [Path(d) for d in args.dataset], force=args.force)
    if args.json:
        print(
            json.dumps(
                {
                    "store": str(report.root),
                    "counts": report.counts,
                    "notes": report.notes,
                    "moved_to": str(report.moved_to) if report.moved_to else None,
                }
            )
        )
        return 0  # fmt: skip
    if report.moved_to is not None:
        print(f"moved the old database aside: {report.moved_to}")
    c = report.counts
    print(f"rebuilt {report.root / STORE_FILE}: {c['scenes']} scene(s), {c['demos']} demo(s), "
          f"{c['runs']} run(s) ({c['run_files']} file hashes), {c['datasets']} dataset(s), "
          f"{c['episodes']} episode(s)")  # fmt: skip
    if report.notes:
        print("not recovered from this disk:")
    for note in report.notes:
        print(f"  - {note}")
    print("never recoverable from disk: runs that got no folder (pending, errored, refused "
          "input), demos and scenes no recovered run uses, datasets with no recovered run's "
          "episode")  # fmt: skip
    return 0
